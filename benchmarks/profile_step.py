"""Profile: where a step's time goes on a synthetic feeder (the scaling benchmark's scenario).

Times each compiled kernel of a step on the last event window's Jacobian (best of 200 calls): the
right-hand side, the Jacobian, the sparse LU's assembly and factorization, packing and one solve;
then runs the 10-s scenario and multiplies the per-call times by the run's counts (right-hand sides,
factorizations, solves including refinement iterations, per step), beside the measured time per
step. The rest is the step loop's vector operations.

Run:  python benchmarks/profile_step.py [--buses 3000,10000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import dcmg
from dcmg import integrate as I
from dcmg import kernels as K
from dcmg import sparselu as S
from dcmg.casefile import build_case
from dcmg.events import case_windows
from dcmg.generate import generate
from dcmg.model import Model
from dcmg.steady import equilibrium_of, with_lambda_star


def per_call(f, k: int = 200) -> float:
    """Best time of ``k`` calls of ``f`` [s] (after one call)."""
    f()
    best = np.inf
    for _ in range(k):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def profile(N: int) -> None:
    case = with_lambda_star(build_case(generate(N, max(1, N // 10), seed=0), f"synthetic{N}"))
    m = Model(case.network, case.controller, case_windows(case)[-1].op)
    y = equilibrium_of(m)["y"]
    n = y.size
    pl = I.plan(m, I.Options())
    sym = pl.sym
    jd = K.jac_data(y, *m.jac_args)
    val, work, rd = np.empty(sym.nnz), np.empty(n), np.empty(n)
    lv, uv = np.empty(sym.lpos.size), np.empty(sym.upos.size)
    d = 2000.0

    def factor():
        S.assemble(val, jd, sym.jmap, sym.diag, d)
        S.factor(val, sym.dpos, sym.lpos, sym.lrow, sym.lcol, sym.optr, sym.opt, sym.opu,
                 sym.last, sym.nol, S.PIVOT_TOL, d, rd, work)
        S.pack(val, rd, sym.lpos, sym.upos, sym.urow, lv, uv)

    t = {"rhs": per_call(lambda: K.rhs(y, *m.rhs_args)),
         "jac": per_call(lambda: K.jac_data(y, *m.jac_args)),
         "factor": per_call(factor),
         "solve": per_call(lambda: S.solve(lv, sym.lrow, sym.lcol, uv, sym.urow, sym.ucol, rd,
                                           sym.perm, y))}
    dcmg.simulate(case, t_end=1.5, t_eval=np.array([0.0]))
    tr = dcmg.simulate(case, t_eval=np.linspace(0, 10, 101))
    st = tr.stats
    steps = st["steps"] + st["rejected_steps"]
    stages = pl.tableau.stages
    rows = [("right-hand sides", st["rhs_evals"] / steps, t["rhs"]),
            ("Jacobians", st["jac_evals"] / steps, t["jac"]),
            ("assemble, factor, pack", st["lu_decompositions"] / steps, t["factor"]),
            ("solves with refinement", stages + st["refinements"] / steps, t["solve"])]
    wall = st["wall_s"] / steps
    print(f"N = {N} buses, {n} states, {pl.description}; {steps} steps, "
          f"{wall * 1e3:.2f} ms per step measured")
    total = 0.0
    for name, count, each in rows:
        total += count * each
        print(f"  {name:24s} {count:6.2f} x {each * 1e6:8.1f} us = {count * each * 1e3:6.3f} ms "
              f"({each / n * 1e9:.1f} ns per state per call)")
    print(f"  {'rest (vector operations)':24s} {(wall - total) * 1e3:29.3f} ms")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buses", default="3000,10000")
    for N in (int(b) for b in ap.parse_args().buses.split(",")):
        profile(N)


if __name__ == "__main__":
    main()
