"""Case Study 3 (Sec. V-C, Fig. 5, Table III): small-signal analysis of Scheme 4."""

from __future__ import annotations

import numpy as np

from .. import eig, simulate, sweep
from ..metrics import saturated
from ..model import Layout
from .claims import (
    FIGURE_TOL,
    NEGLIGIBLE,
    NOT_CHECKABLE,
    Check,
    Claim,
    is_reduced,
    verdict_of,
    verdict_of_checks,
)
from .context import Context
from .measure import eigen_spread, saturation_level_mask

TAU_RANGE = (0.01, 100.0)
ALPHA_RANGE = (1e-11, 50.0)
TAU_BASE = 10.0


def compute(ctx: Context) -> dict:
    n, na = (40, 12) if ctx.quick or ctx.screening else (200, 40)
    case = ctx.load("paper4", "4")
    tag = f" [{ctx.alternative.id}]" if ctx.alternative else ""
    er = eig(case)
    taus = np.unique(np.concatenate([np.geomspace(*TAU_RANGE, n), [TAU_BASE]]))
    st = sweep(case, "controller.tau_p", taus, tie=["controller.tau_d"],
               progress=lambda k, m: ctx.report("CS3 sweep of tau_p = tau_d" + tag, k, m))
    alphas = np.geomspace(*ALPHA_RANGE, na)
    sa = sweep(case, "controller.alpha", alphas,
               progress=lambda k, m: ctx.report("CS3 sweep of alpha" + tag, k, m))
    out = {"case": case, "eig": er, "tau_sweep": st, "alpha_sweep": sa, "settings": {
        "tau_points": int(taus.size), "alpha_points": na, "tau_range": list(TAU_RANGE),
        "alpha_range": list(ALPHA_RANGE)}}
    out["outage"] = eig(case, operating_point="outage")
    if ctx.screening:
        return out
    # beyond the paper: a saturated state of the Scheme 4 run, linearized as a frozen state
    T = saturated_time(simulate(case))
    out["frozen_t"] = T
    if T is not None:
        out["frozen"] = eig(case, state_at=T)
        out["alpha_frozen"] = sweep(case, "controller.alpha", alphas, state_at=T,
                                    progress=lambda k, m: ctx.report("CS3 alpha at a saturated "
                                                                     "state" + tag, k, m))
    return out


def saturated_time(traj) -> float | None:
    """The output time (in the DG1-outage window, else any window) with the most DGs saturated
    (leakage active), the latest such time: a saturated state of the run."""
    sat = saturation_level_mask(traj).sum(axis=1)
    if not sat.any():
        return None
    out_win = np.array([bool(w.op.dg_off[0]) for w in traj.windows])[traj.window_index]
    pool = np.flatnonzero(out_win & (sat > 0)) if np.any(out_win & (sat > 0)) else \
        np.flatnonzero(sat > 0)
    best = pool[sat[pool] == sat[pool].max()]
    return float(traj.t[best[-1]])


def _n_sat(er) -> tuple[int, int]:
    """Saturated and connected DGs at the linearization state of an EigenResult."""
    c, n = er.case.controller, er.case.network
    v = er.y[Layout.of(n, c).v]
    on = er.op.dg_on
    return int((on & saturated(v, c.v_pos, c.v_neg)).sum()), int(on.sum())


def claims(data: dict, ctx: Context) -> list[Claim]:
    er, st, sa = data["eig"], data["tau_sweep"], data["alpha_sweep"]
    out: list[Claim] = []
    eqt = er.equilibrium_table
    lam = np.array(list(eqt["lambda"].values()))
    zet = np.array(list(eqt["zeta"].values()))
    ok_l = bool(np.all(np.round(lam, 4) == -0.31))
    ok_z = bool(np.all(np.round(np.abs(zet), 2) == 0.0))
    out.append(Claim(
        "cs3_equilibrium", "CS3", "Sec. V-C, Table III",
        "Equilibrium with B_zeta = 1e-3, B_v = 1e-5 (Scheme 4): lambda = -0.3100 and zeta = 0.00 on "
        "every DG", "reproduced if lambda rounds to -0.3100 (the table's four decimals) and zeta to "
        "0.00 (two decimals) on every DG",
        f"lambda = {np.round(lam, 5).tolist()}, zeta = {[float(f'{z:.2g}') for z in zet]}",
        verdict_of([ok_l, ok_z]), study="CS3",
        reason="" if ok_l and ok_z else "the equilibrium differs from the table at its precision"))
    n_sat, m = _n_sat(er)
    out.append(Claim(
        "cs3_unsaturated", "CS3", "Sec. V-C",
        "At the normal-operation equilibrium the voltages remain within the saturation limits: the "
        "leakage function is inactive", "reproduced if no DG's v is beyond the leakage knees "
        "(v_neg <= v <= v_pos) at the equilibrium",
        f"{n_sat} of {m} DGs saturated at the equilibrium", verdict_of([n_sat == 0]), study="CS3",
        reason="" if n_sat == 0 else "a DG is saturated at the normal-operation equilibrium"))
    out.append(Claim(
        "cs3_tau_stable", "CS3", "Sec. V-C, Fig. 5(a)-(b)",
        "The system remains stable for all tau_p = tau_d of the sweep",
        f"reproduced if every eigenvalue has a negative real part at every point of the sweep "
        f"(the paper gives no range; dcmg sweeps {TAU_RANGE[0]:g}-{TAU_RANGE[1]:g} s, "
        f"{st.values.size} points)", f"largest real part over the sweep {st.max_real.max():.3e} 1/s",
        verdict_of([bool(st.stable.all())]), study="CS3",
        reason="" if st.stable.all() else "an eigenvalue crosses into the right half plane"))
    k0 = int(np.argmin(st.values))
    kb = int(np.argmin(np.abs(st.values - TAU_BASE)))
    margin = -st.max_real
    damp = np.array([min_damping(ev) for ev in st.eigenvalues])
    checks = [Check("slowest decay rate -max Re",
                    f"{margin[k0]:.3e} 1/s at tau = {st.values[k0]:g} s, {margin[kb]:.3e} 1/s at "
                    f"{st.values[kb]:g} s", is_reduced(margin[k0], margin[kb], NEGLIGIBLE)),
              Check("smallest damping ratio",
                    f"{damp[k0]:.3g} at tau = {st.values[k0]:g} s, {damp[kb]:.3g} at "
                    f"{st.values[kb]:g} s", is_reduced(damp[k0], damp[kb], NEGLIGIBLE),
                    counts=False)]
    out.append(Claim(
        "cs3_tau_margin", "CS3", "Sec. V-C, Fig. 5(a)-(b)",
        "Faster communication (smaller tau_p = tau_d) reduces the stability margins: the "
        "convergence rates approach zero when the communication rates increase",
        f"reproduced if the slowest decay rate -max Re at the fastest communication of the sweep is "
        f"lower than at the base case tau = {TAU_BASE:g} s by more than {NEGLIGIBLE:.0%} (the "
        "smallest damping ratio is reported beside it)",
        "; ".join(f"{c.label}: {c.measured}" for c in checks),
        verdict_of_checks(checks), checks=checks, study="CS3",
        reason="" if checks[0].ok else (
            f"the slowest decay rate grows with faster communication ({margin[k0]:.2e} 1/s at "
            f"{st.values[k0]:g} s against {margin[kb]:.2e} 1/s at {st.values[kb]:g} s)"
            + (f"; it approaches zero the other way, as tau grows ({margin[-1]:.2e} 1/s at "
               f"{st.values[-1]:g} s)" if margin[-1] < margin[kb] else ""))))
    ptp, rel = eigen_spread(sa.eigenvalues)
    ok = rel <= FIGURE_TOL
    out.append(Claim(
        "cs3_alpha_normal", "CS3", "Sec. V-C, Fig. 5(c)",
        "At the normal-operation equilibrium the eigenvalues are kept constant over the sweep of "
        "alpha (the leakage has negligible impact on small-signal stability)",
        f"reproduced if no eigenvalue moves by more than {FIGURE_TOL:.0%} of its magnitude over "
        f"alpha in [{ALPHA_RANGE[0]:g}, {ALPHA_RANGE[1]:g}] ({sa.values.size} points)",
        f"largest change of an eigenvalue {ptp:.2e} 1/s ({rel:.1e} of its magnitude)",
        verdict_of([ok]), study="CS3",
        reason="" if ok else "an eigenvalue moves with alpha at the normal-operation equilibrium"))
    n_out, m_out = _n_sat(data["outage"])
    T = data.get("frozen_t")
    extra = ""
    if T is not None and "alpha_frozen" in data:
        fp, _ = eigen_spread(data["alpha_frozen"].eigenvalues)
        ns, ms = _n_sat(data["frozen"])
        extra = (f"; at the saturated state of dcmg's Scheme 4 run at t = {T:g} s ({ns} of {ms} DGs "
                 f"beyond the knees; a frozen state, not an equilibrium) the eigenvalues move by up "
                 f"to {fp:.3g} 1/s over the same alpha range")
    out.append(Claim(
        "cs3_alpha_saturated", "CS3", "Sec. V-C, Fig. 5(c)",
        "With DG1 and Load 4 disconnected the DG voltages saturate and the leakage is active, so "
        "small-signal analysis alone is not sufficient to guarantee stability there",
        "the paper computes no eigenvalues at a saturated point: not checkable",
        f"the equilibrium with DG1 and Load 4 out has {n_out} of {m_out} DGs saturated" + extra,
        NOT_CHECKABLE, "the statement is an argument, not a computed result; dcmg's figures are "
        "shown for information", study="CS3"))
    return out


def min_damping(ev: np.ndarray) -> float:
    osc = np.abs(ev.imag) > 1e-9 * np.abs(ev)
    if not osc.any():
        return 1.0
    e = ev[osc]
    return float(np.min(-e.real / np.abs(e)))
