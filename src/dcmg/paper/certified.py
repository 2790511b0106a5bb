"""Beyond the paper: certified design (docs/certificate.md, The proof mode; Tuning).

The paper checks Assumption 4 on samples and leaves the choice between a certificate and current
sharing to "careful tuning". On ``paper4`` and ``ieee33`` this section measures:

- the proof mode (:func:`dcmg.certify` with ``prove=True``) on paper4's Schemes 1-5 and PI,
  beside the sampled verdict: proved, refuted or undecided (or not applicable, with the reason);
- the paper's Remark 5 on Scheme 2: the virtual leakage ``B_lambda`` at which Assumption 4 is
  proved over the box (a ladder of values, each proof with a time budget), the value below which
  it is refuted (``B_lambda`` shifts ``S`` by ``B_lambda I``, so the sampled worst eigenvalue
  bounds it), and the sharing deviation under the scenario's events at each;
- the tuning front (:func:`dcmg.tune`, knob ``B_lambda``) of paper4 (its default Scheme 4) and of
  ieee33: certificate margin against sharing deviation.

The paper makes no claim here, so the section reports measurements and no verdicts.
"""

from __future__ import annotations

from .. import certify, simulate, tune
from ..analysis import fast_subsystem, prove_fast
from .context import CERT_BOX, Context

__all__ = ["claims", "compute", "exhibits"]

SCHEMES = ("1", "2", "3", "4", "5", "pi")
#: the B_lambda tried on Scheme 2 and the proof budget of each [s]. S shifts by B_lambda I, so a
#: proof at B_lambda holds for every larger value and a refutation for every smaller one; --quick
#: tries none (a proof takes minutes)
LADDER = (1.5,)
LADDER_QUICK = ()
BUDGET = 600.0
BUDGET_QUICK = 10.0
#: the cases of the tuning fronts (--quick: paper4 only)
FRONTS = ("paper4", "ieee33")


def _sharing_events(case) -> float:
    w = [r for r in simulate(case).summary()["windows"] if r["control_on"]]
    return float(max(r["sharing_spread_end"] for r in w))


def _decide(case, ctx: Context, budget: float) -> dict:
    """The sampled verdict (Case Study 1's settings; --quick: none) and the proof's answer."""
    box = {"lambda_min": CERT_BOX[0], "lambda_max": CERT_BOX[1]}
    if ctx.quick:                 # the proof alone (it finds its own counterexamples)
        fs = fast_subsystem(case)
        p = prove_fast(fs, *CERT_BOX, budget_s=budget).to_dict()
        return {"sampled": "not run (--quick)", "min_eig": float("nan"), "proof": p}
    c = certify(case, **box, **ctx.cert_settings, prove=True, budget=budget)
    a4 = c.assumption4
    return {"sampled": a4["verdict"], "min_eig": a4["min_eig"], "proof": a4["proof"]}


def compute(ctx: Context) -> dict:
    quick = ctx.quick
    budget = BUDGET_QUICK if quick else BUDGET
    out = {"proofs": {}, "ladder": [], "fronts": {}, "quick": quick}
    for k, s in enumerate(SCHEMES):
        out["proofs"][s] = _decide(ctx.load("paper4", s), ctx, budget)
        ctx.report("Beyond the paper: proof mode", k + 1, len(SCHEMES))
    base = out["proofs"]["2"]
    # refuted below -(the smallest eigenvalue found) (B_lambda shifts S by B_lambda I)
    w = base["proof"].get("witness") or {}
    worst = base["min_eig"] if not quick else w.get("min_eig_upper", float("nan"))
    thr = -float(worst)
    rungs = list(LADDER_QUICK if quick else LADDER) + ([round(thr - 0.01, 4)] if thr > 0.02
                                                         else [])
    for k, B in enumerate(rungs):
        case = ctx.load("paper4", "2", {"controller.B_lambda": float(B)})
        d = _decide(case, ctx, budget)
        p = d["proof"]
        out["ladder"].append({"B_lambda": float(B), "proof": p["verdict"],
                              "seconds": p["seconds"], "boxes": p["boxes"],
                              "min eigenvalue (sampled)": d["min_eig"],
                              "sharing under events [p.u.]": _sharing_events(case)})
        ctx.report("Beyond the paper: B_lambda ladder", k + 1, len(rungs))
    out["ladder"].append({"B_lambda": 0.0, "proof": base["proof"]["verdict"], "seconds": None,
                          "boxes": None, "min eigenvalue (sampled)": base["min_eig"],
                          "sharing under events [p.u.]": _sharing_events(ctx.load("paper4", "2"))})
    out["threshold"] = thr
    kw = (dict(maxiter=0, popsize=2, search=False, points=21, samples=50) if quick else
          dict(maxiter=3, popsize=4))
    names = FRONTS[:1] if quick else FRONTS
    for k, name in enumerate(names):
        out["fronts"][name] = tune(ctx.load(name), "controller.B_lambda", objective="events",
                                   **kw)
        ctx.report("Beyond the paper: tuning fronts", k + 1, len(names))
    return out


def claims(data: dict, ctx: Context) -> list:
    return []


def exhibits(data: dict):
    """The proof table, the B_lambda ladder and the tuning fronts."""
    import pandas as pd

    from .exhibits import Figure, Table

    rows = []
    for s, d in data["proofs"].items():
        p = d["proof"]
        w = p.get("witness") or {}
        rows.append({"scheme": s, "sampled": d["sampled"],
                     "sampled min eigenvalue": d["min_eig"], "proof": p["verdict"],
                     "proof time [s]": p["seconds"], "boxes": p["boxes"],
                     "verified bound at the witness": w.get("min_eig_upper"),
                     "witness lambda": ", ".join(f"{x:.3f}" for x in w.get("lambda", [])),
                     "why not applicable": "; ".join(p["reasons"])})
    how = ("--quick runs the proof alone" if data["quick"] else
           "the sampled check has Case Study 1's settings")
    tabs = [Table("certified_proofs", "CERTIFIED", "Assumption 4 decided over the box on paper4",
                  "`dcmg certify paper4 -s S --prove`: proved (every sub-box certified), refuted "
                  "(a verified negative eigenvalue at a lambda in the box) or undecided within "
                  f"the budget; {how}.", pd.DataFrame(rows)),
            Table("certified_ladder", "CERTIFIED", "Remark 5 on Scheme 2: the virtual leakage "
                  "B_lambda that makes Assumption 4 a theorem, and its sharing cost",
                  f"Each rung decided by the proof mode (budget per rung); below "
                  f"B_lambda = {data['threshold']:.4f} (minus the worst eigenvalue found on "
                  "Scheme 2) Assumption 4 is refuted. Sharing: the largest spread of the DGs' "
                  "per-unit currents at the end of the scenario's event windows.",
                  pd.DataFrame(data["ladder"]))]
    figs = []
    for name, r in data["fronts"].items():
        fr = r.front
        cols = ["controller.B_lambda", "margin", "objective", "slowest_rate", "verdict"]
        tabs.append(Table(f"certified_front_{name}", "CERTIFIED",
                          f"Tuning front of {name}: B_lambda against sharing",
                          f"`dcmg tune {name} --knobs controller.B_lambda --objective events`: "
                          f"{r.evaluations} designs, the Pareto front in (margin, sharing "
                          "deviation under the events, slowest rate).",
                          fr[[c for c in cols if c in fr]].rename(
                              columns={"objective": "sharing under events [p.u.]"})))
        figs.append(Figure(f"certified_front_{name}", "CERTIFIED",
                           f"Beyond the paper: the tuning front of {name}",
                           "Sharing deviation under the scenario's events against the sampled "
                           "certificate margin, every design and the front (docs/certificate.md, "
                           "Tuning to a certificate).", r.plot()))
    return figs, tabs

