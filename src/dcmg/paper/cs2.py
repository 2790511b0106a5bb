"""Case Study 2 (Sec. V-B, Fig. 4, Table II): Schemes 4, 5 and the PI variant through the events."""

from __future__ import annotations

import numpy as np

from .. import simulate
from ..controllers import current_set_point
from ..controllers import nested_functions as ctl
from .claims import (
    NEGLIGIBLE,
    REPRODUCED,
    SHARING_TOL,
    SIGNIFICANT,
    Check,
    Claim,
    is_increased,
    is_reduced,
    is_within,
    is_zero,
    reduction,
    verdict_of,
    verdict_of_checks,
)
from .context import Context
from .measure import peak_after, window_stats

SCHEMES = ("4", "5", "pi")
#: the paper's panels of Fig. 4: (voltages, currents, integration errors) per scheme
PANELS = {"4": "abc", "5": "def", "pi": "ghi"}
DG1_OUT, LOAD4_OUT = 150.0, 300.0
RECONNECT = (220.0, 370.0)


def compute(ctx: Context) -> dict:
    trajs = {}
    for s in SCHEMES:
        case = ctx.load("paper4", s)
        task = f"CS2 simulation, scheme {s}" + (f" [{ctx.alternative.id}]" if ctx.alternative else "")
        trajs[s] = simulate(case, progress=lambda t, T, task=task: ctx.report(task, t, T))
    return {"trajs": trajs, "stats": {s: window_stats(tr) for s, tr in trajs.items()}}


def _wlabel(w) -> str:
    return f"{w.start:g}-{w.end:g} s ({w.label})"


def _outage(w) -> bool:
    """A window of the paper's DG1 or Load 4 disconnection."""
    return bool(w.dg_off[0] or w.load_off[3])


def claims(data: dict, ctx: Context) -> list[Claim]:
    trajs, stats = data["trajs"], data["stats"]
    out: list[Claim] = []
    for s, tr in trajs.items():
        sm = tr.summary()
        checks = []
        for k, w in enumerate(stats[s]):
            sel = (tr.window_index == k)
            on = tr.dg_on[sel]
            u = tr.u[sel][on]
            lo, hi = (float(u.min()), float(u.max())) if u.size else (np.nan, np.nan)
            ok = bool(u.size == 0 or (lo >= sm["V_min"] and hi <= sm["V_max"]))
            checks.append(Check(_wlabel(w), f"u in [{lo:.3f}, {hi:.3f}] V", ok))
        p = PANELS[s][0]
        out.append(Claim(
            f"cs2_containment_{s}", "CS2", f"Sec. V-B, Fig. 4({p})",
            f"Scheme {s}: the DG voltages stay within [V_min, V_max] under all events",
            "reproduced if every connected DG voltage u is in the band at every output time of "
            "every event window",
            f"u in [{sm['u_min']:.3f}, {sm['u_max']:.3f}] V, band [{sm['V_min']:.3f}, "
            f"{sm['V_max']:.3f}] V", verdict_of_checks(checks), checks=checks, study="CS2",
            reason="" if sm["voltage_containment"] else "a DG voltage leaves the band"))

    # Scheme 4: saturation only during the DG1 and Load 4 outages
    st4 = [w for w in stats["4"] if w.control_on]
    checks = [Check(_wlabel(w), _sat_text(w), bool(w.saturated) == _outage(w)) for w in st4]
    bad = [w for w, c in zip(st4, checks, strict=True) if not c.ok]
    out.append(Claim(
        "cs2_s4_saturation", "CS2", "Sec. V-B, Fig. 4(a)",
        "Scheme 4: the DG voltages reach their maximum or minimum saturation levels only when DG1 "
        "and Load 4 are disconnected",
        "per event window after activation: reproduced if a DG is saturated (its leakage active: "
        "v beyond a knee, which with D2 = 0 is its voltage within v_tol of a band edge) in the "
        "DG1-out and Load4-out windows and in no other (a saturation carried over from an "
        "earlier window counts: the paper's voltages leave saturation when the outages end)",
        f"{sum(bool(w.saturated) for w in st4)} of {len(st4)} windows with a DG saturated; "
        f"{len(bad)} disagree with the paper", verdict_of_checks(checks), checks=checks,
        study="CS2", reason="" if not bad else _saturation_reason(bad, trajs["4"])))

    # Scheme 5 saturates more rapidly than Scheme 4 (at the two disconnections)
    checks = []
    for t in (DG1_OUT, LOAD4_OUT):
        w4, w5 = (_window(stats[s], t) for s in ("4", "5"))
        f4, f5 = w4.onset, w5.onset
        both_carried = not np.isfinite(f4) and not np.isfinite(f5) and bool(w4.carried) \
            and bool(w5.carried)
        ok = bool(np.isfinite(f5) and (not np.isfinite(f4) or f5 < (1.0 - NEGLIGIBLE) * f4))
        checks.append(Check(
            f"t = {t:g} s ({w4.label})",
            f"new saturation after the event: Scheme 4 {_t(f4)}, Scheme 5 {_t(f5)}"
            + (f" (at the event already saturated: Scheme 4 {', '.join(w4.carried) or 'none'}, "
               f"Scheme 5 {', '.join(w5.carried) or 'none'})" if w4.carried or w5.carried else ""),
            ok, counts=not both_carried))
    out.append(Claim(
        "cs2_s5_faster", "CS2", "Sec. V-B, Fig. 4(a),(d)",
        "Scheme 5: the DGs reach voltage saturation more rapidly than under Scheme 4",
        f"at each disconnection (DG1 at 150 s, Load 4 at 300 s): reproduced if a DG that is not "
        f"saturated at the event saturates (leakage active) at least {NEGLIGIBLE:.0%} sooner "
        "under Scheme 5 than under Scheme 4 (crossing times interpolated between output times); "
        "an event at which no DG can newly saturate under either scheme is reported, not counted",
        _joined(checks), verdict_of_checks(checks), checks=checks, study="CS2",
        reason="" if verdict_of_checks(checks) == REPRODUCED else (
            "no event is left to compare: every DG that saturates is already saturated at the "
            "event" if not any(c.counts for c in checks) else
            "saturation is not reached sooner under Scheme 5 at every counted disconnection")))

    checks = []
    for t in (DG1_OUT, LOAD4_OUT):
        w4, w5 = (_window(stats[s], t) for s in ("4", "5"))
        checks.append(Check(f"end of {_wlabel(w4)}",
                            f"mean lambda: Scheme 4 {w4.lambda_mean_end:.3f}, Scheme 5 "
                            f"{w5.lambda_mean_end:.3f}",
                            is_increased(w5.lambda_mean_end, w4.lambda_mean_end)))
    out.append(Claim(
        "cs2_s5_lambda", "CS2", "Sec. V-B, Fig. 4(d)",
        "Scheme 5: the virtual leakage increases the consensus value of lambda",
        "at the end of the DG1-out and Load4-out windows: reproduced if the mean lambda of the "
        "connected DGs is higher under Scheme 5 than under Scheme 4 by more than 5 % of its "
        "magnitude", _joined(checks), verdict_of_checks(checks),
        checks=checks, study="CS2", reason="" if all(c.ok for c in checks) else
        "lambda is not higher under Scheme 5 at the end of every outage window"))

    def errors_claim(s, cid, paper, key=False):
        sts = [w for w in stats[s] if w.control_on]
        checks = [Check(f"end of {_wlabel(w)}", f"max |integration error| {w.error_end:.3g} p.u.",
                        is_zero(w.error_end)) for w in sts]
        bad = [w for w, c in zip(sts, checks, strict=True) if not c.ok]
        worst = max(sts, key=lambda w: w.error_end)
        p = PANELS[s][2]
        out.append(Claim(
            cid, "CS2", f"Sec. V-B, Fig. 4({p})", paper,
            f"per event window after activation: reproduced if the largest |integration error| "
            f"Lambda I_G - sigma(lambda) at the end of the window is at most {SHARING_TOL:g} p.u. "
            "(the paper's +-5 % tolerance)",
            f"{len(sts) - len(bad)} of {len(sts)} windows end within {SHARING_TOL:g} p.u.; worst "
            f"{worst.error_end:.3g} p.u. at the end of {worst.start:g}-{worst.end:g} s",
            verdict_of_checks(checks), checks=checks, key=key, study="CS2",
            reason="" if not bad else _errors_reason(bad),
            finding="" if not (key and bad) else (
                f"Under Scheme 4 the integration errors do not return to within "
                f"{SHARING_TOL:.0%} by the end of {len(bad)} of the paper's {len(sts)} event "
                f"windows (worst {worst.error_end:.2f} p.u.): proportional current sharing is not "
                "reached within the paper's time windows.")))

    errors_claim("4", "cs2_s4_errors", "Scheme 4: the integration errors approach zero in steady "
                 "state after every event (near-optimal proportional current sharing)", key=True)

    checks, oks_dev = [], []
    for t, target in ((DG1_OUT, 0.16), (LOAD4_OUT, 0.30)):
        w = _window(stats["5"], t)
        ok = is_within(w.error_end, target, 0.05)
        checks.append(Check(f"end of {_wlabel(w)}", f"max |integration error| {100 * w.error_end:.1f} "
                            f"% (paper {100 * target:.0f} %); sharing spread {100 * w.sharing_end:.1f}"
                            " %", ok))
        oks_dev.append(ok)
    out.append(Claim(
        "cs2_s5_deviation", "CS2", "Sec. V-B, Fig. 4(f)",
        "Scheme 5: the integration error does not converge to zero and deviates by 16 % during the "
        "DG1 disconnection and by 30 % during the Load 4 disconnection",
        "reproduced if the largest |integration error| at the end of each outage window is within "
        "5 percentage points of the paper's figure (the sharing spread is reported beside it)",
        _joined(checks), verdict_of(oks_dev), checks=checks, study="CS2",
        reason="" if all(oks_dev) else (
            "the paper's deviation is read off its integration-error panel; dcmg's end-of-window "
            "errors differ from its figures by more than 5 points")))

    checks = []
    for t in (DG1_OUT, LOAD4_OUT):
        w = _window(stats["5"], t)
        checks.append(Check(f"end of {_wlabel(w)}", f"max |integration error| {w.error_end:.3g} p.u.",
                            not is_zero(w.error_end)))
    out.append(Claim(
        "cs2_s5_practical", "CS2", "Sec. V-B, Fig. 4(f)",
        "Scheme 5: practical proportional current sharing (+-5 %) is not achieved under the "
        "significant topology changes (the DG1 and Load 4 disconnections)",
        f"reproduced if the largest |integration error| at the end of each outage window exceeds "
        f"{SHARING_TOL:g} p.u.", _joined(checks), verdict_of_checks(checks),
        checks=checks, study="CS2", reason="" if all(c.ok for c in checks) else
        "the errors return to within 5 % in an outage window"))

    # PI variant
    sm = trajs["pi"].summary()
    cpi = trajs["pi"].case.controller
    ok = sm["u_max"] < cpi.V_max - cpi.v_tol
    out.append(Claim(
        "cs2_pi_vmax", "CS2", "Sec. V-B, Fig. 4(g)",
        "PI variant: the voltages do not reach V_max under these operating conditions",
        "reproduced if the largest connected DG voltage stays below V_max - v_tol (the saturation "
        "level) at every output time", f"largest DG voltage {sm['u_max']:.3f} V (V_max = "
        f"{cpi.V_max:.3f} V, v_tol = {cpi.v_tol:g} V)", verdict_of([ok]), study="CS2",
        reason="" if ok else "a DG voltage reaches the saturation level under the PI variant"))

    # current peaks at the breaker events
    peaks = {sc: {t: peak_after(trajs[sc], t) for t in (DG1_OUT, LOAD4_OUT, *RECONNECT)}
             for sc in ("4", "5", "pi")}
    checks = []
    for sc in ("4", "5"):
        for t in (DG1_OUT, LOAD4_OUT):
            pk = peaks[sc][t]
            checks.append(Check(f"Scheme {sc}, t = {t:g} s",
                                f"largest per-unit overshoot {pk.overshoot_pu_A:.2f} A = "
                                f"{pk.overshoot_pu:.1%} of "
                                f"{trajs[sc].case.network.dgs[pk.dg_pu]}'s rating; largest in "
                                f"amperes {pk.overshoot:.2f} A "
                                f"({trajs[sc].case.network.dgs[pk.dg]}), "
                                f"{1e3 * pk.time:.2g} ms after the event",
                                pk.overshoot_pu > NEGLIGIBLE))
    out.append(Claim(
        "cs2_peaks_emerge", "CS2", "Sec. V-B, Fig. 4(b),(e)",
        "Schemes 4 and 5: transient and sharp current peaks emerge when DG1 and Load 4 are "
        "disconnected",
        f"at each disconnection, for each scheme: reproduced if a DG current overshoots the level "
        f"it settles to (its value 2 s after the event) by more than {NEGLIGIBLE:.0%} of its "
        "rating", _joined(checks), verdict_of_checks(checks), checks=checks, study="CS2",
        reason="" if verdict_of_checks(checks) == REPRODUCED else
        "the currents move to their new levels without a peak beyond them"))

    checks, reductions = [], []
    for t in (DG1_OUT, LOAD4_OUT, *RECONNECT):
        p4, ppi = peaks["4"][t], peaks["pi"][t]
        dis = t in (DG1_OUT, LOAD4_OUT)
        what = "disconnection" if dis else "reconnection"
        checks.append(Check(f"t = {t:g} s ({what}), current overshoot",
                            f"Scheme 4 {p4.overshoot:.2f} A, PI {ppi.overshoot:.2f} A (reduction "
                            f"{reduction(ppi.overshoot, p4.overshoot):.1%})",
                            is_reduced(ppi.overshoot, p4.overshoot), counts=dis))
        checks.append(Check(f"t = {t:g} s ({what}), integration-error peak",
                            f"Scheme 4 {p4.error_peak:.2f} p.u., PI {ppi.error_peak:.2f} p.u. "
                            f"(reduction {reduction(ppi.error_peak, p4.error_peak):.1%})",
                            is_reduced(ppi.error_peak, p4.error_peak), counts=False))
        checks.append(Check(f"t = {t:g} s ({what}), peak including the step",
                            f"Scheme 4 {p4.deviation:.2f} A, PI {ppi.deviation:.2f} A (reduction "
                            f"{reduction(ppi.deviation, p4.deviation):.1%})",
                            is_reduced(ppi.deviation, p4.deviation), counts=False))
        if dis:
            reductions.append(f"{reduction(ppi.overshoot, p4.overshoot):.0%} at {t:g} s")
    counted = [c for c in checks if c.counts]
    ok = verdict_of_checks(checks) == REPRODUCED
    recon_ok = all(c.ok for c in checks if "reconnection), current" in c.label)
    out.append(Claim(
        "cs2_pi_peaks", "CS2", "Sec. V-B, Fig. 4(b),(c),(e),(f),(h),(i)",
        "PI variant: the proportional channel significantly reduces the transient current peaks "
        "that emerge when DG1 and Load 4 are disconnected",
        f"at each disconnection (150 s, 300 s): reproduced if the PI variant's current overshoot "
        f"(beyond the level 2 s after the event, largest over the connected DGs) is at least "
        f"{SIGNIFICANT:.0%} lower than Scheme 4's; the integration-error peaks, the peaks "
        "including the step to the new level and the reconnections are reported, not counted",
        _joined(counted), verdict_of_checks(checks), checks=checks, key=True, study="CS2",
        reason="" if ok else (
            f"the proportional channel lowers the disconnection overshoots by {', '.join(reductions)}"
            + _omega2_saturation(trajs["pi"], peaks["pi"])),
        finding="" if ok else (
            f"The PI variant does not significantly reduce the current peaks at the DG1 and Load 4 "
            f"disconnections (overshoot {', '.join(reductions)} lower)"
            + ("; it does at the reconnections." if recon_ok else "."))))
    errors_claim("pi", "cs2_pi_errors", "PI variant: the integration errors converge to zero in "
                 "steady state under all imposed events")

    # PI variant: omega1 and omega2 do not reach their saturation limits simultaneously
    both, t_both, u_both = _both_saturated(trajs["pi"])
    out.append(Claim(
        "cs2_pi_not_simultaneous", "CS2", "Sec. V-B, Fig. 4(g)",
        "PI variant: as the arguments of omega1 and omega2 differ, they do not reach their "
        "saturation limits simultaneously (so the voltages do not reach the band edges) under these "
        "operating conditions",
        "reproduced if at no output time a connected DG has omega1 and omega2 both at a saturation "
        "limit pushing u the same way (each within the relative tolerance v_tol / D of its bound; "
        "u = omega1 - omega2 then sits at V* + D or V* - D, a band edge)",
        (f"both saturated the same way for {', '.join(both)}, first at t = {t_both:.4g} s "
         f"(u = {u_both:.3f} V)" if both else "never both saturated the same way"),
        verdict_of([not both]), study="CS2",
        reason="" if not both else (
            f"at t = {t_both:.4g} s u = {u_both:.3f} V, within v_tol of the band edge, with both "
            "functions at their limits")))
    for c in out:
        c.sim = True
    return out


def _both_saturated(traj) -> tuple[list[str], float, float]:
    """DGs whose omega1 and omega2 are both at a saturation limit pushing u the same way (u at a
    band edge), the first such time and u then."""
    c, lay, net = traj.case.controller, traj.layout, traj.case.network
    nan = float("nan")
    if not np.any(c.D2 > 0):
        return [], nan, nan
    tol = c.v_tol / c.D
    v, lam = traj.y[:, lay.v], traj.y[:, lay.lam]
    w1 = ctl.omega1_unit(v, c.D1)
    w2 = ctl.omega2(lam, traj.I_G, 1.0 / net.I_rated, 1.0, c.k_p)  # omega2 / D2
    both = (traj.dg_on & (np.abs(w1) >= 1 - tol) & (np.abs(w2) >= 1 - tol)
            & (np.sign(w1) == -np.sign(w2)) & (c.D2 > 0))
    if not both.any():
        return [], nan, nan
    k = int(np.flatnonzero(both.any(axis=1))[0])
    i = int(np.flatnonzero(both[k])[0])
    return [net.dgs[j] for j in np.flatnonzero(both.any(axis=0))], float(traj.t[k]), \
        float(traj.u[k, i])


def _sat_text(w) -> str:
    if not w.saturated:
        return "no DG saturated"
    parts = []
    if w.carried:
        parts.append(f"carried over from before the event: {', '.join(w.carried)}")
    if w.onset_dgs:
        parts.append(f"new: {', '.join(w.onset_dgs)} from {w.onset:.3g} s after the window start")
    return "; ".join(parts)


def _saturation_reason(bad, traj) -> str:
    """Why windows disagree: new onsets (traced to the activation when that is where they come
    from) and saturation carried over from an earlier window (computed)."""
    c = traj.case.controller
    act = traj.case.scenario.control_start
    parts = []
    for w in bad:
        if not w.saturated:
            parts.append(f"{w.start:g}-{w.end:g} s: no saturation in this outage window")
            continue
        txt = f"{w.start:g}-{w.end:g} s: " + _sat_text(w)
        if act is not None and abs(w.start - act) < 1e-9 and w.onset_dgs:
            txt += (f" (after the activation lambda starts at {_lambda_at_activation(traj):.3g}, "
                    f"sigma = {_sigma_at_activation(traj):.2f} p.u., against a load of "
                    f"{_load_pu(traj):.2f} p.u. of the ratings)")
        parts.append(txt)
    unwind = float(np.max(c.tau / (c.alpha + c.B_v)))
    return "; ".join(parts) + (f"; a saturated integrator unwinds over tau / (alpha + B_v) = "
                               f"{unwind:.2g} s" if any(w.carried for w in bad) else "")


def _omega2_saturation(traj, peaks) -> str:
    """How saturated the proportional channel is at the disconnection peaks (computed)."""
    c, lay = traj.case.controller, traj.layout
    vals = []
    for t in (DG1_OUT, LOAD4_OUT):
        pk = peaks[t]
        k = int(np.argmin(np.abs(traj.t - (t + pk.time))))
        i = pk.dg
        vals.append(abs(float(ctl.omega2(traj.y[k, lay.lam][i], traj.I_G[k, i],
                                         1.0 / traj.case.network.I_rated[i], 1.0, c.k_p[i]))))
    if min(vals) < 0.96:
        return ""
    return (f"; at the peaks the proportional channel is saturated (|tanh(k_p (Lambda I_G - "
            f"lambda))| = {', '.join(f'{v:.3f}' for v in vals)}), so it adds no damping there")


def _errors_reason(bad) -> str:
    """Which of the windows that end with large errors still have a DG wound up (computed)."""
    wound = [w for w in bad if w.leak_end]
    rest = [w for w in bad if not w.leak_end]
    parts = []
    if wound:
        parts.append("the leakage is still active at the end of " + "; ".join(
            f"{w.start:g}-{w.end:g} s ({', '.join(w.leak_end)})" for w in wound)
            + ": wound-up integrators that unwind over tau / (alpha + B_v)")
    if rest:
        parts.append("still settling at the end of " + ", ".join(f"{w.start:g}-{w.end:g} s"
                                                                 for w in rest))
    return "; ".join(parts)


def _window(stats, t):
    w = next((w for w in stats if abs(w.start - t) < 1e-9), None)
    if w is None:
        raise ValueError(f"no event window starts at t = {t:g} s")
    return w


def _t(x: float) -> str:
    return f"{x:.3g} s" if np.isfinite(x) else "none"


def _joined(checks) -> str:
    """The checks' measurements, each after the event or window it belongs to."""
    return "; ".join(f"{c.label.split(' (')[0].removeprefix('end of ')}: {c.measured}"
                     for c in checks)


def _activation(traj) -> float:
    t = traj.case.scenario.control_start
    return 0.0 if t is None else float(t)


def _sigma_at_activation(traj) -> float:
    return float(np.mean(current_set_point(traj.case.controller, _lambda_at_activation(traj))))


def _lambda_at_activation(traj) -> float:
    k = int(np.searchsorted(traj.t, _activation(traj)))
    k = min(k, traj.t.size - 1)
    return float(np.mean(traj.lam[k][traj.dg_on[k]]))


def _load_pu(traj) -> float:
    """Total DG current over total rating just before the activation (the load in p.u.)."""
    k = max(int(np.searchsorted(traj.t, _activation(traj))) - 1, 0)
    on = traj.dg_on[k]
    return float(traj.I_G[k][on].sum() / traj.case.network.I_rated[on].sum())
