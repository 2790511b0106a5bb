"""``dcmg reproduce``: run the paper's case studies 1-4 and set each of its results beside dcmg's.

Each case study returns figures, tables and *claims*: a checkable statement of the paper, the
figure dcmg measures, and a verdict (``reproduced``, ``not reproduced`` with the most likely
reason, or ``not checkable``). Nothing is forced to agree: the verdict is computed from the
measured value with the rule written next to it. The run is deterministic (fixed seeds) and the
report (:mod:`dcmg.report`) records the version, the parameters and the run times.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import __version__
from .analysis.certificate import case_study_1
from .analysis.eigen import eig, sweep
from .casefile import load_case
from .simulate import simulate

CASE_STUDIES = ("CS1", "CS2", "CS3", "CS4")
REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE = "reproduced", "not reproduced", "not checkable"


@dataclass
class Claim:
    id: str
    case_study: str
    paper: str          # what the paper says
    measured: str       # dcmg's figure
    verdict: str
    rule: str = ""      # how the verdict follows from the measurement
    reason: str = ""    # most likely reason when not reproduced


@dataclass
class Figure:
    id: str
    case_study: str
    title: str
    caption: str
    fig: object         # matplotlib figure


@dataclass
class Table:
    id: str
    case_study: str
    title: str
    caption: str
    frame: object       # pandas DataFrame


@dataclass
class Report:
    quick: bool
    claims: list[Claim] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    version: str = __version__

    def claims_frame(self):
        import pandas as pd

        return pd.DataFrame([c.__dict__ for c in self.claims])

    def save(self, out) -> list:
        """Write ``index.html``, every figure as PNG and PDF, every table and the claims as CSV."""
        from .report import write_report

        return write_report(self, out)


def _v(ok: bool) -> str:
    return REPRODUCED if ok else NOT_REPRODUCED


def _ctrl_caption(case) -> str:
    c = case.controller
    f = lambda a: f"{float(np.max(a)):g}"  # noqa: E731
    return (f"case {case.name}, scheme {case.variant or '-'}: tau = {f(c.tau)} s, tau_p = {f(c.tau_p)} s, "
            f"tau_d = {f(c.tau_d)} s, alpha = {f(c.alpha)}, k = {c.k:g}, k_p = {f(c.k_p)}, "
            f"D1 = {f(c.D1)} V, D2 = {f(c.D2)} V, B_v = {f(c.B_v)}, B_zeta = {f(c.B_zeta)}, "
            f"B_lambda = {f(c.B_lambda)}, I_rated = {np.round(case.network.I_rated, 2).tolist()} A")


# --- case study 1 -----------------------------------------------------------------------------

def cs1(r: Report, quick: bool) -> None:
    kw = dict(points=41, samples=300, maxiter=15) if quick else dict(points=201, samples=2000,
                                                                     maxiter=60)
    r.settings["CS1"] = {**kw, "box": [-2.0, 2.0], "seed": 0}
    cs = case_study_1("paper4", lambda_min=-2.0, lambda_max=2.0, seed=0, **kw)
    df = cs.to_frame()
    r.figures.append(Figure(
        "cs1_monotonicity", "CS1", "Case Study 1: entries of dM/dlambda|sym on lambda = s 1",
        "Diagonal (solid) and off-diagonal (dashed) entries of the symmetric part of dM/dlambda and "
        "its smallest eigenvalue (black) along the consensus line, paper4 Schemes 1-5 (B_v = 1e-5, "
        f"B_zeta = 1e-3); box [-2, 2]^4, {kw['points']} line points, {kw['samples']} random "
        "samples, differential-evolution worst case (seed 0).", cs.plot()))
    r.tables.append(Table("cs1_verdicts", "CS1", "Case Study 1: Assumption 4 per scheme",
                          "dcmg's verdict beside the paper's statement for each scheme.",
                          df[["assumption4", "min_eig", "diag_dominance_margin", "witness_lambda",
                              "consensus_min_eig", "paper_assumption4", "paper_says"]]))
    for s in df.index:
        row = df.loc[s]
        paper = row["paper_assumption4"]
        meas = (f"Assumption 4 {row['assumption4']}: smallest eigenvalue {row['min_eig']:.3g}"
                + (f" at lambda = {np.round(row['witness_lambda'], 3).tolist()}"
                   if row["witness_lambda"] else ""))
        if paper == "inconclusive":
            r.claims.append(Claim(f"cs1_scheme{s}", "CS1", f"Scheme {s}: {row['paper_says']}", meas,
                                  NOT_CHECKABLE, "the paper draws no conclusion for this scheme"))
            continue
        holds = paper in ("holds", "likely holds")
        ok = (row["assumption4"] == "holds") == holds
        r.claims.append(Claim(
            f"cs1_scheme{s}", "CS1", f"Scheme {s}: {row['paper_says']}", meas, _v(ok),
            rule=f"reproduced if dcmg finds Assumption 4 {'holding' if holds else 'failing'} over the box",
            reason="" if ok else (
                "where some DGs saturate while the others regulate, the regulating integrators pin "
                "Lambda I = sigma(lambda) and the saturated DG's current takes up the rest of the "
                "load: dM/dlambda gets one-sided off-diagonal entries of about 1.3, its symmetric "
                "part is indefinite (checked against an independent full-model solve); the paper "
                "evaluated selected entries only, and B_lambda = 0.2 is smaller than the coupling")))


# --- case study 2 -----------------------------------------------------------------------------

def _peak_after(traj, t0, dt=2.0):
    sel = (traj.t >= t0) & (traj.t <= t0 + dt)
    base = traj.I_G[np.searchsorted(traj.t, t0) - 1]
    return float(np.max(np.abs(traj.I_G[sel] - base)))


def cs2(r: Report, quick: bool) -> None:
    import matplotlib.pyplot as plt

    from .plotting import _panel

    trajs = {s: simulate(load_case("paper4", scheme=s)) for s in ("4", "5", "pi")}
    fig, axes = plt.subplots(3, 3, figsize=(15, 10.5), squeeze=False)
    for row, (s, tr) in zip(axes, trajs.items(), strict=True):
        for ax, key in zip(row, ("dg_voltages", "dg_currents", "integration_errors"), strict=True):
            _panel(ax, tr, key)
            ax.set_title(f"scheme {s}: {ax.get_title()}", fontsize=9)
    fig.tight_layout()
    r.figures.append(Figure(
        "cs2_simulations", "CS2", "Case Study 2: Scheme 4, Scheme 5 and the PI variant",
        "DG voltages u, DG currents and integration errors Lambda I_G - sigma(lambda) through the "
        "event table (control at 10 s; Load 1 I_cte x1.25 at 50 s, x0.85 at 100 s; Load 3 G x1.15 "
        "at 75 s; DG1 out 150-220 s; Load 4 out 300-370 s). Rows: "
        + "; ".join(_ctrl_caption(tr.case) for tr in trajs.values()), fig))
    import pandas as pd

    rows = []
    for s, tr in trajs.items():
        for w in tr.summary()["windows"]:
            rows.append({"scheme": s, "start": w["start"], "end": w["end"],
                         "events": "; ".join(w["events"]), "sharing_spread_end": w["sharing_spread_end"],
                         "lambda_spread_end": w["lambda_spread_end"],
                         "max_abs_integration_error_end": w["max_abs_integration_error_end"],
                         "saturated_end": ",".join(w["saturated_end"])})
    wdf = pd.DataFrame(rows)
    r.tables.append(Table("cs2_windows", "CS2", "Case Study 2: end of every event window",
                          "Sharing spread max(I/I_rated) - min(I/I_rated), lambda spread and the "
                          "largest integration error at the end of each window; DGs whose leakage is "
                          "active (v beyond the knees).", wdf))
    c4 = trajs["4"].case.controller
    for s, tr in trajs.items():
        sm = tr.summary()
        r.claims.append(Claim(
            f"cs2_containment_{s}", "CS2", f"Scheme {s}: the DG voltages stay within [V_min, V_max] "
            "under all events", f"u in [{sm['u_min']:.3f}, {sm['u_max']:.3f}] V, band "
            f"[{sm['V_min']:.3f}, {sm['V_max']:.3f}] V", _v(sm["voltage_containment"]),
            rule="reproduced if every connected DG voltage is in the band at every output time"))

    def sat_windows(tr):
        edge = 0.02 * tr.case.controller.D
        c = tr.case.controller
        out = []
        for k, w in enumerate(tr.windows):
            sel = (tr.window_index == k) & tr.dg_on.any(axis=1)
            u = np.where(tr.dg_on[sel], tr.u[sel], np.nan)
            if np.nanmax(u) >= c.V_max - edge or np.nanmin(u) <= c.V_min + edge:
                out.append(f"{w.start:g}-{w.end:g}")
        return out

    sw4 = sat_windows(trajs["4"])
    expected = {"150-220", "300-370"}
    ok = set(sw4) <= expected and bool(sw4)
    r.claims.append(Claim(
        "cs2_s4_saturation", "CS2", "Scheme 4: the voltages reach their saturation levels only when "
        "DG1 and Load 4 are disconnected", f"DG voltages within 2 % of D of a band edge in the windows "
        f"[s] {', '.join(sw4) or 'none'}", _v(ok),
        rule="reproduced if saturation occurs only in the 150-220 s and 300-370 s windows",
        reason="" if ok else (
            "with the start rule of NOTES.md (controller states zero at activation) lambda = 0 gives "
            "sigma = 1 p.u. while the load draws about 0.7 p.u. of the ratings: the DGs wind up into "
            "saturation right after activation and, with alpha = 1e-11, unwind slowly")))
    w4 = wdf[(wdf.scheme == "4") & (wdf.start >= 10)]
    worst = float(w4.max_abs_integration_error_end.max())
    r.claims.append(Claim(
        "cs2_s4_errors", "CS2", "Scheme 4: the integration errors converge to zero in steady state "
        "(near-optimal proportional sharing after every event)", f"largest integration error at the "
        f"end of a window after activation: {worst:.3g} p.u. (window ends: "
        f"{np.round(w4.max_abs_integration_error_end.to_numpy(), 3).tolist()})", _v(worst < 0.05),
        rule="reproduced if every window after activation ends with |integration error| < 0.05 p.u.",
        reason="" if worst < 0.05 else (
            "saturated DGs (wound-up integrators) have not unwound by the end of some windows; the "
            "windows are 25-80 s long, the unwinding takes longer")))
    w5 = wdf[wdf.scheme == "5"].set_index("start")
    d1, d4 = float(w5.loc[150.0, "sharing_spread_end"]), float(w5.loc[300.0, "sharing_spread_end"])
    ok = abs(d1 - 0.16) <= 0.05 and abs(d4 - 0.30) <= 0.05
    r.claims.append(Claim(
        "cs2_s5_deviation", "CS2", "Scheme 5: the sharing deviates by 16 % during the DG1 "
        "disconnection and by 30 % during the Load 4 disconnection",
        f"sharing spread at the end of the windows: DG1 out {100 * d1:.1f} %, Load 4 out "
        f"{100 * d4:.1f} %", _v(ok), rule="reproduced if both are within 5 points of the paper's",
        reason="" if ok else (
            "the paper does not define its deviation measure (dcmg uses max - min of I/I_rated at the "
            "end of the window) nor lambda* (dcmg: the normal-operation consensus value); the "
            "wind-up after activation also shifts the states at the disconnections")))
    peaks = {s: [_peak_after(trajs[s], t) for t in (150.0, 220.0, 300.0, 370.0)] for s in ("4", "pi")}
    ok = all(p < q for p, q in zip(peaks["pi"], peaks["4"], strict=True))
    r.claims.append(Claim(
        "cs2_pi_peaks", "CS2", "PI variant: the proportional term significantly reduces the current "
        "peaks when DG1 and Load 4 are disconnected (and reconnected)",
        "largest |I_G - I_G(before)| in the 2 s after t = 150, 220, 300, 370 s: scheme 4 "
        f"{np.round(peaks['4'], 2).tolist()} A, PI {np.round(peaks['pi'], 2).tolist()} A", _v(ok),
        rule="reproduced if the PI peak is lower at each of the four events",
        reason="" if ok else "the proportional channel acts on Lambda I_G - lambda, which the "
        "breaker steps change in both directions"))
    wp = wdf[(wdf.scheme == "pi") & (wdf.start >= 10)]
    worst = float(wp.max_abs_integration_error_end.max())
    r.claims.append(Claim(
        "cs2_pi_errors", "CS2", "PI variant: the integration errors converge to zero in steady state "
        "under all events", f"largest integration error at the end of a window after activation: "
        f"{worst:.3g} p.u.", _v(worst < 0.05),
        rule="reproduced if every window after activation ends with |integration error| < 0.05 p.u.",
        reason="" if worst < 0.05 else "wound-up integrators have not unwound by the window ends"))
    um = trajs["pi"].summary()["u_max"]
    ok = um < c4.V_max - 1e-3
    r.claims.append(Claim(
        "cs2_pi_vmax", "CS2", "PI variant: the voltages do not reach V_max under these operating "
        "conditions", f"largest DG voltage {um:.3f} V (V_max = {c4.V_max:.3f} V)", _v(ok),
        rule="reproduced if max u < V_max - 1 mV"))


# --- case study 3 -----------------------------------------------------------------------------

def cs3(r: Report, quick: bool) -> None:
    import pandas as pd

    n = 40 if quick else 200
    na = 12 if quick else 40
    r.settings["CS3"] = {"tau_points": n, "alpha_points": na, "tau_range": [0.01, 100.0],
                         "alpha_range": [1e-11, 50.0]}
    case = load_case("paper4", scheme="4")
    er = eig(case)
    eqt = er.equilibrium_table
    tab = pd.DataFrame({"lambda": eqt["lambda"], "zeta": eqt["zeta"]}).T
    r.tables.append(Table("cs3_equilibrium", "CS3", "Case Study 3: the equilibrium (B_zeta = 1e-3, "
                          "B_v = 1e-5, Scheme 4)", "lambda and zeta per DG at the normal-operation "
                          "equilibrium (the paper's table: lambda = -0.3100, zeta = 0.00).", tab))
    lam = np.array(list(eqt["lambda"].values()))
    zet = np.array(list(eqt["zeta"].values()))
    ok = bool(np.all(np.round(lam, 4) == -0.31) and np.all(np.abs(zet) < 0.005))
    r.claims.append(Claim("cs3_equilibrium", "CS3", "Equilibrium: lambda = -0.3100 and zeta = 0.00 "
                          "on every DG", f"lambda = {np.round(lam, 5).tolist()}, zeta = "
                          f"{np.round(zet, 8).tolist()}", _v(ok),
                          rule="reproduced if lambda rounds to -0.3100 and |zeta| < 0.005"))
    vals = np.geomspace(0.01, 100.0, n)
    st = sweep(case, "controller.tau_p", vals, tie=["controller.tau_d"])
    r.figures.append(Figure("cs3_tau_sweep", "CS3", "Case Study 3: eigenvalues for a sweep of "
                            "tau_p = tau_d", f"{n} log-spaced values in [0.01, 100] s, normal "
                            "operation; right: zoom near the imaginary axis. " + _ctrl_caption(case),
                            st.plot()))
    r.claims.append(Claim("cs3_tau_stable", "CS3", "The system remains stable for all tau_p, tau_d "
                          "of the sweep", f"largest real part over the sweep {st.max_real.max():.3e} "
                          "1/s", _v(bool(st.stable.all())), rule="reproduced if every point is stable"))
    fast, slow = float(st.max_real[0]), float(st.max_real[-1])
    r.claims.append(Claim(
        "cs3_tau_margin", "CS3", "Faster communication (smaller tau_p, tau_d) reduces the stability "
        "margins: the convergence rates approach zero", f"slowest mode: {fast:.3e} 1/s at tau = 0.01 s, "
        f"{slow:.3e} 1/s at tau = 100 s", _v(fast > slow), rule="reproduced if the slowest mode is "
        "closer to zero for fast communication than for slow", reason="" if fast > slow else (
            "in dcmg the slowest rate grows with faster communication; the paper's wording ('when "
            "increasing the communication rates') may refer to growing time constants, which does "
            "agree")))
    av = np.geomspace(1e-11, 50.0, na)
    for opname in ("normal", "saturated"):
        sa = sweep(case, "controller.alpha", av, operating_point=opname)
        ptp = float(np.max(np.ptp(np.sort(sa.eigenvalues.real, axis=1), axis=0)))
        r.figures.append(Figure(
            f"cs3_alpha_{opname}", "CS3", f"Case Study 3: eigenvalues for a sweep of alpha "
            f"({opname} operating point)", f"{na} log-spaced alpha in [1e-11, 50]; "
            + ("all units connected" if opname == "normal" else "DG1 and Load 4 disconnected")
            + ". " + _ctrl_caption(case), sa.plot()))
        if opname == "normal":
            r.claims.append(Claim("cs3_alpha_normal", "CS3", "At the normal-operation equilibrium "
                                  "the eigenvalues do not depend on alpha", f"peak-to-peak change of "
                                  f"the sorted real parts {ptp:.2e} 1/s", _v(ptp < 1e-6),
                                  rule="reproduced if the change is below 1e-6 1/s"))
        else:
            from .metrics import saturated

            sat = eig(case, operating_point="saturated")
            v = sat.y[_v_slice(sat)]
            n_sat = int((sat.op.dg_on & saturated(v, case.controller.v_pos,
                                                  case.controller.v_neg)).sum())
            r.claims.append(Claim(
                "cs3_alpha_saturated", "CS3", "With DG1 and Load 4 disconnected the DG voltages "
                "saturate, the leakage is active and the small-signal picture depends on alpha "
                "(small-signal analysis alone is not enough)", f"{n_sat} DG(s) saturated at that "
                f"equilibrium; peak-to-peak change of the eigenvalues over alpha {ptp:.2e} 1/s",
                _v(n_sat > 0 and ptp > 1e-6), rule="reproduced if the equilibrium is saturated and "
                "the eigenvalues move with alpha", reason=(
                    "in dcmg this operating point's equilibrium is not saturated (exact sharing, all "
                    "voltages inside the band): the saturation the paper shows there is a transient "
                    "of the simulation, not a steady state")))


def _v_slice(er):
    from .model import Layout

    n = er.case.network
    return Layout(n.n_dg, n.n_line, n.n_bus).v


# --- case study 4 -----------------------------------------------------------------------------

def cs4(r: Report, quick: bool) -> None:
    import matplotlib.pyplot as plt

    from .plotting import _panel

    case = load_case("ieee33")
    tr = simulate(case)
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8))
    for ax, key in zip(axes, ("dg_voltages", "integration_errors", "bus_voltages"), strict=True):
        _panel(ax, tr, key)
    fig.tight_layout()
    r.figures.append(Figure("cs4_ieee33", "CS4", "Case Study 4: the modified IEEE 33-bus feeder",
                            "(a) generator voltages, (b) integration errors, (c) bus voltages; loads "
                            "on buses 1, 12, 13, 28 x1.25 for 20-30 s, buses 8, 23 x0.5 for 35-45 s, "
                            "DG3 out 55-65 s, buses 21-22 out 80-90 s. " + _ctrl_caption(case), fig))
    sm = tr.summary()
    r.claims.append(Claim("cs4_containment", "CS4", "The DG voltages stay within safe limits "
                          "throughout all events", f"u in [{sm['u_min']:.1f}, {sm['u_max']:.1f}] V, "
                          f"band [{sm['V_min']:.1f}, {sm['V_max']:.1f}] V",
                          _v(sm["voltage_containment"]), rule="reproduced if contained at every "
                          "output time"))
    ws = sm["windows"]
    after = [w for w in ws if w["start"] >= 5.0]
    worst_all = max(w["max_abs_integration_error_end"] for w in after)
    worst_ev = max(w["max_abs_integration_error_end"] for w in after if w["start"] >= 20.0)
    ok = worst_all < 0.05
    r.claims.append(Claim(
        "cs4_consensus", "CS4", "The DGs reach consensus and the integration errors converge to zero "
        "during and after all events", f"largest integration error at a window end: {worst_all:.3g} "
        f"p.u. (from the first load event on: {worst_ev:.3g}); largest lambda spread "
        f"{max(w['lambda_spread_end'] for w in after):.2e}", _v(ok),
        rule="reproduced if every window after activation ends with |integration error| < 0.05 p.u.",
        reason="" if ok else ("the activation window (5-20 s) ends before DG1 has unwound from its "
                              "initial saturation; every later window meets it")))
    V = tr.V_N
    lo, hi = float(V.min()), float(V.max())
    Vn = case.network.V_n
    ok = lo >= 0.9 * Vn and hi <= 1.1 * Vn
    r.claims.append(Claim("cs4_bus_voltages", "CS4", "All bus voltages operate at acceptable values "
                          "and are stable", f"bus voltages in [{lo:.0f}, {hi:.0f}] V = "
                          f"[{lo / Vn:.3f}, {hi / Vn:.3f}] V_n", _v(ok),
                          rule="reproduced if within [0.9, 1.1] V_n (a usual distribution band; the "
                          "paper gives none)"))


RUNNERS = {"CS1": cs1, "CS2": cs2, "CS3": cs3, "CS4": cs4}


def reproduce(out: str | None = "out/reproduce", only: list[str] | None = None, quick: bool = False,
              progress: Callable[[str, int, int], None] | None = None) -> Report:
    """Run the paper's case studies and write the report.

    Parameters
    ----------
    out : str or None
        Output directory (``index.html``, PNG/PDF figures, CSV tables); ``None`` writes nothing.
    only : list of str
        Case studies to run (``CS1``..``CS4``); all by default.
    quick : bool
        Coarser certificate grids and sweeps (for CI).
    progress : callable
        ``progress(name, k, n)`` before each case study.
    """
    from .errors import InputError

    names = list(CASE_STUDIES) if not only else [s.strip().upper() for s in only]
    bad = [s for s in names if s not in RUNNERS]
    if bad:
        raise InputError(f"--only {','.join(bad)}: unknown case study (known: {', '.join(CASE_STUDIES)})")
    r = Report(quick=quick)
    r.settings["case_studies"] = names
    t_all = time.perf_counter()
    for k, name in enumerate(names):
        if progress:
            progress(name, k, len(names))
        t0 = time.perf_counter()
        RUNNERS[name](r, quick)
        r.timings[name] = time.perf_counter() - t0
    r.timings["total"] = time.perf_counter() - t_all
    if progress:
        progress("writing the report", len(names), len(names))
    if out is not None:
        r.save(out)
    return r
