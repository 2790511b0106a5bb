"""Benchmark: the full paper4 scheme-4 scenario (0-400 s, 8 events).

dcmg's simulator (Rodas3, analytic Jacobian, compiled step loop) against
``scipy.integrate.solve_ivp(method="BDF")`` with its finite-difference Jacobian, at the same
tolerances, on the same model (both call dcmg's compiled right-hand side, so the comparison is of the
integrators), the same event windows and the same output grid. Accuracy of both is measured against a
tight reference: scipy's Radau (a different method and implementation) at rtol = atol = 1e-10, whose
own accuracy is checked against dcmg at 1e-11.

Run:  python benchmarks/bench_simulate_paper4.py [--rtol 1e-6] [--atol 1e-6] [--repeat 3]
Target (issue 2): dcmg >= 10x faster than the baseline at the same or better accuracy.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import deviation, run_solve_ivp  # noqa: E402

import dcmg  # noqa: E402
from dcmg.simulate import default_times  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()

    case = dcmg.load_case("paper4", scheme="4")
    t = default_times(case.scenario)
    tc = time.perf_counter()
    dcmg.simulate(case, t_end=20.0)  # first call: loads (or compiles) the numba kernels
    compile_s = time.perf_counter() - tc

    runs = [dcmg.simulate(case, t_eval=t, rtol=a.rtol, atol=a.atol) for _ in range(a.repeat)]
    ours = min(runs, key=lambda r: r.stats["wall_s"])
    base = [run_solve_ivp(case, t, method="BDF", rtol=a.rtol, atol=a.atol) for _ in range(a.repeat)]
    Yb, sb = min(base, key=lambda r: r[1]["wall_s"])
    Yref, sref = run_solve_ivp(case, t, method="Radau", rtol=1e-10, atol=1e-10, analytic_jac=True)
    tight = dcmg.simulate(case, t_eval=t, rtol=1e-11, atol=1e-11)

    lay = ours.layout
    d_ours, d_base = deviation(ours.y, Yref, lay), deviation(Yb, Yref, lay)
    d_refcheck = deviation(tight.y, Yref, lay)
    so = ours.stats
    ratio = sb["wall_s"] / so["wall_s"]

    print(f"paper4 scheme 4, 0-400 s, {len(case.scenario.events)} events, {lay.n} states, "
          f"rtol = {a.rtol:g}, atol = {a.atol:g}, {t.size} output times, best of {a.repeat}")
    print(f"reference: scipy Radau, analytic Jacobian, rtol = atol = 1e-10 ({sref['wall_s']:.1f} s); "
          f"it agrees with dcmg at 1e-11 to {d_refcheck['normalized']:.1e} (normalized)")
    print()
    w = 28
    print(f"{'':{w}s}{'dcmg Rodas3':>16s}{'scipy BDF (FD jac)':>20s}{'ratio':>10s}")
    print(f"{'wall time [s]':{w}s}{so['wall_s']:16.4f}{sb['wall_s']:20.4f}{ratio:9.1f}x")
    for k in ("steps", "rhs_evals", "jac_evals", "lu_decompositions"):
        print(f"{k:{w}s}{so[k]:16d}{sb[k]:20d}{sb[k] / max(so[k], 1):9.2f}x")
    units = {"I_G": "A", "I_E": "A", "V_N": "V", "v": "V", "lambda": "p.u.", "zeta": "p.u."}
    for b in ("I_G", "I_E", "V_N", "v", "lambda", "zeta"):
        print(f"{'max |dev| ' + b + ' [' + units[b] + ']':{w}s}{d_ours[b]:16.2e}{d_base[b]:20.2e}"
              f"{d_base[b] / max(d_ours[b], 1e-300):9.1f}x")
    print(f"{'max normalized deviation':{w}s}{d_ours['normalized']:16.2e}{d_base['normalized']:20.2e}"
          f"{d_base['normalized'] / max(d_ours['normalized'], 1e-300):9.1f}x")
    print()
    print(f"numba kernels load/compile on first call: {compile_s:.2f} s (not included above)")
    fast = ratio >= 10
    acc = d_ours["normalized"] <= d_base["normalized"]
    print(f"target >= 10x faster: {'met' if fast else 'NOT met'} ({ratio:.1f}x); "
          f"same or better accuracy: {'met' if acc else 'NOT met'}")


if __name__ == "__main__":
    main()
