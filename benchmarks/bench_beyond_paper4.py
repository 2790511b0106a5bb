"""Benchmark (issue 12): the paper4 scenario with half of every load as constant power, beside
today's linear-load run.

Prints, side by side in one run: dcmg's linear-load run (the baseline), the same scenario with half
of every load's demand at V_n turned into constant power (``dcmg.with_constant_power(case, 0.5)``),
and the constant-power run with the strongest peers given the same analytic Jacobian (scipy BDF
and Radau, SUNDIALS CVODE through scikit-sundae, n/a when it is not installed), with each run's
largest deviation from a tight reference (scipy Radau, rtol = atol = 1e-10). Compilation is
excluded (a warm-up run first); times are the best of ``--repeat``.

Run:  python benchmarks/bench_beyond_paper4.py [--repeat 5] [--no-reference]
Target: the constant-power run within 2x the linear-load run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import best, cvode_available, deviation, run_cvode, run_solve_ivp  # noqa: E402

import dcmg  # noqa: E402
from dcmg.simulate import default_times  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-reference", action="store_true", help="skip the tight Radau reference")
    a = ap.parse_args()

    base = dcmg.load_case("paper4")
    cpl = dcmg.with_constant_power(base, 0.5)
    t = default_times(base.scenario)
    dcmg.simulate(base, t_end=20.0)
    dcmg.simulate(cpl, t_end=20.0)                     # loads (or compiles) the kernels
    tr0, t0 = best(lambda: dcmg.simulate(base, t_eval=t), a.repeat)
    tr1, t1 = best(lambda: dcmg.simulate(cpl, t_eval=t), a.repeat)
    print(f"paper4 (scheme {base.variant}), 0-{base.scenario.t_end:g} s, "
          f"{len(base.scenario.events)} events, rtol = atol = 1e-6, best of {a.repeat}")
    print(f"  {'run':44s} {'wall [s]':>9s} {'steps':>7s} {'x baseline':>11s}")
    print(f"  {'linear loads (baseline)':44s} {t0:9.4f} {tr0.stats['steps']:7d} {1.0:10.2f}x")
    print(f"  {'half of every load constant power':44s} {t1:9.4f} {tr1.stats['steps']:7d} "
          f"{t1 / t0:10.2f}x   {'within' if t1 <= 2 * t0 else 'NOT within'} the 2x target")

    peers = {"scipy BDF+J": lambda: run_solve_ivp(cpl, t, "BDF", analytic_jac=True),
             "scipy Radau+J": lambda: run_solve_ivp(cpl, t, "Radau", analytic_jac=True)}
    if cvode_available():
        peers["CVODE+J"] = lambda: run_cvode(cpl, t)
    ref = None if a.no_reference else run_solve_ivp(cpl, t, "Radau", rtol=1e-10, atol=1e-10,
                                                    analytic_jac=True)[0]
    lay = tr1.layout
    print("\n  constant-power run, peers with the same analytic Jacobian:")
    print(f"  {'integrator':16s} {'wall [s]':>9s} {'x dcmg':>8s}" + ("" if ref is None else
                                                                  f" {'deviation':>10s}"))
    rows = [("dcmg Rodas3", t1, tr1.y)]
    for name, f in peers.items():             # best of 2 (the first call also warms caches)
        runs = [f() for _ in range(2)]
        Y, st = min(runs, key=lambda r: r[1]["wall_s"])
        rows.append((name, st["wall_s"], Y))
    for name, w, Y in rows:
        line = f"  {name:16s} {w:9.4f} {w / t1:7.1f}x"
        if ref is not None:
            line += f" {deviation(Y, ref, lay)['normalized']:10.1e}"
        print(line)
    if not cvode_available():
        print("  CVODE+J: n/a, scikit-sundae is not installed (pip install scikit-sundae)")
    print("  (deviation: largest from the tight reference, each state normalized by its largest "
          "magnitude)")


if __name__ == "__main__":
    main()
