"""Branch and bound that decides ``q(x) > target`` over a box, from verified enclosures.

The problem supplies two vectorized functions:

- ``enclose(lo, hi) -> Bounds`` for a batch of boxes: which boxes hold no point of the domain
  (``excluded``), a verified lower bound of ``q`` over each box (``lower``; NaN when none), an
  estimate of ``q`` (``estimate``: where it is below the target, the box's midpoint is tried as a
  counterexample) and a split preference per coordinate (``score``);
- ``refute(points) -> (upper, valid)``: a verified upper bound of ``q`` at points, and whether each
  point is verified to belong to the domain.

A box is *decided* when excluded or when its lower bound exceeds the target; one valid point whose
upper bound is below the target *refutes* the claim. Other boxes are bisected along the coordinate
with the largest ``relative width + score``; boxes narrower than ``min_width`` (relative) are not
split and stay undecided. Boxes are taken last-in first-out (depth first), in batches.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Bounds", "Search", "branch_and_bound"]


@dataclass
class Bounds:
    """What ``enclose`` returns for N boxes of dimension m."""

    excluded: np.ndarray   # (N,) bool
    lower: np.ndarray      # (N,) verified lower bound of q (NaN: none)
    estimate: np.ndarray   # (N,) estimate of q (inf: none)
    score: np.ndarray      # (N, m) split preference (>= 0)


@dataclass
class Search:
    """The outcome of :func:`branch_and_bound`."""

    verdict: str                 # "proved", "refuted" or "undecided"
    lower: float                 # min lower bound over the certified boxes (inf if none)
    boxes: int                   # boxes evaluated
    certified: int
    excluded: int
    decided_fraction: float      # share of the box's volume decided
    left_lo: np.ndarray          # (K, m) the undecided boxes (budget or min width reached)
    left_hi: np.ndarray
    finest: float                # smallest relative width reached by a split
    max_depth: int
    seconds: float
    witness: np.ndarray | None = None     # the refuting point
    witness_upper: float = float("nan")   # its verified upper bound


def branch_and_bound(enclose, refute, lo: np.ndarray, hi: np.ndarray, target: float = 0.0,
                     budget_s: float = 300.0, batch: int = 4096, min_width: float = 1e-13,
                     progress=None) -> Search:
    """Decide ``q > target`` over the box ``[lo, hi]`` (see the module docstring).

    ``progress(decided_fraction, 1.0)`` is called after every batch.
    """
    t0 = time.perf_counter()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    span = hi - lo
    m = lo.size
    qlo, qhi, qd = [lo[None]], [hi[None]], [np.zeros(1, int)]
    left_lo, left_hi = [], []
    decided = 0.0
    lower = np.inf
    n = n_cert = n_excl = 0
    max_depth = 0
    finest = 1.0
    witness, w_up = None, float("nan")
    while True:
        L = np.concatenate(qlo) if len(qlo) > 1 else qlo[0]
        H = np.concatenate(qhi) if len(qhi) > 1 else qhi[0]
        D = np.concatenate(qd) if len(qd) > 1 else qd[0]
        qlo, qhi, qd = [L], [H], [D]
        if not L.shape[0] or time.perf_counter() - t0 > budget_s:
            break
        k = min(batch, L.shape[0])
        Lb, Hb, Db = L[-k:], H[-k:], D[-k:]
        qlo, qhi, qd = [L[:-k]], [H[:-k]], [D[:-k]]
        n += k
        b = enclose(Lb, Hb)
        rel = (Hb - Lb) / span
        vol = np.prod(rel, axis=1)
        cert = ~b.excluded & (b.lower > target)
        n_excl += int(b.excluded.sum())
        n_cert += int(cert.sum())
        if cert.any():
            lower = min(lower, float(np.min(b.lower[cert])))
        decided += float(vol[b.excluded | cert].sum())
        rest = np.flatnonzero(~b.excluded & ~cert)
        if rest.size:
            cand = rest[b.estimate[rest] < target]
            if cand.size:
                pm = 0.5 * (Lb[cand] + Hb[cand])
                up_, valid = refute(pm)
                hit = np.flatnonzero(valid & (up_ < target))
                if hit.size:
                    j = hit[np.argmin(up_[hit])]
                    witness, w_up = pm[j], float(up_[j])
                    break
            Lr, Hr, Dr, rr = Lb[rest], Hb[rest], Db[rest], rel[rest]
            score = rr + np.where(np.isfinite(b.score[rest]), b.score[rest], 1.0)
            j = np.argmax(score, axis=1)
            ii = np.arange(rest.size)
            tiny = rr[ii, j] < min_width
            if tiny.any():
                left_lo.append(Lr[tiny])
                left_hi.append(Hr[tiny])
            keep = ~tiny
            Lr, Hr, Dr, j = Lr[keep], Hr[keep], Dr[keep], j[keep]
            if Lr.shape[0]:
                ii = np.arange(Lr.shape[0])
                mid = 0.5 * (Lr[ii, j] + Hr[ii, j])
                H1, L2 = Hr.copy(), Lr.copy()
                H1[ii, j] = mid
                L2[ii, j] = mid
                qlo.append(np.concatenate([Lr, L2]))
                qhi.append(np.concatenate([H1, Hr]))
                qd.append(np.concatenate([Dr + 1, Dr + 1]))
                max_depth = max(max_depth, int(Dr.max()) + 1)
                finest = min(finest, float(np.min((Hr - Lr)[ii, j] / span[j])) / 2)
        if progress is not None:
            progress(min(decided, 1.0), 1.0)
    L = np.concatenate(qlo) if len(qlo) > 1 else qlo[0]
    H = np.concatenate(qhi) if len(qhi) > 1 else qhi[0]
    left_lo = np.concatenate([L] + left_lo) if left_lo else L
    left_hi = np.concatenate([H] + left_hi) if left_hi else H
    secs = time.perf_counter() - t0
    if witness is not None:
        verdict = "refuted"
    elif left_lo.shape[0] == 0:
        verdict = "proved"
    else:
        verdict = "undecided"
    return Search(verdict=verdict, lower=lower, boxes=n, certified=n_cert, excluded=n_excl,
                  decided_fraction=min(decided, 1.0), left_lo=left_lo.reshape(-1, m),
                  left_hi=left_hi.reshape(-1, m), finest=finest, max_depth=max_depth,
                  seconds=secs, witness=witness, witness_upper=w_up)
