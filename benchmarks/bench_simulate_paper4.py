"""Benchmark: the full paper4 scheme-4 scenario (0-400 s, 8 events).

dcmg's simulator (Rodas4, analytic Jacobian, compiled step loop) against
``scipy.integrate.solve_ivp(method="BDF")`` with its finite-difference Jacobian, at the same
tolerances, on the same model (both call dcmg's compiled right-hand side, so the comparison is of the
integrators), the same event windows and the same output grid. Accuracy of both is measured against a
tight reference: scipy's Radau (a different method and implementation) at rtol = atol = 1e-10, whose
own accuracy is checked against dcmg at 1e-11. Beside the baseline, the strongest peers given the
same analytic Jacobian: scipy BDF and Radau, and SUNDIALS CVODE (scikit-sundae; its column says n/a
when the binding is not installed).

Every arm is timed as a whole call (the initial state included) in ``--repeat`` interleaved rounds
(every arm once per round, so a change of the machine's load hits them alike): the minimum wall
time and the minimum process CPU time over the rounds, side by side, with the load average at the
start and the end.

Run:  python benchmarks/bench_simulate_paper4.py [--rtol 1e-6] [--atol 1e-6] [--repeat 3]
Target (issue 2): dcmg >= 10x faster than the baseline at the same or better accuracy.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import (  # noqa: E402
    CPU_NOTE,
    cvode_available,
    deviation,
    interleaved,
    load_line,
    run_cvode,
    run_solve_ivp,
)

import dcmg  # noqa: E402
from dcmg.simulate import default_times  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)

    case = dcmg.load_case("paper4", scheme="4")
    t = default_times(case.scenario)
    tc = time.perf_counter()
    dcmg.simulate(case, t_end=20.0)  # first call: loads (or compiles) the numba kernels
    compile_s = time.perf_counter() - tc

    peers = {"scipy BDF+J": lambda: run_solve_ivp(case, t, "BDF", a.rtol, a.atol, analytic_jac=True),
             "scipy Radau+J": lambda: run_solve_ivp(case, t, "Radau", a.rtol, a.atol,
                                                   analytic_jac=True)}
    if cvode_available():
        peers["CVODE+J"] = lambda: run_cvode(case, t, a.rtol, a.atol)
    arms = {"dcmg Rodas4": lambda: dcmg.simulate(case, t_eval=t, rtol=a.rtol, atol=a.atol),
            "scipy BDF (FD jac)": lambda: run_solve_ivp(case, t, method="BDF", rtol=a.rtol,
                                                        atol=a.atol)} | peers
    T = interleaved(arms, a.repeat)
    ours = T["dcmg Rodas4"].out
    Yb, sb = T["scipy BDF (FD jac)"].out
    peer = {k: T[k].out for k in peers}
    Yref, sref = run_solve_ivp(case, t, method="Radau", rtol=1e-10, atol=1e-10, analytic_jac=True)
    tight = dcmg.simulate(case, t_eval=t, rtol=1e-11, atol=1e-11)

    lay = ours.layout
    d_ours, d_base = deviation(ours.y, Yref, lay), deviation(Yb, Yref, lay)
    d_peer = {k: deviation(Y, Yref, lay) for k, (Y, _) in peer.items()}
    d_refcheck = deviation(tight.y, Yref, lay)
    so = ours.stats
    wall0, cpu0 = T["dcmg Rodas4"].wall, T["dcmg Rodas4"].cpu
    ratio = T["scipy BDF (FD jac)"].wall / wall0

    print(f"paper4 scheme 4, 0-400 s, {len(case.scenario.events)} events, {lay.n} states, "
          f"rtol = {a.rtol:g}, atol = {a.atol:g}, {t.size} output times, minimum of {a.repeat} "
          "interleaved rounds")
    print(f"reference: scipy Radau, analytic Jacobian, rtol = atol = 1e-10 ({sref['wall_s']:.1f} s); "
          f"it agrees with dcmg at 1e-11 to {d_refcheck['normalized']:.1e} (normalized)")
    print()
    cols = ["dcmg Rodas4", "scipy BDF (FD jac)", *peers, *(() if "CVODE+J" in peers else ("CVODE+J",))]
    stats = {"dcmg Rodas4": so, "scipy BDF (FD jac)": sb} | {k: v[1] for k, v in peer.items()}
    devs = {"dcmg Rodas4": d_ours, "scipy BDF (FD jac)": d_base} | d_peer
    w, cw = 28, 20
    print(f"{'':{w}s}" + "".join(f"{c:>{cw}s}" for c in cols))

    def row(label, get, fmt):
        vals = [get(c) if c in stats else None for c in cols]
        print(f"{label:{w}s}" + "".join(f"{'n/a':>{cw}s}" if v is None else f"{v:{cw}{fmt}}"
                                        for v in vals))
    row("wall time [s]", lambda c: T[c].wall, ".4f")
    row("CPU time [s]", lambda c: T[c].cpu, ".4f")
    row("wall time / dcmg", lambda c: T[c].wall / wall0, ".1f")
    row("CPU time / dcmg", lambda c: T[c].cpu / cpu0, ".1f")
    for k in ("steps", "rhs_evals", "jac_evals", "lu_decompositions"):
        row(k, lambda c, k=k: stats[c].get(k, float("nan")), ".0f")
    units = {"I_G": "A", "I_E": "A", "V_N": "V", "v": "V", "lambda": "p.u.", "zeta": "p.u."}
    for b in ("I_G", "I_E", "V_N", "v", "lambda", "zeta"):
        row(f"max |dev| {b} [{units[b]}]", lambda c, b=b: devs[c][b], ".2e")
    row("max normalized deviation", lambda c: devs[c]["normalized"], ".2e")
    print("(CVODE reports no step or factorization counts through its binding: nan)")
    print(f"({CPU_NOTE})")
    print()
    print(f"numba kernels load/compile on first call: {compile_s:.2f} s (not included above)")
    fast = ratio >= 10
    acc = d_ours["normalized"] <= d_base["normalized"]
    print(f"target >= 10x faster than the baseline: {'met' if fast else 'NOT met'} ({ratio:.1f}x); "
          f"same or better accuracy: {'met' if acc else 'NOT met'}")
    fastest = min(peer, key=lambda k: T[k].wall) if peer else None
    if fastest:
        print(f"strongest peer: {fastest}, {T[fastest].wall / wall0:.1f}x dcmg's wall time, "
              f"{T[fastest].cpu / cpu0:.1f}x its CPU time")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
