"""Case Study 4 (Sec. V-D, Fig. 6): the modified IEEE 33-bus feeder."""

from __future__ import annotations

import numpy as np

from .. import simulate
from .claims import (
    MUCH_LARGER,
    SHARING_TOL,
    Check,
    Claim,
    is_much_larger,
    is_zero,
    verdict_of,
    verdict_of_checks,
)
from .context import CERT_BOX, SEED, Context
from .cs1 import a2_reason
from .measure import window_stats

#: the paper's event times of case study 4 (its windows start at these)
PAPER_EVENTS = (20.0, 30.0, 35.0, 45.0, 55.0, 65.0, 80.0, 90.0)
#: the band dcmg applies to bus voltages ("acceptable values": the paper gives none)
BUS_BAND = 0.10


def compute(ctx: Context) -> dict:
    case = ctx.load("ieee33")
    tag = f" [{ctx.alternative.id}]" if ctx.alternative else ""
    tr = simulate(case, progress=lambda t, T: ctx.report("CS4 simulation" + tag, t, T))
    kw = {**ctx.cert_settings, "lambda_min": CERT_BOX[0], "lambda_max": CERT_BOX[1], "seed": SEED}
    cert = ctx.certificate(case, "ieee33", "CS4 certificate" + tag)
    return {"traj": tr, "stats": window_stats(tr), "cert": cert, "settings": kw}


def claims(data: dict, ctx: Context) -> list[Claim]:
    tr, stats, cert = data["traj"], data["stats"], data["cert"]
    out: list[Claim] = []
    a2 = cert.assumption2
    eps, eps_p, slow = a2["epsilon_at_equilibrium_s"], a2["epsilon_paper_estimate_s"], \
        a2["min_tau_p_tau_d"]
    ok = is_much_larger(slow, eps)
    checks = [Check("slowest fast mode at the normal-operation equilibrium",
                    f"epsilon = {eps:.3g} s, ratio {slow / eps:.3g}", ok),
              Check("the paper's inertia/damping estimate", f"epsilon = {eps_p:.3g} s, ratio "
                    f"{slow / eps_p:.3g}", is_much_larger(slow, eps_p), counts=False)]
    out.append(Claim(
        "cs4_a2", "CS4", "Sec. V-D",
        "tau = 0.1 s and tau_p = tau_d = 1 s are tuned (from the electrical time constants, the "
        "ratio of inertia to damping) to satisfy Assumption 2",
        f"reproduced if min(tau_p, tau_d) / epsilon >= {MUCH_LARGER:g}, epsilon the slowest time "
        "constant of the fast subsystem linearized at the normal-operation equilibrium; the "
        "paper's inertia/damping estimate is reported beside it",
        f"epsilon = {eps:.3g} s (ratio {slow / eps:.3g}); paper's estimate {eps_p:.3g} s (ratio "
        f"{slow / eps_p:.3g})", verdict_of_checks(checks), checks=checks, key=True, study="CS4",
        reason="" if ok else a2_reason(cert.case, eps, eps_p),
        finding="" if ok else (
            f"On the IEEE 33-bus feeder, too, Assumption 2 is not met as measured: tau_p / epsilon "
            f"= {slow / eps:.2g} at the equilibrium (the paper's estimate gives {slow / eps_p:.2g}).")
    ))

    sm = tr.summary()
    out.append(Claim(
        "cs4_containment", "CS4", "Sec. V-D, Fig. 6(a)",
        "The DG voltages are maintained within safe operating ranges throughout all events",
        "reproduced if every connected DG voltage is in [V_min, V_max] at every output time",
        f"u in [{sm['u_min']:.1f}, {sm['u_max']:.1f}] V, band [{sm['V_min']:.1f}, "
        f"{sm['V_max']:.1f}] V", verdict_of([sm["voltage_containment"]]), study="CS4",
        reason="" if sm["voltage_containment"] else "a DG voltage leaves the band"))

    checks = []
    for w in stats:
        if not w.control_on:
            continue
        paper = any(abs(w.start - t) < 1e-9 for t in PAPER_EVENTS)
        checks.append(Check(f"end of {w.start:g}-{w.end:g} s ({w.label})"
                            + ("" if paper else ": not one of the paper's events"),
                            f"max |integration error| {w.error_end:.3g} p.u., lambda spread "
                            f"{w.lambda_spread_end:.2e}",
                            is_zero(w.error_end) and is_zero(w.lambda_spread_end), counts=paper))
    counted = [c for c in checks if c.counts]
    out.append(Claim(
        "cs4_errors", "CS4", "Sec. V-D, Fig. 6(b)",
        "The communicating DGs achieve consensus and drive the system to proportional current "
        "sharing: the integration errors converge to zero during and after all events",
        f"per window of the paper's events (20, 30, 35, 45, 55, 65, 80, 90 s): reproduced if the "
        f"largest |integration error| at the end of the window is at most {SHARING_TOL:g} p.u. and "
        f"so is the lambda spread (consensus: since sigma' <= 1, the set-points then differ by at "
        f"most {SHARING_TOL:g} p.u.); the window after dcmg's activation at 5 s is reported, not "
        "counted",
        f"{sum(c.ok for c in counted)} of {len(counted)} windows of the paper's events end within "
        f"{SHARING_TOL:g} p.u.", verdict_of_checks(checks), checks=checks, study="CS4",
        reason="" if all(c.ok for c in counted) else "some windows end with larger errors"))

    V, Vn = tr.V_N, tr.case.network.V_n
    bus_on = np.array([w.op.bus_on for w in tr.windows])[tr.window_index]
    Vc = np.where(bus_on, V, np.nan)
    lo, hi = float(np.nanmin(Vc)), float(np.nanmax(Vc))
    ends = np.array([ye[tr.layout.V_N][w.op.bus_on].max() for w, ye in
                     zip(tr.windows, tr.window_end_states, strict=True)])
    ends_lo = np.array([ye[tr.layout.V_N][w.op.bus_on].min() for w, ye in
                        zip(tr.windows, tr.window_end_states, strict=True)])
    c = tr.case.controller
    ok = lo >= (1 - BUS_BAND) * Vn and hi <= (1 + BUS_BAND) * Vn
    checks = [Check("every output time", f"[{lo / Vn:.3f}, {hi / Vn:.3f}] V_n", ok),
              Check("window ends against the DG band [V_min, V_max]",
                    f"[{ends_lo.min() / Vn:.3f}, {ends.max() / Vn:.3f}] V_n",
                    bool(ends_lo.min() >= c.V_min and ends.max() <= c.V_max), counts=False),
              Check("every output time against the DG band", f"[{lo / Vn:.3f}, {hi / Vn:.3f}] V_n",
                    bool(lo >= c.V_min and hi <= c.V_max), counts=False)]
    out.append(Claim(
        "cs4_bus_voltages", "CS4", "Sec. V-D, Fig. 6(c)",
        "All bus voltages operate at acceptable values and exhibit stable behaviour",
        f"the paper gives no band for bus voltages: reproduced if every energized bus voltage is "
        f"within +-{BUS_BAND:.0%} of V_n at every output time (the usual supply-voltage band of "
        "distribution grids); the DG band is reported beside it",
        f"bus voltages in [{lo:.0f}, {hi:.0f}] V = [{lo / Vn:.3f}, {hi / Vn:.3f}] V_n",
        verdict_of_checks(checks), checks=checks, study="CS4",
        reason="" if ok else "a bus voltage leaves the band"))

    a1, a4 = cert.assumption1, cert.assumption4
    checks = [Check("Assumption 1 (graph)", f"{'holds' if a1['passed'] else 'fails'}",
                    a1["passed"]),
              Check("Assumption 2 (time scales, at the equilibrium)",
                    f"ratio {slow / eps:.3g}", is_much_larger(slow, eps)),
              Check("Assumption 4 (monotone M over [-2, 2]^6)",
                    f"{a4['verdict']}, smallest eigenvalue {a4['min_eig']:.3g}", a4["passed"])]
    ok = all(ch.ok for ch in checks)
    out.append(Claim(
        "cs4_certificate", "CS4", "Sec. V-D",
        "Even for this larger-scale system the proposed controller guarantees large-signal "
        "stability", "reproduced if the conditions of the paper's Theorem 2 hold on the feeder: "
        "Assumption 1, Assumption 2 (ratio >= 10 at the equilibrium) and Assumption 4 over the "
        f"lambda box ({data['settings']['points']} line points, {data['settings']['samples']} "
        "samples and a worst-case search)",
        "; ".join(f"{ch.label}: {ch.measured}" for ch in checks), verdict_of_checks(checks),
        checks=checks, key=True, study="CS4",
        reason="" if ok else "; ".join(f"{ch.label.split(' (')[0]} fails" for ch in checks
                                       if not ch.ok),
        finding="" if ok else (
            "The large-signal guarantee claimed for the IEEE 33-bus feeder is not certified: "
            + ", ".join(ch.label.split(" (")[0] for ch in checks if not ch.ok)
            + " fail there" + (" (the simulated voltages stay contained)."
                               if sm["voltage_containment"] else "."))))
    for c in out:
        c.sim = c.id in ("cs4_containment", "cs4_errors", "cs4_bus_voltages")
    return out
