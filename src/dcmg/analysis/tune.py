"""Tuning to a certificate: controller parameters that pass the certificate and share current well.

``tune(case, knobs)`` searches the parameters the paper names (``B_lambda``, ``alpha``, ``k``,
``B_v``, ``B_zeta``, ``tau_p``, ``tau_d``, ``K_v``; rated currents or any other numeric case path
when the user gives its range) with ``scipy.optimize.differential_evolution``:

- **objective**: the sharing deviation (the spread of the DGs' per-unit currents) at the nominal
  equilibrium (``objective="nominal"``), at the end of every event window of the scenario
  (``"events"``), or the larger of the two (``"both"``);
- **constraints**: Assumption 4 by the sampled certificate (every point evaluated, the smallest
  eigenvalue of the symmetric part of dM/dlambda over its lambda set, a worst-case search
  included, above ``margin``), and every DG voltage in its band at the equilibrium and, with
  events, during the whole scenario. Assumption 2 is reported (``epsilon_ratio``), not
  constrained: on the paper's grids it fails in saturation for every tuning (docs/certificate.md).

Every design the search evaluates is kept; the **Pareto front** is the set of contained designs
not dominated in (certificate margin: larger, sharing deviation: smaller, slowest decay rate of
the linearization: larger). Each front point carries its certificate verdict: ``unrefuted
(sampled)``, ``fails (sampled)`` or ``not evaluated (sampled)``, and with ``prove=True`` the proof
mode's answer (``proved``, ``refuted``, ``undecided``: the smallest eigenvalue above ``margin``,
or above 0) over the box.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.optimize as so

from ..arguments import Callback, Choice, Flag, Integer, Real, Unchecked, checked
from ..errors import InputError, SolverError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model.case import Case, case_rule
from ..threads import dense_threads
from .certificate import certify
from .compare import window_metrics
from .proof import fast_subsystem, prove_fast

__all__ = ["KNOB_RANGES", "Knob", "TuneResult", "parse_knobs", "pareto_front", "tune"]

#: default search ranges of the parameters the paper names (log scale where marked)
KNOB_RANGES: dict[str, tuple[float, float, bool]] = {
    "controller.B_lambda": (0.0, 3.0, False),
    "controller.alpha": (1e-12, 1e-1, True),
    "controller.k": (1e-3, 10.0, True),
    "controller.B_v": (1e-7, 1e-2, True),
    "controller.B_zeta": (0.0, 0.1, False),
    "controller.tau_p": (0.1, 100.0, True),
    "controller.tau_d": (0.1, 100.0, True),
    "controller.K_v": (1.0, 1000.0, True),
}

OBJECTIVES = ("both", "nominal", "events")
#: the earlier designs' worst lambda points each design's certificate also evaluates
WORST_KEPT = 32


@dataclass(frozen=True)
class Knob:
    """One searched parameter: a case path and its range (searched in log10 if ``log``)."""

    path: str
    lo: float
    hi: float
    log: bool = False

    def value(self, x: float) -> float:
        return float(10.0 ** x) if self.log else float(x)

    @property
    def bounds(self) -> tuple[float, float]:
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)


def parse_knobs(spec: str | list, source: str = "--knobs") -> list[Knob]:
    """``PATH[:LO:HI][:log|:lin],...`` (or a list of such strings, or of ``(path, lo, hi)``
    tuples) -> knobs. Paths the paper names have default ranges (:data:`KNOB_RANGES`); others need
    ``LO:HI``. The scale is the path's default (log for ``alpha``, ``B_v``, ``tau_p``, ``tau_d``,
    ``K_v``, ``k``; linear otherwise) unless ``:log`` or ``:lin`` is given."""
    items = spec if isinstance(spec, list | tuple) else [s for s in str(spec).split(",") if s]
    out = []
    for it in items:
        scale = None
        if isinstance(it, list | tuple):
            if len(it) not in (3, 4):
                raise InputError(f"{source}: {it!r:.60}: a knob tuple is (path, lo, hi[, log])")
            path, nums = it[0], list(it[1:3])
            if len(it) == 4:
                scale = "log" if it[3] else "lin"
        else:
            parts = str(it).strip().split(":")
            path = parts[0]
            if parts[-1] in ("log", "lin") and len(parts) > 1:
                scale = parts.pop()
            nums = parts[1:]
        path = str(path)
        if not nums:
            if path not in KNOB_RANGES:
                raise InputError(f"{source}: {path!r}: no default range, give PATH:LO:HI "
                                 f"(defaults exist for {', '.join(KNOB_RANGES)})")
            lo, hi, _ = KNOB_RANGES[path]
        elif len(nums) == 2:
            try:
                lo, hi = float(nums[0]), float(nums[1])
            except (TypeError, ValueError):
                raise InputError(f"{source}: {it!r:.60}: LO and HI must be numbers") from None
        else:
            raise InputError(f"{source}: {it!r:.60}: must be PATH, PATH:LO:HI or PATH:LO:HI:log")
        log = KNOB_RANGES.get(path, (0, 0, False))[2] if scale is None else scale == "log"
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(f"{source}: {path}: range {lo!r}..{hi!r}: need finite LO < HI")
        if log and lo <= 0:
            raise InputError(f"{source}: {path}: a log range needs LO > 0, got {lo!r} "
                             "(give :lin for a linear range)")
        out.append(Knob(path, float(lo), float(hi), bool(log)))
    if not out:
        raise InputError(f"{source}: no knob given")
    if len({k.path for k in out}) != len(out):
        raise InputError(f"{source}: a path is given twice")
    return out


def pareto_front(F: np.ndarray) -> np.ndarray:
    """Mask of the rows of ``F`` (N, k; every column minimized) that no other row dominates."""
    F = np.asarray(F, float)
    N = F.shape[0]
    keep = np.ones(N, bool)
    for i in range(N):
        if not keep[i] or not np.all(np.isfinite(F[i])):
            keep[i] = keep[i] and np.all(np.isfinite(F[i]))
            continue
        dom = np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1)
        if dom.any():
            keep[i] = False
    return keep


def _design(case: Case, knobs: list[Knob], x: np.ndarray, events: bool, cert_kw: dict,
            worst: list) -> dict:
    """The metrics of one design (a failure is recorded, not raised); ``worst`` holds the lambda
    points where earlier designs had their smallest eigenvalue: each design's certificate
    evaluates them too (the worst point moves little between designs)."""
    vals = {k.path: k.value(v) for k, v in zip(knobs, x, strict=True)}
    row = dict(vals)
    t0 = time.perf_counter()
    try:
        ck = case.with_overrides(vals)
        cert = certify(ck, **cert_kw, include=np.array(worst) if worst else None)
        if not cert.applicable:
            raise InputError(f"{case.source}: the certificate does not apply: {cert.reason}")
        a4 = cert.assumption4
        eq = cert.equilibrium            # the certificate's own equilibrium of the design
        c = ck.controller
        on = eq.op.dg_on
        u = np.asarray(eq.u)[on]
        if a4["min_lambda"] is not None:
            worst.append(list(a4["min_lambda"]))
            del worst[:-WORST_KEPT]
        row.update(margin=float(a4["min_eig"]) if a4["points"] else float("nan"),
                   sampled=a4["verdict"], witness=a4["witness_lambda"],
                   sharing_nominal=float(eq.sharing_spread),
                   contained_nominal=bool(np.all((u >= c.V_min) & (u <= c.V_max))),
                   slowest_rate=float(cert.bounds["slowest_mode_rate"]),
                   epsilon_ratio=float(cert.assumption2["ratio"]))
        if events:
            from ..simulate import simulate

            tr = simulate(ck)
            w = [r for r in window_metrics(tr) if r["control_on"]]
            row.update(sharing_events=float(max(r["sharing_spread_end"] for r in w)),
                       contained_events=bool(all(r["u_outside_s"] == 0 for r in w)),
                       u_min=float(min(r["u_min"] for r in w)),
                       u_max=float(max(r["u_max"] for r in w)))
        row["error"] = ""
    except (SolverError, InputError, ArithmeticError, np.linalg.LinAlgError) as e:
        row.update(margin=float("nan"), sampled="error", error=str(e).splitlines()[0][:300])
    row["seconds"] = time.perf_counter() - t0
    return row


def _table(case: Case, kn: list, rows: list, feasible, share, events: bool, prove: bool,
           budget: float, margin: float = 0.0):
    """The candidates' table: feasibility, objective, the Pareto front and each row's verdict
    (with ``prove``, the proof mode's on the front's rows); and the proofs by row."""
    import pandas as pd

    df = pd.DataFrame(rows)
    df["feasible"] = [feasible(r) for r in rows]
    df["objective"] = [share(r) for r in rows]
    for col in ("contained_nominal", "margin", "sampled", "witness"):
        if col not in df:
            df[col] = np.nan
    cont = df["contained_nominal"].fillna(False).astype(bool)
    if events and "contained_events" in df:
        cont &= df["contained_events"].fillna(False).astype(bool)
    F = np.column_stack([-df["margin"].to_numpy(float), df["objective"].to_numpy(float),
                         -df.get("slowest_rate", pd.Series(np.nan, df.index)).to_numpy(float)])
    with np.errstate(all="ignore"):      # rounding noise must not decide who dominates: 8 digits
        e = 10.0 ** np.floor(np.log10(np.abs(F) + 1e-300))
        F = np.where(np.isfinite(F), np.round(F / e, 7) * e, F)
    F[~cont.to_numpy()] = np.nan
    df["front"] = pareto_front(F)
    names = {"holds": "unrefuted (sampled)", "fails": "fails (sampled)",
             "not evaluated": "not evaluated (sampled)", "error": "error"}
    df["verdict"] = [names.get(v, str(v)) for v in df["sampled"]]
    proofs = {}
    if prove:
        for i in np.flatnonzero(df["front"].to_numpy()):
            ck = case.with_overrides({k.path: float(df.iloc[i][k.path]) for k in kn})
            w = df.iloc[i]["witness"]
            pr = prove_fast(fast_subsystem(ck), target=max(margin, 0.0), budget_s=budget,
                            start_points=[w] if w is not None else None)
            proofs[int(i)] = pr.to_dict()
            df.loc[df.index[i], "verdict"] = pr.verdict
    return df, proofs


@checked(case=case_rule(), knobs=Unchecked(), objective=Choice(*OBJECTIVES),
         margin=Real(-1e6, 1e6), events=Flag(),
         maxiter=Integer(0, 10_000), popsize=Integer(1, 1000), seed=Integer(0, 2**63 - 1),
         points=Integer(2, 100_000), samples=Integer(0, 1_000_000), search=Flag(),
         search_maxiter=Integer(1, 10_000), prove=Flag(),
         budget=Real(0.0, 1e7, lo_open=True, unit="s"), progress=Callback())
@dense_threads
def tune(case: Case, knobs, objective: str = "both", margin: float = 0.0, events: bool = True,
         maxiter: int = 6, popsize: int = 8, seed: int = 0, points: int = 41,
         samples: int = 200, search: bool = True, search_maxiter: int = 10, prove: bool = False,
         budget: float = 120.0, progress=None) -> TuneResult:
    """Search controller parameters for certified designs with the best current sharing.

    Parameters
    ----------
    case : Case
    knobs : str or list
        ``"PATH[:LO:HI][:log],..."`` (:func:`parse_knobs`).
    objective : {"both", "nominal", "events"}
        The sharing deviation minimized (see the module docstring).
    margin : float
        The certificate margin a design must reach (0: the sampled certificate finds no
        counterexample).
    events : bool
        Simulate the scenario for each design (sharing and containment under its events).
    maxiter, popsize, seed
        Of ``scipy.optimize.differential_evolution`` (``popsize`` per knob).
    points, samples, search, search_maxiter
        The sampled certificate of each design (:func:`dcmg.certify`).
    prove : bool
        Run the proof mode on every front point (``budget`` seconds each).
    progress : callable, optional
        ``progress(done, total)`` per evaluated design (total estimated from the search's size).

    Returns
    -------
    TuneResult

    Examples
    --------
    >>> import dcmg
    >>> tuned = dcmg.tune(dcmg.load_case("paper4", scheme="4"), "controller.B_lambda:0.5:2",
    ...                   objective="nominal", events=False, maxiter=0, popsize=1, points=3,
    ...                   samples=0, search=False)                   # a tiny search, for speed
    >>> bool(0.5 <= tuned.best["controller.B_lambda"] <= 2.0)      # within the knob's bounds
    True
    """
    kn = parse_knobs(knobs, f"{case.source}: knobs")
    if objective not in OBJECTIVES:
        raise InputError(f"{case.source}: objective = {objective!r}: must be one of "
                         f"{', '.join(OBJECTIVES)}")
    if objective in ("both", "events") and not events:
        raise InputError(f"{case.source}: objective = {objective!r} needs the scenario's events "
                         "(events = true)")
    for k in kn:
        try:
            case.with_overrides({k.path: k.value(k.bounds[0])})
        except InputError as e:
            raise InputError(f"{case.source}: knobs: {k.path}: {e}") from None
    t0 = time.perf_counter()
    cert_kw = dict(points=points, samples=samples, search=search, maxiter=search_maxiter,
                   seed=seed)
    cache: dict[tuple, dict] = {}
    # the case's own certificate with the default worst-case search (or none, with search off)
    # seeds the worst points
    base = certify(case, seed=seed) if search else certify(case, **cert_kw)
    if not base.applicable:
        raise InputError(f"{case.source}: the certificate does not apply: {base.reason}")
    worst: list = ([list(base.assumption4["min_lambda"])]
                   if base.applicable and base.assumption4["min_lambda"] is not None else [])
    n_pop = max(5, popsize * len(kn))
    init = "sobol" if n_pop >= 8 else "latinhypercube"   # sobol rounds up to a power of 2
    if init == "sobol":
        n_pop = 1 << (n_pop - 1).bit_length()
    total = (maxiter + 1) * n_pop

    def design(x):
        key = tuple(np.round(np.asarray(x, float), 12))
        if key not in cache:
            cache[key] = _design(case, kn, np.asarray(x, float), events, cert_kw, worst)
            if progress is not None:
                progress(min(len(cache), total), total)
        return cache[key]

    def share(r):
        s = {"nominal": r.get("sharing_nominal"), "events": r.get("sharing_events")}
        v = [s["nominal"], s["events"]] if objective == "both" else [s[objective]]
        v = [x for x in v if x is not None]
        return float(max(v)) if v and all(np.isfinite(v)) else 1e6

    def feasible(r):
        m = r.get("margin", np.nan)
        ok = (np.isfinite(m) and m > margin and r.get("sampled") == "holds") if margin <= 0 \
            else (np.isfinite(m) and m >= margin and r.get("sampled") == "holds")
        ok = ok and r.get("contained_nominal", False)
        if events:
            ok = ok and r.get("contained_events", False)
        return ok

    def fun(x):
        r = design(x)
        # infeasible designs rank behind every feasible one, by their constraint violation
        if feasible(r):
            return share(r)
        m = r.get("margin", np.nan)
        gap = (margin - m) if np.isfinite(m) and m < margin else (0.0 if np.isfinite(m) else 1e3)
        return 1e3 + gap + (0.0 if r.get("contained_nominal", False) else 10.0) + \
            (0.0 if not events or r.get("contained_events", False) else 10.0)

    res = so.differential_evolution(fun, [k.bounds for k in kn], maxiter=maxiter,
                                    popsize=popsize, seed=seed, init=init, polish=False,
                                    tol=0.0, updating="immediate")
    best = dict(design(res.x))          # (evaluated, and so in the table, before it is built)
    best["objective"] = share(best)
    df, proofs = _table(case, kn, list(cache.values()), feasible, share, events, prove, budget,
                        margin)
    return TuneResult(case=case, knobs=kn, objective=objective, margin=margin, events=events,
                      candidates=df, best=best, best_feasible=feasible(best),
                      proofs=proofs, seconds=time.perf_counter() - t0,
                      evaluations=len(cache), prove=prove)


@dataclass(eq=False)
class TuneResult:
    """Result of :func:`dcmg.tune`: every evaluated design (``candidates``, with ``front`` and
    ``verdict``), the best feasible one (``best``) and the front points' proofs.

    Examples
    --------
    >>> import dcmg
    >>> tuned = dcmg.tune(dcmg.load_case("paper4", scheme="4"),
    ...                   "controller.B_lambda:0.5:2,controller.tau_p:1:100:log", objective="nominal",
    ...                   events=False, maxiter=0, popsize=1, points=3, samples=0, search=False)
    >>> [k.path for k in tuned.knobs], [k.log for k in tuned.knobs]
    (['controller.B_lambda', 'controller.tau_p'], [False, True])
    >>> len(tuned.candidates) == tuned.evaluations      # one row per evaluated design
    True
    >>> bool(tuned.front["front"].all())                # the Pareto front's rows
    True
    >>> sorted(p.name for p in tuned.save("out/tune"))
    ['candidates.csv', 'front.csv', 'front.png', 'manifest.json', 'tune.json']
    """

    case: Case
    knobs: list
    objective: str
    margin: float
    events: bool
    candidates: object               # pandas.DataFrame
    best: dict
    best_feasible: bool
    proofs: dict = field(default_factory=dict)
    seconds: float = 0.0
    evaluations: int = 0
    prove: bool = False

    @property
    def best_objective(self) -> float:
        """The objective (sharing deviation) of the best design."""
        return float(self.best.get("objective", float("nan")))

    @property
    def front(self):
        """The Pareto front (rows of ``candidates``), by increasing sharing deviation."""
        return self.candidates[self.candidates["front"]].sort_values("objective")

    def to_dict(self) -> dict:
        cols = [k.path for k in self.knobs] + ["margin", "objective", "slowest_rate", "verdict"]
        fr = self.front
        return {"case": self.case.name, "scheme": self.case.variant,
                "knobs": [{"path": k.path, "lo": k.lo, "hi": k.hi, "log": k.log}
                          for k in self.knobs],
                "objective": self.objective, "margin_required": self.margin,
                "events": self.events, "evaluations": self.evaluations,
                "seconds": self.seconds,
                "best": {k: v for k, v in self.best.items() if k != "witness"},
                "best_feasible": self.best_feasible,
                "front": fr[[c for c in cols if c in fr]].to_dict("records"),
                "proofs": {str(k): v for k, v in self.proofs.items()}}

    def to_frame(self):
        return self.candidates

    def save(self, out: str | Path) -> list[Path]:
        """``tune.json``, ``candidates.csv``, ``front.csv`` and ``front.png`` into ``out``."""
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        df = self.candidates.drop(columns=["witness"], errors="ignore")
        return [write_text(out / "tune.json", to_json(self.to_dict())),
                write_frame(df, out / "candidates.csv"),
                write_frame(self.front.drop(columns=["witness"], errors="ignore"),
                            out / "front.csv"),
                *save_figures(self.plot(), out / "front.png")]

    def plot(self):
        """Sharing deviation against certificate margin, every design and the front."""
        from ..plotting import plot_tune

        return plot_tune(self)
