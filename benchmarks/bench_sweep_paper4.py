"""Benchmark: a 1000-point tau_p (= tau_d) sweep of paper4, Scheme 4: eigenvalues at every point.

dcmg: equilibrium by continuation along the sweep (a point whose previous equilibrium already
satisfies the new model skips the Newton solve), analytic Jacobian, dense eigenvalues. Baseline
(naive): per point a fresh case, a fresh equilibrium solve with scipy.optimize.fsolve on the full
model from the network's state under u = V* (finite-difference Jacobian), and the state matrix by
finite differences (scipy.optimize.approx_fprime). The baseline runs on a subset and is extrapolated
(stated in the output). Both are timed in ``--rounds`` interleaved rounds (each once per round, so
a change of the machine's load hits them alike): the minimum wall time and the minimum process CPU
time over the rounds, side by side, with the load average at the start and the end.

Run:  python benchmarks/bench_sweep_paper4.py [--points 1000] [--baseline-points 40] [--rounds 3]
Target (issue 4): 1000 points in under 5 s on this 2-core machine.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
import scipy.optimize as so

sys.path.insert(0, str(Path(__file__).parent))

from _common import CPU_NOTE, interleaved, load_line  # noqa: E402

import dcmg  # noqa: E402
from dcmg.analysis.eigen import sweep  # noqa: E402
from dcmg.model import Model  # noqa: E402
from dcmg.model.events import normal_operation  # noqa: E402
from dcmg.steady import initial_guess  # noqa: E402


def naive_point(tau):
    case = dcmg.load_case("paper4", scheme="4",
                          overrides={"controller.tau_p": tau, "controller.tau_d": tau})
    m = Model(case.network, case.controller, normal_operation(case))
    y0 = initial_guess(m)
    free = ~m.held

    def F(x):
        y = y0.copy()
        y[free] = x
        return m.rhs(0.0, y)[free]

    x, info, ier, _ = so.fsolve(F, y0[free], full_output=True)
    A = so.approx_fprime(x, F, 1e-7)
    ok = ier == 1 and np.max(np.abs(F(x) * np.r_[case.network.L_dg, case.network.L_line,
                                                   case.network.C, np.ones(12)])) < 1e-6
    return np.linalg.eigvals(A), ok


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--baseline-points", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    case = dcmg.load_case("paper4", scheme="4")
    vals = np.geomspace(0.01, 100, a.points)
    sweep(case, "controller.tau_p", vals[:3], tie=["controller.tau_d"])  # warm-up
    idx = np.unique(np.linspace(0, a.points - 1, min(a.baseline_points, a.points)).astype(int))

    def baseline():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [naive_point(vals[k]) for k in idx]

    T = interleaved({"dcmg": lambda: sweep(case, "controller.tau_p", vals,
                                           tie=["controller.tau_d"]),
                     "naive": baseline}, a.rounds)
    sw, base = T["dcmg"].out, T["naive"].out
    t_ours, t_base = T["dcmg"].wall, T["naive"].wall
    c_ours, c_base = T["dcmg"].cpu, T["naive"].cpu
    ext, ext_c = t_base / idx.size * a.points, c_base / idx.size * a.points
    ok = np.array([b[1] for b in base])
    dev = []
    for (ev, good), k in zip(base, idx, strict=True):
        if good:
            ours = np.sort_complex(sw.eigenvalues[k])
            dev.append(np.max(np.abs(np.sort_complex(ev) - ours) / np.maximum(1.0, np.abs(ours))))
    print(f"paper4 scheme 4: tau_p = tau_d swept over {a.points} log-spaced values in [0.01, 100] s; "
          f"minimum of {a.rounds} interleaved rounds")
    print(f"{'':30s}{'dcmg (continuation)':>22s}{'naive (fsolve + FD)':>22s}")
    print(f"{'wall time [s]':30s}{t_ours:22.3f}{ext:21.1f}*")
    print(f"{'CPU time [s]':30s}{c_ours:22.3f}{ext_c:21.1f}*")
    print(f"{'time per point [ms]':30s}{1e3 * t_ours / a.points:22.2f}{1e3 * t_base / idx.size:22.2f}")
    print(f"{'CPU time per point [ms]':30s}{1e3 * c_ours / a.points:22.2f}"
          f"{1e3 * c_base / idx.size:22.2f}")
    print(f"{'equilibrium Newton solves':30s}{int(sw.newton.sum()):22d}{idx.size:21d}*")
    print(f"{'converged points':30s}{f'{a.points}/{a.points}':>22s}{f'{ok.sum()}/{idx.size}':>22s}")
    print(f"{'speed-up (wall, CPU)':30s}{f'{ext / t_ours:.0f}x, {ext_c / c_ours:.0f}x':>22s}")
    print(f"* baseline measured on {idx.size} points ({t_base:.1f} s wall, {c_base:.1f} s CPU) and "
          "extrapolated")
    if dev:
        print(f"max relative eigenvalue difference on the baseline's converged points: {max(dev):.1e} "
              "(finite differences limit the baseline)")
    print(f"all points stable: {bool(sw.stable.all())}; max Re over the sweep {sw.max_real.max():.3e} 1/s")
    print(f"target: {a.points} points in under 5 s: {'met' if t_ours < 5 else 'NOT met'} ({t_ours:.2f} s)")
    print(f"({CPU_NOTE})")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
