"""Profile: where a step's time goes on a synthetic feeder (the scaling benchmark's scenario).

Times each compiled kernel of a step on the last event window's Jacobian (the minimum over 200
interleaved rounds, every kernel once per round, wall and process CPU time): the right-hand side,
the Jacobian, the sparse LU's assembly and factorization, packing and one solve; then runs the 10-s
scenario (the minimum of ``--rounds`` runs, the whole ``dcmg.simulate`` call) and multiplies the
per-call times by the run's counts (right-hand sides, factorizations, solves including refinement
iterations, per step), beside the measured time per step, wall and CPU. A warm-started scenario
(``lambda0 = "equilibrium"``, as ``dcmg generate`` writes it) solves the normal-operation
equilibrium inside the run: it is timed on its own (same rounds) and shown per step. The rest is
the step loop's vector operations. The load average is printed at the start and the end.

Run:  python benchmarks/profile_step.py [--buses 3000,10000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _common import CPU_NOTE, interleaved, load_line  # noqa: E402

import dcmg  # noqa: E402
from dcmg.casefile import build_case  # noqa: E402
from dcmg.generate import generate  # noqa: E402
from dcmg.model import Model  # noqa: E402
from dcmg.model import integrate as I  # noqa: E402
from dcmg.model import kernels as K  # noqa: E402
from dcmg.model.events import case_windows, normal_operation  # noqa: E402
from dcmg.numerics import sparselu as S  # noqa: E402
from dcmg.steady import equilibrium_of, with_lambda_star  # noqa: E402


def profile(N: int, rounds: int) -> None:
    case = with_lambda_star(build_case(generate(N, max(1, N // 10), seed=0), f"synthetic{N}"))
    m = Model(case.network, case.controller, case_windows(case)[-1].op)
    y = equilibrium_of(m)["y"]
    n = y.size
    pl = I.plan(m, I.Options())
    sym = pl.sym
    jd = K.jac_data(y, m.jac_args)
    val, work, rd = np.empty(sym.nnz), np.empty(n), np.empty(n)
    lv, uv = np.empty(sym.lpos.size), np.empty(sym.upos.size)
    d = 2000.0

    def factor():
        S.assemble(val, jd, sym.jmap, sym.diag, d)
        S.factor(val, sym.dpos, sym.lpos, sym.lrow, sym.lcol, sym.optr, sym.opt, sym.opu,
                 sym.last, sym.nol, S.PIVOT_TOL, d, rd, work)
        S.pack(val, rd, sym.lpos, sym.upos, sym.urow, lv, uv)

    kernels = {"rhs": lambda: K.rhs(y, m.rhs_args),
               "jac": lambda: K.jac_data(y, m.jac_args),
               "factor": factor,
               "solve": lambda: S.solve(lv, sym.lrow, sym.lcol, uv, sym.urow, sym.ucol, rd,
                                        sym.perm, y)}
    for f in kernels.values():                    # one call each first
        f()
    t = interleaved(kernels, 200)
    dcmg.simulate(case, t_end=1.5, t_eval=np.array([0.0]))
    arms = {"run": lambda: dcmg.simulate(case, t_eval=np.linspace(0, 10, 101))}
    warm = case.scenario.lambda0 == "equilibrium" or case.scenario.start == "equilibrium"
    if warm:
        m_eq = Model(case.network, case.controller, normal_operation(case))
        arms["equilibrium"] = lambda: equilibrium_of(m_eq)
    T = interleaved(arms, rounds)
    run = T["run"]
    st = run.out.stats
    steps = st["steps"] + st["rejected_steps"]
    stages = pl.tableau.stages
    rows = [("right-hand sides", st["rhs_evals"] / steps, t["rhs"]),
            ("Jacobians", st["jac_evals"] / steps, t["jac"]),
            ("assemble, factor, pack", st["lu_decompositions"] / steps, t["factor"]),
            ("solves with refinement", stages + st["refinements"] / steps, t["solve"])]
    wall, cpu = run.wall / steps, run.cpu / steps
    print(f"N = {N} buses, {n} states, {pl.description}; {steps} steps, "
          f"{wall * 1e3:.2f} ms wall, {cpu * 1e3:.2f} ms CPU per step measured (the whole run, "
          f"minimum of {rounds})")
    print(f"  {'':24s} {'count':>6s}   {'wall [us]':>9s}   {'wall [ms]':>9s} {'CPU [us]':>9s} "
          f"{'CPU [ms]':>9s}")
    total = total_c = 0.0
    for name, count, each in rows:
        total += count * each.wall
        total_c += count * each.cpu
        print(f"  {name:24s} {count:6.2f} x {each.wall * 1e6:9.1f} = {count * each.wall * 1e3:9.3f} "
              f"{each.cpu * 1e6:9.1f} {count * each.cpu * 1e3:9.3f} "
              f"({each.wall / n * 1e9:.1f} ns per state per call)")
    if warm:
        e = T["equilibrium"]
        total, total_c = total + e.wall / steps, total_c + e.cpu / steps
        print(f"  {'warm start: equilibrium':24s} {'':6s}   {e.wall:7.3f} s {e.wall / steps * 1e3:11.3f} "
              f"{e.cpu:7.3f} s {e.cpu / steps * 1e3:9.3f} (once per run, shown per step)")
    print(f"  {'rest (vector operations)':24s} {(wall - total) * 1e3:32.3f} {'':9s} "
          f"{(cpu - total_c) * 1e3:9.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buses", default="3000,10000")
    ap.add_argument("--rounds", type=int, default=3, help="runs of the scenario (minimum kept)")
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    for N in (int(b) for b in a.buses.split(",")):
        profile(N, a.rounds)
    print(f"(per call: the minimum over 200 interleaved rounds; {CPU_NOTE})")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
