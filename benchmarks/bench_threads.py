"""Benchmark (issue 23, item 5): BLAS threads and the delayed roots' eigen-solver on a shared machine.

Prints side by side, in one run:

- a dense 1,225 x 1,225 ``numpy.linalg.eigvals`` (paper4's delay generator with N = 150 nodes:
  25 + 150 x 8 rows) with the BLAS pool at one thread per core (the library's default) and at one
  thread (dcmg's default, ``dcmg.threads``);
- ``dcmg.delay_margin(paper4)`` (its CLI defaults: 24 delays up to 10 s) with the eigen-solve of
  before issue 23 -- every generator's eigenvalues dense, the rightmost root checked again with
  2N nodes, dense; the equilibrium and the Newton refinement are today's -- at one thread per
  core and at one thread, and with today's (dense or shift-invert Arnoldi by size, the rightmost
  roots checked by the argument-principle count instead of the 2N generator) at one thread;
- the 6 rightmost roots of that 1,225-row generator (paper4 with every link delayed 0.5 s) at
  one thread: all its eigenvalues by LAPACK against shift-invert Arnoldi on the sparse matrix,
  each checked by the argument-principle count (``dcmg.numerics.dde.rightmost_roots``).

Each arm is timed in interleaved rounds (every arm once per round, so a change of the machine's
load hits them alike); the minimum over the rounds is printed, wall time and the process' CPU time
(all its threads) side by side, with the 1-minute load average at the start and after each round.
``--busy K`` runs K busy-loop processes during the measurement (the shared machine of the issue),
stopped at the end.

Run:  python benchmarks/bench_threads.py [--rounds 3] [--busy 2]
Run it without ``OPENBLAS_NUM_THREADS``/``OMP_NUM_THREADS`` in the environment: they cap the pool
the "per core" arms ask for.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))

from _common import interleaved_best  # noqa: E402

import dcmg  # noqa: E402
from dcmg.analysis import delays  # noqa: E402
from dcmg.numerics import dde  # noqa: E402


def blas_pool() -> str:
    return ", ".join(f"{p['internal_api']} {p['num_threads']}" for p in threadpool_info()
                     if p["user_api"] == "blas")


@contextmanager
def threads(n: int):
    """Every BLAS/OpenMP pool at ``n`` threads, dcmg's own limit included."""
    dcmg.set_blas_threads(n)
    try:
        with threadpool_limits(limits=n):
            yield
    finally:
        dcmg.set_blas_threads(None)


@contextmanager
def method_before():
    """The eigen-solve of the delayed roots before this change: dense LAPACK for every generator
    and the rightmost root computed again with 2N nodes (dense), no root count."""
    saved = dde.DENSE_MAX, dde.count_roots
    dde.DENSE_MAX = 10**9
    dde.count_roots = lambda *a, **k: None
    try:
        yield
    finally:
        dde.DENSE_MAX, dde.count_roots = saved


def arm(n: int, ctx, f):
    """``f`` with every pool at ``n`` threads, inside ``ctx`` (a method) when given."""
    def run():
        with threads(n), (ctx() if ctx else _nothing()):
            f()
    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--busy", type=int, default=0, help="busy-loop processes during the run")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    case = dcmg.load_case("paper4")
    _, m, y = delays.delayed_model(case, 0.5)
    A0, As, taus, _ = delays.delay_system(m, y)
    G = dde.generator(A0, As, taus, 150)
    dcmg.delay_margin(case, points=2)                  # warm-up: imports, caches
    margins = {}

    found = {}

    def roots(solver):
        def run():
            info = {}
            r, _ = dde.rightmost_roots(A0, As, taus, N=150, k=6, solver=solver, info=info)
            found[solver] = (r, info)
        return run

    def dm(tag):
        def run():
            margins[tag] = dcmg.delay_margin(case).result["margin_s"]
        return run

    arms = [
        (f"eigvals {G.shape[0]} x {G.shape[1]}, {cores} threads (library default)", cores,
         None, lambda: np.linalg.eigvals(G)),
        (f"eigvals {G.shape[0]} x {G.shape[1]}, 1 thread", 1, None, lambda: np.linalg.eigvals(G)),
        (f"delay_margin(paper4), eigen-solve before, {cores} threads", cores, method_before,
         dm("before, cores")),
        ("delay_margin(paper4), eigen-solve before, 1 thread", 1, method_before, dm("before, 1")),
        ("delay_margin(paper4), eigen-solve now, 1 thread (default)", 1, None, dm("now, 1")),
        (f"6 rightmost roots, N = 150 ({G.shape[0]} rows), dense, 1 thread", 1, None,
         roots("dense")),
        (f"6 rightmost roots, N = 150 ({G.shape[0]} rows), sparse, 1 thread", 1, None,
         roots("sparse")),
    ]
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    loads = [os.getloadavg()[0]]
    best = {name: (np.inf, np.inf) for name, *_ in arms}
    try:
        for _ in range(args.rounds):
            r = interleaved_best({name: arm(n, ctx, f) for name, n, ctx, f in arms}, 1)
            best = {k: (min(best[k][0], r[k][0]), min(best[k][1], r[k][1])) for k in best}
            loads.append(os.getloadavg()[0])
    finally:
        for p in busy:
            p.kill()
            p.wait()
    print(f"{cores} cores; BLAS at start: {blas_pool()}; {args.busy} busy-loop processes; "
          f"1-minute load average at the start and after each round: "
          f"{' '.join(f'{v:.2f}' for v in loads)}; minimum of {args.rounds} interleaved rounds")
    w = max(len(a[0]) for a in arms)
    print(f"{'':{w}}  {'wall [s]':>9}  {'CPU [s]':>9}")
    for name, *_ in arms:
        print(f"{name:{w}}  {best[name][0]:9.3f}  {best[name][1]:9.3f}")
    print("delay margins found [s]:", {k: v for k, v in margins.items()})
    rd, rs = (_canonical(found[k][0]) for k in ("dense", "sparse"))
    print(f"rightmost roots, sparse against dense: largest difference {np.max(np.abs(rs - rd)):.2e}; "
          f"count check: dense {found['dense'][1]['count']} right of "
          f"{found['dense'][1]['abscissa']:.4g}, {found['dense'][1]['found']} found; sparse "
          f"{found['sparse'][1]['count']} right of {found['sparse'][1]['abscissa']:.4g}, "
          f"{found['sparse'][1]['found']} found ({found['sparse'][1]['solver']})")


def _canonical(z):
    """Roots sorted by real part, each with a non-negative imaginary part (a truncation to k roots
    may keep either member of a conjugate pair)."""
    z = z.real + 1j * np.abs(z.imag)
    return z[np.lexsort((z.imag, z.real))]


@contextmanager
def _nothing():
    yield


if __name__ == "__main__":
    main()
