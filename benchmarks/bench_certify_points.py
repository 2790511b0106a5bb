"""Benchmark: dM/dlambda|sym at 10,000 random lambda points of paper4 (Scheme 4).

dcmg: the reduced fast subsystem solved by batched damped Newton with the analytic Jacobian
(continuation from the equilibrium for points that fail), dh/dlambda by the implicit function
theorem, eigenvalues batched. Baseline (naive): per point, scipy.optimize.fsolve on the unreduced
fast subsystem (I_G, I_E, V_N, v) with its finite-difference Jacobian from the network's state under
u = V*, and dM/dlambda by forward differences (m + 1 solves per point). The baseline runs on a
subset and is extrapolated to the full count (stated in the output); both are compared on the
subset's points. Both are timed in ``--rounds`` interleaved rounds (each once per round, so a
change of the machine's load hits them alike): the minimum wall time and the minimum process CPU
time over the rounds, side by side, with the load average at the start and the end.

Run:  python benchmarks/bench_certify_points.py [--points 10000] [--baseline-points 200] [--rounds 3]
Target (issue 3): 10,000 points in under 5 s on this 2-core machine.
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
from dcmg.analysis.certificate import dM_sym  # noqa: E402
from dcmg.controllers import nested_functions as C  # noqa: E402
from dcmg.model import Model  # noqa: E402
from dcmg.model.events import normal_operation  # noqa: E402
from dcmg.steady import network_steady_state  # noqa: E402
from dcmg.steady.quasi_steady import FastSubsystem  # noqa: E402


def naive_point(m, y0, fast, lam, h=1e-6):
    lay = m.layout
    c, net = m.ctrl, m.net
    # rows scaled like dcmg's residual: volts, amperes, p.u.
    scale = np.concatenate([net.L_dg, net.L_line, net.C, c.tau / c.K_v])

    def solve(L):
        y = y0.copy()
        y[lay.lam] = L

        def F(z):
            yy = y.copy()
            yy[fast] = z
            return m.rhs(0, yy)[fast]

        z, info, ier, _ = so.fsolve(F, y0[fast], full_output=True)
        return z, bool(ier == 1 and np.max(np.abs(F(z) * scale)) < 1e-6)

    z0, ok = solve(lam)
    M0 = C.sigma(lam, c.K_I, c.D_I) - z0[:4] / m.net.I_rated
    D = np.zeros((4, 4))
    for j in range(4):
        L = lam.copy()
        L[j] += h
        z, okj = solve(L)
        ok &= okj
        D[:, j] = (C.sigma(L, c.K_I, c.D_I) - z[:4] / m.net.I_rated - M0) / h
    return 0.5 * (D + D.T), ok


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--baseline-points", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    case = dcmg.load_case("paper4", scheme="4")
    m = Model(case.network, case.controller, normal_operation(case))
    fs = FastSubsystem(m)
    lam_eq = dcmg.equilibrium(case).block("lambda")
    rng = np.random.default_rng(0)
    lam = rng.uniform(-2, 2, (a.points, 4))
    fs.solve(lam[:10], continuation_from=lam_eq)  # warm-up (kernels, imports)

    def ours():
        sol = fs.solve(lam, continuation_from=lam_eq)
        S = dM_sym(fs, sol)
        return sol, np.linalg.eigvalsh(S)[:, 0]

    nb = min(a.baseline_points, a.points)
    y0 = network_steady_state(Model(case.network, case.controller,
                                    normal_operation(case).replace(control_on=False)))
    lay = m.layout
    fast = np.zeros(lay.n, bool)
    fast[: lay.lam.start] = True

    def baseline():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [naive_point(m, y0, fast, lam[k].copy()) for k in range(nb)]

    T = interleaved({"dcmg": ours, "naive": baseline}, a.rounds)
    (sol, ev), base = T["dcmg"].out, T["naive"].out
    t_ours, t_base, c_ours, c_base = T["dcmg"].wall, T["naive"].wall, T["dcmg"].cpu, T["naive"].cpu
    Sb = np.array([b[0] for b in base])
    okb = np.array([b[1] for b in base])
    evb = np.linalg.eigvalsh(Sb)[:, 0]
    ext, ext_c = t_base / nb * a.points, c_base / nb * a.points

    ok = sol.converged
    agree = okb & ok[:nb]
    dev = np.abs(evb[agree] - ev[:nb][agree])
    print(f"paper4 scheme 4: dM/dlambda|sym at {a.points} random lambda in [-2, 2]^4; minimum of "
          f"{a.rounds} interleaved rounds")
    print(f"{'':34s}{'dcmg (batched)':>18s}{'naive fsolve':>18s}")
    print(f"{'wall time, ' + str(a.points) + ' points [s]':34s}{t_ours:18.3f}"
          f"{ext:17.1f}*")
    print(f"{'CPU time, ' + str(a.points) + ' points [s]':34s}{c_ours:18.3f}{ext_c:17.1f}*")
    print(f"{'time per point [ms]':34s}{1e3 * t_ours / a.points:18.4f}{1e3 * t_base / nb:18.3f}")
    print(f"{'CPU time per point [ms]':34s}{1e3 * c_ours / a.points:18.4f}{1e3 * c_base / nb:18.3f}")
    print(f"{'converged points':34s}{f'{ok.sum()}/{a.points}':>18s}{f'{okb.sum()}/{nb}':>18s}")
    print(f"{'max scaled residual (converged)':34s}{sol.residual[ok].max():18.1e}{'< 1e-6 (scaled)':>18s}")
    print(f"{'speed-up (wall, CPU)':34s}{f'{ext / t_ours:.0f}x, {ext_c / c_ours:.0f}x':>18s}")
    print(f"* baseline measured on the first {nb} points ({t_base:.1f} s wall, {c_base:.1f} s CPU) "
          "and extrapolated")
    print(f"smallest eigenvalue on the common converged points: max |difference| = "
          f"{dev.max() if dev.size else float('nan'):.2e} ({agree.sum()} points; the baseline's "
          f"forward differences with h = 1e-6 limit its accuracy)")
    bad = ~okb
    if bad.any():
        print(f"the baseline failed (no convergence or residual >= 1e-6) on {bad.sum()} of {nb} "
              "points, mostly deep in saturation where v ~ 1e5-1e7 and tanh is flat in floating point")
    print(f"target: {a.points} points in under 5 s: {'met' if t_ours < 5 else 'NOT met'} "
          f"({t_ours:.2f} s)")
    print(f"({CPU_NOTE})")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
