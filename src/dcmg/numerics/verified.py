"""Verified linear algebra and root enclosures on batches of small interval problems.

Everything here is rounded outward (:mod:`dcmg.numerics.intervals`) and works on a leading batch
axis ``N`` (one problem per box of a branch and bound):

- :func:`solve`: an enclosure of ``{A^-1 B : A in [A], B in [B]}`` (preconditioned with the
  inverse of the midpoint, then the contracting iteration ``X = C B + (I - C A) X``, started from
  the norm bound ``||X|| <= ||C B|| / (1 - ||I - C A||)``);
- :func:`krawczyk`: the Krawczyk operator ``K(X) = x~ - C F(x~) + (I - C J(X)) (X - x~)``; where
  ``K(X)`` lies in the interior of ``X`` the equations have exactly one root in ``X`` for every
  parameter in the enclosures of ``F(x~)`` and ``J(X)``, and it lies in ``K(X)``;
- :func:`min_eig_lower`: a lower bound of the smallest eigenvalue of every symmetric matrix in an
  interval matrix (congruence with the midpoint's eigenvectors, then Gershgorin discs);
- :func:`rayleigh_upper`: an upper bound of the smallest eigenvalue from a Rayleigh quotient (a
  negative value refutes positive definiteness).
"""

from __future__ import annotations

import numpy as np

from .intervals import Interval, as_interval, down, eye_minus, matmul, matvec, up

__all__ = ["inverse", "krawczyk", "min_eig_lower", "rayleigh_upper", "row_sum_mag", "solve"]


def inverse(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched float inverse; rows where it fails or is not finite get NaN and ok=False."""
    n = M.shape[-1]
    C = np.full(M.shape, np.nan)
    ok = np.all(np.isfinite(M), axis=(-2, -1))
    if ok.any():
        idx = np.flatnonzero(ok)
        try:
            C[idx] = np.linalg.inv(M[idx])
        except np.linalg.LinAlgError:
            for i in idx:
                try:
                    C[i] = np.linalg.inv(M[i])
                except np.linalg.LinAlgError:
                    ok[i] = False
    ok &= np.all(np.isfinite(C), axis=(-2, -1))
    C[~ok] = np.eye(n)
    return C, ok


def row_sum_mag(a: Interval) -> np.ndarray:
    """``max_i sum_j max |a_ij|`` over the last two axes, rounded up (the infinity norm)."""
    s = np.sum(a.mag(), axis=-1)
    k = a.shape[-1]
    return np.max(up(s * (1.0 + 4.0 * k * 2.0 ** -53)), axis=-1)


def solve(A, B, iterations: int = 3) -> tuple[Interval, np.ndarray]:
    """Enclose the solutions of ``A X = B`` for interval ``A (N, n, n)`` and ``B (N, n, k)``.

    Returns ``(X, ok)``; where ``ok`` is False (a singular or too wide ``A``) ``X`` is the whole
    line.
    """
    A, B = as_interval(A), as_interval(B)
    C, ok = inverse(A.mid)
    E = eye_minus(matmul(C, A))
    beta = row_sum_mag(E)
    ok &= beta < 1.0
    Y0 = matmul(C, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = up(np.max(Y0.mag(), axis=-2) / down(1.0 - np.where(ok, beta, 0.0))[:, None])  # (N, k)
    r = np.where(ok[:, None], r, np.inf)
    X = Interval(-r[:, None, :] * np.ones(B.shape[-2])[None, :, None],
                 r[:, None, :] * np.ones(B.shape[-2])[None, :, None])
    for _ in range(iterations):
        X = (Y0 + matmul(E, X)).intersect(X)
    bad = ~ok[:, None, None] | X.empty()
    X = Interval(np.where(bad, -np.inf, X.lo), np.where(bad, np.inf, X.hi))
    return X, ok


def krawczyk(center: np.ndarray, F_center: Interval, jacobian, C: np.ndarray,
             radius: np.ndarray, iterations: int = 6) -> tuple[Interval, np.ndarray]:
    """Prove a unique root near ``center`` (N, n) with the Krawczyk operator.

    Parameters
    ----------
    F_center : Interval (N, n)
        The equations at ``center`` over the parameter set.
    jacobian : callable
        ``jacobian(X, rows) -> Interval (len(rows), n, n)``: the Jacobian over the boxes ``X`` of
        the problems ``rows`` and their parameters.
    C : array (N, n, n)
        The preconditioner, an approximate inverse of the Jacobian at the center.
    radius : array (N, n)
        Initial radius of the box around ``center`` (epsilon-inflated while it fails).

    Returns
    -------
    (X, ok): where ok, every parameter has exactly one root in ``X``.
    """
    N, n = center.shape
    base = Interval(center) - matvec(C, F_center)          # x~ - C F(x~)
    X = Interval.around(center, radius)
    ok = np.zeros(N, bool)
    done = np.zeros(N, bool)
    best = X.copy()
    for _ in range(iterations):
        act = np.flatnonzero(~done)
        if not act.size:
            break
        Xa = X[act]
        E = eye_minus(matmul(C[act], jacobian(Xa, act)))
        K = base[act] + matvec(E, Xa - Interval(center[act]))
        inside = np.all(K.interior_of(Xa), axis=-1)
        good = act[inside]
        ok[good] = True
        done[good] = True
        best[good] = K[inside]
        # epsilon inflation of the rest: the hull of K and X, widened by 10 % of its radius
        rest = ~inside
        H = K[rest].hull(Xa[rest])
        m, r = H.mid, H.rad
        X[act[rest]] = Interval.around(m, r * 1.1 + 1e-300)
    out = Interval(np.where(ok[:, None], best.lo, -np.inf), np.where(ok[:, None], best.hi, np.inf))
    return out, ok


def min_eig_lower(S) -> np.ndarray:
    """A lower bound of ``lambda_min`` of every symmetric matrix in ``S`` (N, n, n).

    With ``Q`` the eigenvectors of the midpoint, ``D = Q^T S Q`` encloses the congruent matrices;
    Gershgorin's discs bound their smallest eigenvalue by
    ``g = min_i (D_ii - sum_{j != i} |D_ij|)``, and since ``Q`` is orthogonal only up to
    ``delta = ||Q^T Q - I||``, ``lambda_min(S) >= g / (1 + delta)`` (``g / (1 - delta)`` if g < 0).
    NaN where ``delta >= 1`` or the enclosure is not finite.
    """
    S = as_interval(S)
    M = S.mid
    M = 0.5 * (M + np.swapaxes(M, -1, -2))
    fin = np.all(np.isfinite(M), axis=(-2, -1)) & np.all(np.isfinite(S.lo) & np.isfinite(S.hi),
                                                           axis=(-2, -1))
    M = np.where(fin[:, None, None], M, 0.0)
    _, Q = np.linalg.eigh(M)
    Qt = np.swapaxes(Q, -1, -2)
    D = matmul(matmul(Qt, S), Q)
    n = S.shape[-1]
    ii = np.arange(n)
    dlo = D.lo[:, ii, ii]
    off = D.mag()
    off[:, ii, ii] = 0.0
    rs = up(np.sum(off, axis=-1) * (1.0 + 4.0 * n * 2.0 ** -53))
    g = np.min(down(dlo - rs), axis=-1)
    delta = row_sum_mag(eye_minus(matmul(Qt, Q)))
    out = np.where(g >= 0, down(g / up(1.0 + delta)), down(g / down(1.0 - delta)))
    return np.where(fin & (delta < 1.0), out, np.nan)


def rayleigh_upper(S, q: np.ndarray) -> np.ndarray:
    """An upper bound of ``lambda_min`` of every symmetric matrix in ``S`` (N, n, n), from the
    Rayleigh quotient at the vectors ``q`` (N, n)."""
    S = as_interval(S)
    num = matvec(matmul(Interval(q[:, None, :]), S)[:, 0, :][:, None, :], Interval(q))[:, 0]
    den = matvec(Interval(q[:, None, :]), Interval(q))[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(num.hi < 0, up(num.hi / den.hi), up(num.hi / den.lo))
    return np.where(den.lo > 0, out, np.inf)        # a vector too small to bound anything
