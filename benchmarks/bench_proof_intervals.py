"""Benchmark: the proof mode's interval kernel, numpy-vectorized (dcmg) against python-flint's arb.

The kernel is the heart of every box of the proof mode (dcmg.analysis.proof): from the enclosures
of theta and sigma' of each DG, ``P2 = I + G Theta``, the verified solve ``Z = P2^-1 Sigma'`` and
``S = B_lambda + sym((I - Theta) Z)``. dcmg: its outward-rounded numpy intervals, all boxes at once
(dcmg.numerics.intervals, dcmg.numerics.verified). Peer: python-flint's arb balls (rigorous, a
maintained C library), one ``arb_mat.solve`` per box, as a scalar interval library has to. The
inputs are the enclosures of real p-boxes of paper4 Scheme 2 (relative size 2^-6 around random
quasi-steady states). Both arms run in ``--rounds`` interleaved rounds: minimum wall and process
CPU time, boxes per second, the load average at the start and the end, and a check that the two
enclosures of S overlap entry by entry (both contain the true S).

Run:  python benchmarks/bench_proof_intervals.py [--boxes 4096] [--flint-boxes 256] [--rounds 3]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _common import CPU_NOTE, interleaved, load_line  # noqa: E402

import dcmg  # noqa: E402
from dcmg.analysis.proof import Chart, fast_subsystem  # noqa: E402
from dcmg.numerics.intervals import Interval  # noqa: E402
from dcmg.numerics.verified import solve  # noqa: E402


def numpy_kernel(G: Interval, theta: Interval, dsig: Interval, B: np.ndarray) -> Interval:
    N, m = theta.shape
    ii = np.arange(m)
    P2 = Interval(np.eye(m)) + G[None] * theta[:, None, :]
    M = Interval(np.zeros((N, m, m)))
    M[:, ii, ii] = dsig
    Z, _ = solve(P2, M)
    R = (1.0 - theta)[:, :, None] * Z
    S = 0.5 * (R + Interval(np.swapaxes(R.lo, 1, 2), np.swapaxes(R.hi, 1, 2)))
    S[:, ii, ii] = S[:, ii, ii] + B
    return S


def flint_kernel(flint, G: Interval, theta: Interval, dsig: Interval, B: np.ndarray) -> list:
    arb, arb_mat = flint.arb, flint.arb_mat
    m = G.shape[0]

    def ball(lo, hi):
        return arb(lo).union(arb(hi))

    g = [[ball(G.lo[i, j], G.hi[i, j]) for j in range(m)] for i in range(m)]
    out = []
    for k in range(theta.shape[0]):
        th = [ball(theta.lo[k, j], theta.hi[k, j]) for j in range(m)]
        ds = [ball(dsig.lo[k, j], dsig.hi[k, j]) for j in range(m)]
        P2 = arb_mat([[(1 if i == j else 0) + g[i][j] * th[j] for j in range(m)]
                      for i in range(m)])
        M = arb_mat([[ds[i] if i == j else 0 for j in range(m)] for i in range(m)])
        try:
            Z = P2.solve(M)
        except ZeroDivisionError:      # arb cannot prove P2 nonsingular: no enclosure
            out.append(None)
            continue
        R = [[(1 - th[i]) * Z[i, j] for j in range(m)] for i in range(m)]
        out.append([[(R[i][j] + R[j][i]) / 2 + (B[i] if i == j else 0) for j in range(m)]
                    for i in range(m)])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boxes", type=int, default=4096)
    ap.add_argument("--flint-boxes", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    try:
        import flint
    except ImportError:
        sys.exit("python-flint is not installed (pip install python-flint): no peer to compare")
    warnings.simplefilter("ignore")
    print(load_line("at the start"))
    case = dcmg.load_case("paper4", scheme="2", overrides={"controller.B_lambda": 1.68})
    fs = fast_subsystem(case)
    ch = Chart(fs, -2.0, 2.0)
    rng = np.random.default_rng(0)
    sol = fs.solve(rng.uniform(-2, 2, (a.boxes, fs.m)), sensitivity=False)
    p = sol.p[sol.converged]
    span = ch.box[1] - ch.box[0]
    r = ch.enclose(Interval(p - span * 2.0 ** -7, p + span * 2.0 ** -7))
    keep = ~r["excluded"]
    theta, y = r["theta"][keep], r["sigma"][keep]
    dsig = ch.dsigma(y)
    n = theta.shape[0]
    nf = min(a.flint_boxes, n)
    arms = {"dcmg numpy intervals": lambda: numpy_kernel(ch.G, theta, dsig, ch.B_lambda),
            "python-flint arb": lambda: flint_kernel(flint, ch.G, theta[:nf], dsig[:nf],
                                                     ch.B_lambda)}
    res = interleaved(arms, a.rounds)
    S_np = res["dcmg numpy intervals"].out
    S_fl = res["python-flint arb"].out
    both = [k for k in range(nf) if S_fl[k] is not None]
    overlap = all(float(S_fl[k][i][j].lower()) <= S_np.hi[k, i, j] and
                  S_np.lo[k, i, j] <= float(S_fl[k][i][j].upper())
                  for k in both for i in range(fs.m) for j in range(fs.m))
    fin = np.all(np.isfinite(S_np.lo[:nf]) & np.isfinite(S_np.hi[:nf]), axis=(1, 2))
    print(f"paper4 Scheme 2, B_lambda = 1.68: {n} p-boxes (flint: the first {nf})")
    print(f"{'arm':24s} {'boxes':>7s} {'wall [s]':>10s} {'CPU [s]':>10s} {'boxes/s (CPU)':>14s}")
    for k, t in res.items():
        nb = n if k.startswith("dcmg") else nf
        print(f"{k:24s} {nb:7d} {t.wall:10.4f} {t.cpu:10.4f} {nb / max(t.cpu, 1e-9):14.0f}")
    rate_np = n / max(res["dcmg numpy intervals"].cpu, 1e-9)
    rate_fl = nf / max(res["python-flint arb"].cpu, 1e-9)
    print(f"speed-up per box (CPU): {rate_np / rate_fl:.1f}x; enclosed by arb: {len(both)}/{nf} "
          f"boxes, by dcmg: {int(fin.sum())}/{nf}; the enclosures overlap on every entry: "
          f"{overlap}")
    print(CPU_NOTE)
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
