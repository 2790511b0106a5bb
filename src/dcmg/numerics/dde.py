"""Characteristic roots of a linear delay differential equation ``x' = A_0 x + sum_l A_l
x(t - tau_l)``: the spectral (infinitesimal-generator) discretization of Breda, Maset and
Vermiglio (SIAM J. Sci. Comput. 27, 2005) on Chebyshev nodes, Newton refinement on the
characteristic matrix, and an independent count of the roots right of a line by the argument
principle (:func:`count_roots`). Matrices only: :mod:`dcmg.analysis.delays` builds them from a
grid's model (docs/small-signal.md, Delays).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError, SolverError


def cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points ``x_j = cos(pi j / N)`` and the differentiation matrix (Trefethen,
    Spectral Methods in MATLAB, ch. 6)."""
    if N == 0:
        return np.array([1.0]), np.zeros((1, 1))
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.ones(N + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    D -= np.diag(D.sum(axis=1))
    return x, D


def _lagrange_row(nodes: np.ndarray, t: float) -> np.ndarray:
    """Weights of the polynomial interpolant through ``nodes`` evaluated at ``t`` (barycentric)."""
    d = t - nodes
    hit = np.flatnonzero(np.abs(d) < 1e-14 * max(1.0, np.max(np.abs(nodes))))
    if hit.size:
        w = np.zeros(nodes.size)
        w[hit[0]] = 1.0
        return w
    n = nodes.size
    bw = np.array([1.0 / np.prod(nodes[j] - np.delete(nodes, j)) for j in range(n)])
    r = bw / d
    return r / r.sum()


def _delayed_columns(As: list[np.ndarray]) -> np.ndarray:
    """The states that enter delayed: the nonzero columns of the ``A_l``."""
    return np.flatnonzero(np.any(np.abs(np.stack(As)) > 0, axis=(0, 1)))


def generator(A0: np.ndarray, As: list[np.ndarray], taus: list[float], N: int,
              sparse: bool = False):
    """The discretized infinitesimal generator of ``x' = A0 x + sum A_l x(t - tau_l)`` on
    ``N + 1`` Chebyshev nodes of ``[-max tau, 0]``. Only the states that enter delayed (the
    nonzero columns S of the ``A_l``) need a past: the unknowns are ``x(0)`` (all n states) and
    ``x_S`` at the N other nodes, size ``n + N |S|``. ``sparse``: a ``scipy.sparse`` CSC matrix
    (the past's rows are ``D (x) I_|S|``, Kronecker products of the differentiation matrix)."""
    n = A0.shape[0]
    tmax = max(taus) if taus else 0.0
    if tmax <= 0:
        M = A0 + sum(As, np.zeros_like(A0))
        return sp.csc_matrix(M) if sparse else M
    S = _delayed_columns(As)
    m = S.size
    x, D = cheb(N)
    theta = tmax * (x - 1.0) / 2.0                # theta_0 = 0, theta_N = -tmax
    Dt = (2.0 / tmax) * D
    if sparse:
        E = sp.csr_matrix((np.ones(m), (np.arange(m), S)), shape=(m, n))    # x(0) -> x_S(0)
        top0 = sp.csr_matrix(A0)
        past = sp.csr_matrix((n, N * m))
        for A, tau in zip(As, taus, strict=True):
            w = _lagrange_row(theta, -tau)
            AS = sp.csr_matrix(A[:, S])
            top0 = top0 + w[0] * (AS @ E)
            past = past + sp.kron(sp.csr_matrix(w[None, 1:]), AS)
        Im = sp.identity(m, format="csr")
        bottom = sp.hstack([sp.kron(sp.csr_matrix(Dt[1:, :1]), Im) @ E,
                            sp.kron(sp.csr_matrix(Dt[1:, 1:]), Im)])
        return sp.vstack([sp.hstack([top0, past]), bottom]).tocsc()
    M = np.zeros((n + N * m, n + N * m))
    M[:n, :n] = A0
    for A, tau in zip(As, taus, strict=True):
        w = _lagrange_row(theta, -tau)
        AS = A[:, S]
        M[:n, S] += w[0] * AS
        for j in range(1, N + 1):
            if w[j]:
                M[:n, n + (j - 1) * m:n + j * m] += w[j] * AS
    # d/dtheta of the past at nodes 1..N: the node-0 value is x(0)_S
    for j in range(1, N + 1):
        r = slice(n + (j - 1) * m, n + j * m)
        M[r, S] = Dt[j, 0] * np.eye(m)
        for q in range(1, N + 1):
            M[r, n + (q - 1) * m:n + q * m] = Dt[j, q] * np.eye(m)
    return M


def _null_vector(M: np.ndarray) -> np.ndarray:
    """An approximate null vector of ``M`` (near-singular): two steps of inverse iteration from a
    fixed generic vector, or the last right singular vector when ``M`` is exactly singular."""
    v = np.random.default_rng(0).standard_normal(M.shape[0]).astype(complex)
    try:
        for _ in range(2):
            v = np.linalg.solve(M, v)
            v /= np.linalg.norm(v)
    except np.linalg.LinAlgError:
        v = np.full(M.shape[0], np.nan)
    if np.all(np.isfinite(v)):
        return v
    return np.linalg.svd(M)[2][-1].conj()


def _refine(s0: complex, A0, As, taus, iters: int = 30) -> tuple[complex, float]:
    """Newton on ``M(s) v = 0`` (``M(s) = s I - A0 - sum A_l exp(-s tau_l)``) from ``s0``;
    returns the root and the relative residual ``sigma_min(M(s)) / ||M(s)||``."""
    n = A0.shape[0]
    eye = np.eye(n)

    def Mof(s):
        return s * eye - A0 - sum((A * np.exp(-s * t) for A, t in zip(As, taus, strict=True)),
                                  np.zeros((n, n), complex))

    def dM(s):
        return eye + sum((t * A * np.exp(-s * t) for A, t in zip(As, taus, strict=True)),
                         np.zeros((n, n), complex))

    s = complex(s0)
    v = _null_vector(Mof(s))
    c = v.conj() / np.vdot(v, v)
    for _ in range(iters):
        M = Mof(s)
        J = np.zeros((n + 1, n + 1), complex)
        J[:n, :n] = M
        J[:n, n] = dM(s) @ v
        J[n, :n] = c
        F = np.concatenate([M @ v, [c @ v - 1.0]])
        try:
            step = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            break
        v = v + step[:n]
        s = s + step[n]
        if abs(step[n]) <= 1e-13 * max(1.0, abs(s)):
            break
    sv = np.linalg.svd(Mof(s), compute_uv=False)
    return s, float(sv[-1] / max(sv[0], 1e-300))


#: generators with more rows than this are solved by shift-invert Arnoldi (ARPACK) on the sparse
#: matrix; smaller ones by LAPACK's dense QR algorithm (measured crossover, one BLAS thread:
#: docs/small-signal.md, Delays)
DENSE_MAX = 600

#: most eigenvalues one shift-invert search asks ARPACK for before it falls back to LAPACK
SPARSE_MAX = 160

#: most evaluations of the characteristic matrix one root count may take
COUNT_MAX = 20_000


def count_roots(A0: np.ndarray, As: list[np.ndarray], taus: list[float], a: float,
                max_samples: int = COUNT_MAX) -> int | None:
    """The number of characteristic roots with ``Re s > a`` (with multiplicity), by the argument
    principle on the line ``Re s = a``, independently of any discretization.

    With ``f(s) = det(s I - A0 - sum A_l exp(-s tau_l))`` (entire, ``f(conj s) = conj f(s)``)
    the count is ``n / 2 - [arg f(a + i inf) - arg f(a)] / pi``. The phase is followed on
    ``[0, Omega]`` by adaptive sampling (steps refined until successive phase increments agree
    with the phase derivative ``Re tr(M^-1 M')`` to pi/8 and stay below pi/2), where ``Omega`` is
    the frequency past which the delayed loop gain ``sum_l ||E_S^T (sI - A0)^-1 A_l E_S||
    exp(-a tau_l)`` (``E_S``: the columns of the delayed states) stays below 1/2 on the line
    (checked on a log grid with the resonances of A0, and bounded by ``sum ||A_l|| exp(-a tau_l)
    / (|s| - ||A0||)`` past ``||A0|| + 2 sum ||A_l|| exp(-a tau_l)``); beyond it the phase is that
    of ``det(sI - A0)`` (in closed form from the eigenvalues of A0) plus the principal arguments of
    the eigenvalues of the small factor, which stay in the right half-plane.

    ``f`` is evaluated through the eigendecomposition of A0 (``det(sI - A0)`` times an
    ``|S| x |S|`` determinant), checked against the full determinant at both ends of the tracked
    interval. Returns None when the count cannot be made: the line passes (numerically) through an
    eigenvalue of A0 or a root, the eigenvectors of A0 are too ill-conditioned for the reduced
    evaluation (condition number above 1e10, or the check fails), or more than ``max_samples``
    evaluations would be needed (very long delays).
    """
    A0 = np.asarray(A0, float)
    n = A0.shape[0]
    taus = [float(t) for t in taus]
    if not As or max(taus) <= 0:
        ev = np.linalg.eigvals(A0 + sum(As, np.zeros_like(A0)))
        return int(np.sum(ev.real > a))
    f = _LineDeterminant.of(A0, As, taus, a)
    if f is None:
        return None
    Omega = f.crossover()
    tracked = f.tracked_phase(Omega, max_samples) if Omega > 0 else 0.0
    if tracked is None or not f.agrees_with_full_determinant(Omega):
        return None
    tail_A, arg_small = f.tail_phase(Omega)
    Z = n / 2 - (tracked + tail_A - arg_small) / np.pi
    if not np.isfinite(Z) or abs(Z - round(Z)) > 0.05:
        return None
    return int(round(Z))


class _LineDeterminant:
    """``f(s) = det(s I - A0 - sum A_l exp(-s tau_l))`` on the line ``Re s = a``, evaluated
    through the eigendecomposition ``A0 = V diag(mu) V^-1``: ``det(sI - A0)`` in closed form times
    the ``|S| x |S|`` determinant of ``I - X(s)`` (:func:`count_roots`)."""

    def __init__(self, A0, As, taus, a, S, mu, V):
        self.A0, self.As, self.taus, self.a = A0, As, taus, a
        self.tau = np.asarray(taus)
        self.damp = np.exp(-a * self.tau)
        self.S, self.m = S, S.size
        self.mu, self.d = mu, a - mu.real
        self.P = V[S, :]                                              # m x n
        self.Q = np.stack([np.linalg.solve(V, A[:, S]) for A in As])  # L x n x m

    @classmethod
    def of(cls, A0, As, taus, a) -> _LineDeterminant | None:
        """None when the eigenvectors of A0 are too ill-conditioned or the line passes
        (numerically) through an eigenvalue of A0."""
        mu, V = np.linalg.eig(A0)
        if np.linalg.cond(V) > 1e10:
            return None
        if np.min(np.abs(a - mu.real)) <= 1e-9 * max(1.0, float(np.max(np.abs(mu)))):
            return None
        return cls(A0, As, taus, a, _delayed_columns(As), mu, V)

    def reduced(self, w: np.ndarray):
        """X(s) = sum_l exp(-s tau_l) E_S^T (sI - A0)^-1 A_l E_S, its derivative in s, and the
        blocks G_l(s) = E_S^T (sI - A0)^-1 A_l E_S, at s = a + i w (batched)."""
        P, Q, tau = self.P, self.Q, self.tau
        s = self.a + 1j * w
        r = 1.0 / (s[:, None] - self.mu[None, :])            # B x n
        G = (P[None] * r[:, None, :])[:, None] @ Q[None]     # B x L x m x m
        dG = -((P[None] * (r * r)[:, None, :])[:, None] @ Q[None])
        e = np.exp(-s[:, None] * tau[None, :])               # B x L
        X = np.einsum("bl,blij->bij", e, G)
        dX = np.einsum("bl,blij->bij", e, dG - tau[None, :, None, None] * G)
        return X, dX, G

    def gain(self, w: np.ndarray) -> np.ndarray:
        """The delayed loop gain ``sum_l ||G_l(a + i w)|| exp(-a tau_l)``."""
        out = np.zeros(w.size)
        for k in range(0, w.size, 512):
            _, _, G = self.reduced(w[k:k + 512])
            sv = np.linalg.norm(G, 2, axis=(2, 3))           # B x L
            out[k:k + 512] = sv @ self.damp
        return out

    def crossover(self) -> float:
        """``Omega``: the frequency past which the loop gain stays below 1/2 on the line."""
        A0, As, S, mu, tau = self.A0, self.As, self.S, self.mu, self.tau
        nA0 = float(np.linalg.norm(A0, 2))
        cA = float(sum(np.linalg.norm(A[:, S], 2) * e for A, e in zip(As, self.damp, strict=True)))
        w_tail = nA0 + 2.0 * cA
        w_lo = 1e-3 * min(1.0 / tau.max(), 1.0)
        grid = np.geomspace(w_lo, max(w_tail, 2 * w_lo),
                            1 + int(40 * np.log10(max(w_tail, 2 * w_lo) / w_lo)))
        grid = np.unique(np.concatenate([[0.0], grid, np.abs(mu.imag[np.abs(mu.imag) < w_tail])]))
        over = np.flatnonzero(self.gain(grid) >= 0.5)
        return float(grid[min(over[-1] + 1, grid.size - 1)]) if over.size else 0.0

    def phase(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """arg f(a + i w) modulo 2 pi and its derivative in w."""
        if w.size > 512:
            parts = [self.phase(w[k:k + 512]) for k in range(0, w.size, 512)]
            return np.concatenate([q[0] for q in parts]), np.concatenate([q[1] for q in parts])
        mu, d = self.mu, self.d
        X, dX, _ = self.reduced(w)
        R = np.eye(self.m) - X
        sign, _ = np.linalg.slogdet(R)
        dlog = -np.trace(np.linalg.solve(R, dX), axis1=1, axis2=2)     # g'/g
        # det(sI - A0) = prod(s - mu): its continuous argument and derivative in closed form
        dd = (w[:, None] - mu.imag[None, :])
        psi = np.sum(np.arctan(dd / d[None, :]) + np.where(d < 0, -np.pi, 0.0)[None, :], axis=1)
        dpsi = np.sum(d[None, :] / (d[None, :] ** 2 + dd ** 2), axis=1)
        return psi + np.angle(sign), dpsi + dlog.real

    def tracked_phase(self, Omega: float, max_samples: int) -> float | None:
        """The phase increment over ``[0, Omega]`` by adaptive sampling (None past
        ``max_samples`` evaluations or a step that cannot be refined)."""
        h0 = min(np.pi / (8 * self.tau.max()), Omega / 32)
        n0 = int(np.ceil(Omega / h0)) + 1
        if n0 > max_samples:
            return None
        w = np.linspace(0.0, Omega, n0)
        p, dp = self.phase(w)
        used = n0
        while True:
            h = np.diff(w)
            inc = np.angle(np.exp(1j * np.diff(p)))
            pred = 0.5 * h * (dp[1:] + dp[:-1])
            bad = (np.abs(inc - pred) > np.pi / 8) | (h * np.maximum(np.abs(dp[1:]),
                                                                    np.abs(dp[:-1])) > np.pi / 2)
            if not bad.any():
                break
            if np.any(h[bad] <= 1e-13 * max(1.0, Omega)) or used + int(bad.sum()) > max_samples:
                return None
            wm = 0.5 * (w[:-1][bad] + w[1:][bad])
            pm, dpm = self.phase(wm)
            used += wm.size
            order = np.argsort(np.concatenate([w, wm]), kind="stable")
            w = np.concatenate([w, wm])[order]
            p = np.concatenate([p, pm])[order]
            dp = np.concatenate([dp, dpm])[order]
        return float(np.sum(np.angle(np.exp(1j * np.diff(p)))))

    def agrees_with_full_determinant(self, Omega: float) -> bool:
        """The reduced evaluation against the full determinant at both ends of ``[0, Omega]``."""
        A0, As, taus, n = self.A0, self.As, self.taus, self.A0.shape[0]
        for w_end in (0.0, Omega):
            s_end = self.a + 1j * w_end
            full = np.linalg.slogdet(s_end * np.eye(n) - A0 - sum(
                A * np.exp(-s_end * t) for A, t in zip(As, taus, strict=True)))[0]
            if abs(np.angle(full * np.exp(-1j * self.phase(np.array([w_end]))[0][0]))) > 1e-6:
                return False
        return True

    def tail_phase(self, Omega: float) -> tuple[float, float]:
        """The phase from ``a + i Omega`` to ``a + i inf``: that of ``det(sI - A0)`` in closed
        form, and the arguments of the small factor's eigenvalues at Omega to subtract (they
        stay in the right half-plane beyond it)."""
        mu, d = self.mu, self.d
        tail_A = float(np.sum(np.where(d > 0, np.pi / 2, -1.5 * np.pi)
                              - (np.arctan((Omega - mu.imag) / d) + np.where(d < 0, -np.pi, 0.0))))
        X, _, _ = self.reduced(np.array([Omega]))
        arg_small = float(np.sum(np.angle(np.linalg.eigvals(np.eye(self.m) - X[0]))))
        return tail_A, arg_small


def _abscissa(ev: np.ndarray, k: int) -> float | None:
    """A line ``Re s = a`` left of the k rightmost of ``ev`` (sorted by decreasing real part): in
    the first gap between consecutive real parts, among the next k, at least a quarter as wide as
    the widest of them (a line far from the roots makes the count cheap; one close to the k-th
    keeps the roots to be found few)."""
    re = ev.real
    if re.size <= k:
        return None
    j = np.arange(k, min(2 * k, re.size - 1) + 1)
    gaps = re[j - 1] - re[j]
    if gaps.max() <= 1e-9 * max(1.0, abs(re[k - 1])):
        return None
    i = int(np.flatnonzero(gaps >= 0.25 * gaps.max())[0])
    return float(0.5 * (re[j[i] - 1] + re[j[i]]))


def _shift(taus: list[float]) -> float:
    """The real shift of the shift-invert search: right of the rightmost roots, on their scale."""
    return 1.0137 * min(1.0, 1.0 / max(taus))


def _nearest(M, sigma: float, p: int) -> np.ndarray:
    """The ``p`` eigenvalues of the sparse ``M`` nearest ``sigma`` (shift-invert Arnoldi, ARPACK,
    one sparse LU), sorted by decreasing real part."""
    size = M.shape[0]
    lu = spla.splu((M - sigma * sp.identity(size, format="csc")).tocsc())
    op = spla.LinearOperator((size, size), matvec=lu.solve, dtype=float)
    v0 = np.random.default_rng(0).standard_normal(size)
    mu = spla.eigs(op, k=p, which="LM", v0=v0, tol=1e-13, return_eigenvectors=False,
                   ncv=min(size, max(2 * p + 1, 20)))
    ev = sigma + 1.0 / mu
    return ev[np.argsort(-ev.real)]


def search(A0: np.ndarray, As: list[np.ndarray], taus: list[float], N: int = 24, k: int = 12,
           solver: str = "auto", verify: bool = True) -> tuple[np.ndarray, dict]:
    """Candidate rightmost eigenvalues of the generator (sorted by decreasing real part) and how
    they were found: ``solver`` ("dense": all eigenvalues by LAPACK; "sparse": the nearest to a
    real shift right of them by shift-invert Arnoldi; "auto": sparse above :data:`DENSE_MAX`
    rows) and, with ``verify``, the root count of :func:`count_roots` right of a line left of the
    k-th, against the eigenvalues found there.

    The sparse search asks for more eigenvalues (3k, doubling up to :data:`SPARSE_MAX`) until
    the found ones right of the line are as many as the count; when the count is not made, does
    not match, or ARPACK fails, the dense eigenvalues are taken instead (``solver`` in the info
    says "dense (fallback)"). Info keys: ``solver``, ``size``, ``abscissa``, ``count``,
    ``found``, ``verified`` (True, False, or None when no count was made).
    """
    if solver not in ("auto", "dense", "sparse"):
        raise InputError(f"solver = {solver!r}: must be 'auto', 'dense' or 'sparse'")
    delayed = bool(taus) and max(taus) > 0
    size = A0.shape[0] + (N * _delayed_columns(As).size if delayed else 0)
    info = {"solver": "dense", "size": int(size), "abscissa": None, "count": None,
            "found": None, "verified": None}
    sparse = delayed and (solver == "sparse" or (solver == "auto" and size > DENSE_MAX))
    ev = None
    if sparse:
        info["solver"] = "sparse"
        M = generator(A0, As, taus, N, sparse=True)
        p = min(max(3 * k, 12), size - 2)
        sigma = _shift(taus)
        while True:
            try:
                ev = _nearest(M, sigma, p)
            except (RuntimeError, spla.ArpackError, spla.ArpackNoConvergence):
                ev = None
                break
            if not verify:
                break
            a = info["abscissa"] = _abscissa(ev, k)
            Z = info["count"] = None if a is None else count_roots(A0, As, taus, a)
            if Z is None:
                ev = None
                break
            info["found"] = int(np.sum(ev.real > a))
            if info["found"] == Z:
                info["verified"] = True
                break
            # more roots right of the line than found: ask for more, unless most are missing
            # (roots spread along the imaginary axis, as with long delays: LAPACK is cheaper)
            if info["found"] > Z or 2 * info["found"] < Z or p >= min(SPARSE_MAX, size - 2):
                ev = None
                break
            p = min(2 * p, SPARSE_MAX, size - 2)
        if ev is None:
            info["solver"] = "dense (fallback)"
    if ev is None:
        ev = np.linalg.eigvals(generator(A0, As, taus, N))
        ev = ev[np.argsort(-ev.real)]
        if verify and delayed:
            a = info["abscissa"] = _abscissa(ev, k)
            info["count"] = info["found"] = None
            if a is not None:
                Z = info["count"] = count_roots(A0, As, taus, a)
                info["found"] = int(np.sum(ev.real > a))
                info["verified"] = None if Z is None else bool(Z == info["found"])
    return ev, info


def rightmost_roots(A0: np.ndarray, As: list[np.ndarray], taus: list[float], N: int = 24,
                    k: int = 12, refine: bool = True, solver: str = "auto",
                    verify: bool = True, info: dict | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` rightmost characteristic roots (sorted by decreasing real part) and their
    relative residuals: the candidates of :func:`search`, refined by Newton's method.
    ``info``, when given, receives :func:`search`'s account."""
    try:
        ev, how = search(A0, As, taus, N, k, solver=solver, verify=verify)
    except np.linalg.LinAlgError as e:     # LAPACK or ARPACK gave up (non-finite or ill-posed)
        raise SolverError(f"the delayed characteristic equation could not be solved (delays up to "
                          f"{max(taus, default=0.0):g} s, {N} nodes): {e}") from None
    if info is not None:
        info.update(how)
    ev = ev[: 3 * k]
    roots, res = [], []
    for s0 in ev:
        if refine and taus and max(taus) > 0:
            s, r = _refine(s0, A0, As, taus)
        else:
            s, r = complex(s0), 0.0
        if any(abs(s - q) <= 1e-8 * max(1.0, abs(s)) for q in roots):
            continue
        roots.append(s)
        res.append(r)
    roots, res = np.array(roots), np.array(res)
    order = np.argsort(-roots.real)
    return roots[order][:k], res[order][:k]
