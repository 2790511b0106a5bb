"""Small-signal stability with communication delays, and delay margins (docs/small-signal.md,
Delays).

With transport delays on the links (continuous links with ``delay > 0``, :mod:`dcmg.links`) the
linearization at an equilibrium is a delay differential equation::

    dx/dt = A_0 x(t) + sum_l A_l x(t - d_l)

where ``A_l`` collects the Jacobian's entries on the receivers' copies carried by links with delay
``d_l`` (moved to the columns of the states they copy) and ``A_0`` the rest. Its characteristic
roots solve ``det(s I - A_0 - sum_l A_l exp(-s d_l)) = 0``: infinitely many, with finitely many in
any right half-plane. dcmg computes the rightmost ones by the spectral (infinitesimal-generator)
method of Breda, Maset and Vermiglio (SIAM J. Sci. Comput. 27, 2005): the DDE's solution operator
is discretized on ``N + 1`` Chebyshev nodes of ``[-d_max, 0]``, and the eigenvalues of that
matrix approximate the roots (spectrally accurate in N for the rightmost ones). Only the states
that enter delayed (the communicated ones) need a past, so the matrix has ``n + N |S|`` rows
instead of ``n (N + 1)``; it is sparse. Its eigenvalues come from LAPACK up to
:data:`DENSE_MAX` rows and from shift-invert Arnoldi (ARPACK) above. Each approximation is then
refined by Newton's method on the characteristic matrix (with the eigenvector normalized). That
none of the rightmost roots was missed is checked by counting the roots right of a line left of
them with the argument principle (:func:`count_roots`, independent of N and of the eigen-solver);
when no count can be made, the rightmost root is computed again with ``2 N`` nodes.

The delay margin is the smallest common delay at which the rightmost non-conserved root reaches
the imaginary axis: a scan of delays, then bisection in the first interval where stability is
lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..arguments import AnyOf, Flag, Integer, Real, Reals, checked
from ..case import Case, case_rule
from ..errors import InputError, SolverError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..links import sources
from ..model import Model
from ..threads import dense_threads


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
    S = _delayed_columns(As)
    m = S.size
    tau = np.asarray(taus)
    damp = np.exp(-a * tau)
    mu, V = np.linalg.eig(A0)
    if np.linalg.cond(V) > 1e10:
        return None
    d = a - mu.real
    if np.min(np.abs(d)) <= 1e-9 * max(1.0, float(np.max(np.abs(mu)))):
        return None
    P = V[S, :]                                              # m x n
    Q = np.stack([np.linalg.solve(V, A[:, S]) for A in As])  # L x n x m

    def reduced(w: np.ndarray):
        """X(s) = sum_l exp(-s tau_l) E_S^T (sI - A0)^-1 A_l E_S, its derivative in s, and the
        blocks G_l(s) = E_S^T (sI - A0)^-1 A_l E_S, at s = a + i w (batched)."""
        s = a + 1j * w
        r = 1.0 / (s[:, None] - mu[None, :])                 # B x n
        G = (P[None] * r[:, None, :])[:, None] @ Q[None]     # B x L x m x m
        dG = -((P[None] * (r * r)[:, None, :])[:, None] @ Q[None])
        e = np.exp(-s[:, None] * tau[None, :])               # B x L
        X = np.einsum("bl,blij->bij", e, G)
        dX = np.einsum("bl,blij->bij", e, dG - tau[None, :, None, None] * G)
        return X, dX, G

    def gain(w: np.ndarray) -> np.ndarray:
        out = np.zeros(w.size)
        for k in range(0, w.size, 512):
            _, _, G = reduced(w[k:k + 512])
            sv = np.linalg.norm(G, 2, axis=(2, 3))           # B x L
            out[k:k + 512] = sv @ damp
        return out

    nA0 = float(np.linalg.norm(A0, 2))
    cA = float(sum(np.linalg.norm(A[:, S], 2) * e for A, e in zip(As, damp, strict=True)))
    w_tail = nA0 + 2.0 * cA
    w_lo = 1e-3 * min(1.0 / tau.max(), 1.0)
    grid = np.geomspace(w_lo, max(w_tail, 2 * w_lo), 1 + int(40 * np.log10(max(w_tail, 2 * w_lo)
                                                                                / w_lo)))
    grid = np.unique(np.concatenate([[0.0], grid, np.abs(mu.imag[np.abs(mu.imag) < w_tail])]))
    over = np.flatnonzero(gain(grid) >= 0.5)
    Omega = float(grid[min(over[-1] + 1, grid.size - 1)]) if over.size else 0.0

    def phase(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """arg f(a + i w) modulo 2 pi and its derivative in w."""
        if w.size > 512:
            parts = [phase(w[k:k + 512]) for k in range(0, w.size, 512)]
            return np.concatenate([q[0] for q in parts]), np.concatenate([q[1] for q in parts])
        X, dX, _ = reduced(w)
        R = np.eye(m) - X
        sign, _ = np.linalg.slogdet(R)
        dlog = -np.trace(np.linalg.solve(R, dX), axis1=1, axis2=2)     # g'/g
        # det(sI - A0) = prod(s - mu): its continuous argument and derivative in closed form
        dd = (w[:, None] - mu.imag[None, :])
        psi = np.sum(np.arctan(dd / d[None, :]) + np.where(d < 0, -np.pi, 0.0)[None, :], axis=1)
        dpsi = np.sum(d[None, :] / (d[None, :] ** 2 + dd ** 2), axis=1)
        return psi + np.angle(sign), dpsi + dlog.real

    tracked = 0.0
    if Omega > 0:
        h0 = min(np.pi / (8 * tau.max()), Omega / 32)
        n0 = int(np.ceil(Omega / h0)) + 1
        if n0 > max_samples:
            return None
        w = np.linspace(0.0, Omega, n0)
        p, dp = phase(w)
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
            pm, dpm = phase(wm)
            used += wm.size
            order = np.argsort(np.concatenate([w, wm]), kind="stable")
            w = np.concatenate([w, wm])[order]
            p = np.concatenate([p, pm])[order]
            dp = np.concatenate([dp, dpm])[order]
        tracked = float(np.sum(np.angle(np.exp(1j * np.diff(p)))))
    # the reduced evaluation against the full determinant at both ends
    for w_end in (0.0, Omega):
        s_end = a + 1j * w_end
        full = np.linalg.slogdet(s_end * np.eye(n) - A0 - sum(
            A * np.exp(-s_end * t) for A, t in zip(As, taus, strict=True)))[0]
        if abs(np.angle(full * np.exp(-1j * phase(np.array([w_end]))[0][0]))) > 1e-6:
            return None
    # past Omega the phase of det(sI - A0) goes to i inf in closed form, and the small factor's
    # eigenvalues stay in the right half-plane: its phase there is the sum of their arguments
    tail_A = float(np.sum(np.where(d > 0, np.pi / 2, -1.5 * np.pi)
                          - (np.arctan((Omega - mu.imag) / d) + np.where(d < 0, -np.pi, 0.0))))
    X, _, _ = reduced(np.array([Omega]))
    arg_small = float(np.sum(np.angle(np.linalg.eigvals(np.eye(m) - X[0]))))
    Z = n / 2 - (tracked + tail_A - arg_small) / np.pi
    if not np.isfinite(Z) or abs(Z - round(Z)) > 0.05:
        return None
    return int(round(Z))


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


def _with_delays(case: Case, delay: float | np.ndarray) -> Case:
    """``case`` with every link continuous and delayed by ``delay`` [s], and lambda*."""
    from dataclasses import replace

    from ..steady import with_lambda_star

    net = case.network
    d = np.broadcast_to(np.asarray(delay, float), (net.n_link,)).copy()
    if not (np.all(np.isfinite(d)) and np.all(d >= 0)):
        raise InputError(f"{case.source}: delay = {delay!r}: must be >= 0 s")
    lm = net.link_model.replace(period=np.zeros(net.n_link), jitter=np.zeros(net.n_link),
                                loss=np.zeros(net.n_link), delay=d, copies=bool(net.n_link))
    return with_lambda_star(case.replace(network=replace(net, link_model=lm)))


def _ideal_equilibrium(c: Case) -> np.ndarray:
    """The equilibrium of ``c`` in normal operation with ideal links (the same for any delay)."""
    from ..events import normal_operation
    from ..steady import equilibrium_of

    return equilibrium_of(Model(c.network, c.controller, normal_operation(c)))["y"]


@checked(case=case_rule(), delay=AnyOf(Real(0.0, 1e4, unit="s"), Reals(0.0, 1e4, unit="s")),
         y_ideal=Reals(max_len=10**8, none=True))
def delayed_model(case: Case, delay: float | np.ndarray, y_ideal: np.ndarray | None = None
                  ) -> tuple[Case, Model, np.ndarray]:
    """``case`` with every link continuous and delayed by ``delay`` [s] (a number or one per link),
    its model with the receivers' copies, and the equilibrium state (the ideal links' one, the
    copies equal to their sources; ``y_ideal``, when given, is that equilibrium without the
    copies, not solved again)."""
    from ..events import normal_operation
    from ..links import init_copies

    c = _with_delays(case, delay)
    y = _ideal_equilibrium(c) if y_ideal is None else y_ideal
    m = Model(c.network, c.controller, normal_operation(c), links=True)
    return c, m, init_copies(y, m.layout, c.network)


def delay_system(model: Model, y: np.ndarray) -> tuple[np.ndarray, list, list, np.ndarray]:
    """``(A0, [A_l], [d_l], keep)`` of the linearization at ``y`` (held states removed; copies
    folded onto their sources, one matrix per distinct delay)."""
    lay, net, op = model.layout, model.net, model.op
    J = model.jac(0.0, y).toarray()
    keep = ~model.held
    pos = np.full(lay.n, -1)
    pos[keep] = np.arange(int(keep.sum()))
    A0 = J[np.ix_(keep, keep)]
    As: dict[float, np.ndarray] = {}
    if lay.n_rx:
        src = sources(lay, net).ravel()
        rx = np.arange(lay.slice("rx").start, lay.slice("rx").stop)
        link = (np.arange(rx.size) // len(lay.channels)) // 2
        for k in np.flatnonzero(np.any(J[:, rx] != 0, axis=0)):
            d = float(op.link_delay[link[k]])
            col = J[keep, rx[k]]
            if pos[src[k]] < 0:
                continue
            A = As.setdefault(d, np.zeros_like(A0))
            A[:, pos[src[k]]] += col
    taus = sorted(As)
    return A0, [As[t] for t in taus], taus, keep


def equivalent_delays(case: Case) -> np.ndarray:
    """Each link's delay for the small-signal analysis of the case's own links: its transport
    delay plus half its sampling period (the average age of a zero-order-held sample; an
    approximation of the sampled-data loop, good while the period is short against the closed
    loop's time constants)."""
    lm = case.network.link_model
    return lm.delay + 0.5 * lm.period


#: a common link delay is 0 or in [DELAY_MIN, DELAY_MAX] s: the links' own bound above, the
#: time-constant floor below (the generator's entries scale as 1 / delay)
DELAY_MIN, DELAY_MAX = 1e-9, 1e4


def _check_delay(case: Case, delay, name: str, zero_ok: bool) -> None:
    if not (isinstance(delay, int | float | np.floating) and not isinstance(delay, bool)
            and np.isfinite(delay) and ((zero_ok and delay == 0)
                                        or DELAY_MIN <= delay <= DELAY_MAX)):
        raise InputError(f"{case.source}: {name} = {delay!r}: must be "
                         + ("0 or " if zero_ok else "") + f"in [{DELAY_MIN:g}, {DELAY_MAX:g}] s")


@checked(case=case_rule(), delay=Real(0.0, DELAY_MAX, none=True, unit="s"),
         N=Integer(2, 96), k=Integer(1, 1000))
@dense_threads
def delay_eig(case: Case, delay: float | None, N: int = 24, k: int = 12):
    """The rightmost characteristic roots of ``case`` linearized at its equilibrium with every
    link delayed by ``delay`` [s] (None: each link by its own :func:`equivalent_delays`), the
    verdict (conserved modes excluded) and whether the roots are trusted: the argument principle
    counts as many roots right of a line left of them as were found (:func:`count_roots`), or,
    when no count can be made, the rightmost root with ``N`` and ``2 N`` nodes agrees; otherwise
    N is doubled (up to 96).

    Returns
    -------
    DelayModes
    """
    if delay is not None:
        _check_delay(case, delay, "delay", zero_ok=True)
    if not (isinstance(N, int) and 2 <= N <= 96):
        raise InputError(f"{case.source}: N = {N!r}: the number of nodes must be an integer in "
                         "[2, 96]")
    return _delay_eig(case, delay, N, k)


def _delay_eig(case: Case, delay: float | None, N: int, k: int,
               y_ideal: np.ndarray | None = None):

    if delay is None:
        d = equivalent_delays(case)
        c, m, y = delayed_model(case, d, y_ideal)
        return _modes(case, m, y, float(np.max(d, initial=0.0)), N, k, DelayModes)
    c, m, y = delayed_model(case, delay, y_ideal)
    return _modes(case, m, y, float(delay), N, k, DelayModes)


def _modes(case, m, y, delay, N, k, DelayModes):
    A0, As, taus, _ = delay_system(m, y)
    delayed = bool(taus) and max(taus) > 0
    while True:
        info: dict = {}
        roots, res = rightmost_roots(A0, As, taus, N, k, info=info)
        roots2 = None
        if not delayed:                    # the ordinary eigenproblem: nothing to converge
            converged = True
        elif info["verified"] is not None:  # the argument principle counted the roots
            converged = info["verified"]
        else:                              # no count: the rightmost root again with 2N nodes
            roots2, _ = rightmost_roots(A0, As, taus, 2 * N, 1, solver="dense", verify=False)
            converged = bool(abs(roots2[0] - roots[0]) <= 1e-6 * max(1.0, abs(roots[0])))
        if converged or 2 * N > 96:
            break
        N *= 2
    n_cons = len(m.invariants)
    rest = np.delete(roots, np.argsort(np.abs(roots))[:n_cons]) if n_cons else roots
    mr = float(rest.real.max())
    check = {key: info.get(key) for key in ("solver", "size", "abscissa", "count", "found")}
    return DelayModes(case=case, delay=delay, roots=roots, residuals=res, max_real=mr,
                      stable=bool(mr < 0), converged=converged, N=N,
                      rightmost_2N=None if roots2 is None else complex(roots2[0]),
                      verified=info.get("verified"), check=check)


def margin_of(verdict, d_hi: float, grid: np.ndarray | None = None, tol: float = 1e-3
              ) -> tuple[float | None, int]:
    """The smallest delay in ``(0, d_hi]`` at which ``verdict(d)`` (True: stable) turns False: a
    scan of ``grid`` (default 24 log-spaced points), then bisection to a relative ``tol``; None
    when stable on the whole grid. Returns ``(margin, evaluations)``."""
    grid = np.geomspace(d_hi * 1e-3, d_hi, 24) if grid is None else np.asarray(grid, float)
    n = 0
    prev = 0.0
    for d in grid:
        n += 1
        if not verdict(float(d)):
            lo, hi = prev, float(d)
            while hi - lo > tol * hi:
                mid = 0.5 * (lo + hi)
                n += 1
                if verdict(mid):
                    lo = mid
                else:
                    hi = mid
            return 0.5 * (lo + hi), n
        prev = float(d)
    return None, n


def _grows(case: Case, delay: float, max_real: float, y_ideal: np.ndarray | None = None) -> dict:
    """The verdict checked by simulation: a run started at the equilibrium with every link
    delayed by ``delay``, nudged by a 1 % step of the largest load's constant current for 1 s; the
    deviation of the DG currents from the equilibrium in the last quarter of the run set against
    its peak in the first second after the nudge (``grows``: larger). The run lasts 10 time
    constants of the rightmost mode (20 to 600 s)."""
    from dataclasses import replace

    from ..events import Event, Scenario
    from ..simulate import simulate

    c, m, y_eq = delayed_model(case, delay, y_ideal)
    net = c.network
    k = int(np.argmax(net.I_load)) if net.n_load else 0
    T = float(np.clip(10.0 / abs(max_real) if max_real else 600.0, 20.0, 600.0))
    ev = (Event(1.0, "scale", "load", k, "I_cte", 1.01, "nudge"),
          Event(2.0, "scale", "load", k, "I_cte", 1.0 / 1.01, "nudge back"))
    run = simulate(replace(c, scenario=Scenario(t_end=T, events=ev, start="equilibrium")),
                   t_eval=np.linspace(0.0, T, 2001))
    lay = run.layout
    dev = np.max(np.abs(run.y[:, lay.I_G] - y_eq[lay.I_G]), axis=1)
    early = float(np.max(dev[(run.t >= 1.0) & (run.t <= 3.0)]))
    late = float(np.max(dev[run.t >= 0.75 * T]))
    return {"delay": float(delay), "t_end": T, "early": early, "late": late,
            "grows": bool(late > early)}


@checked(case=case_rule(), d_max=Real(DELAY_MIN, DELAY_MAX, unit="s"),
         tol=Real(1e-12, 0.5), N=Integer(2, 96), simulate=Flag(), points=Integer(2, 10_000))
@dense_threads
def delay_margin(case: Case, d_max: float = 10.0, tol: float = 1e-3, N: int = 24,
                 simulate: bool = True, points: int = 24):
    """The common link delay at which ``case`` loses small-signal stability (every link delayed
    alike), by :func:`margin_of` on :func:`delay_eig` (``points`` log-spaced delays from
    ``d_max / 1000`` to ``d_max``, then bisection), with the rightmost root just past it (its
    frequency is the instability's) and, with ``simulate``, the verdict checked by nudged
    simulations at 0.9 and 1.1 times the margin (:func:`_grows`).

    Returns
    -------
    DelayMargin
    """

    _check_delay(case, d_max, "d_max", zero_ok=False)
    if not (isinstance(points, int) and 2 <= points <= 10_000):
        raise InputError(f"{case.source}: points = {points!r}: must be an integer in [2, 10000]")
    if not (isinstance(N, int) and 2 <= N <= 96):
        raise InputError(f"{case.source}: N = {N!r}: the number of nodes must be an integer in "
                         "[2, 96]")
    cache: dict[float, dict] = {}
    y_ideal = _ideal_equilibrium(_with_delays(case, 0.0))      # the same at every delay

    def verdict(d):
        r = cache[d] = _delay_eig(case, d, N, 6, y_ideal)
        return r.stable

    grid = np.geomspace(float(d_max) * 1e-3, float(d_max), points)
    margin, n = margin_of(verdict, float(d_max), grid=grid, tol=tol)
    out = {"margin_s": margin, "evaluations": n, "d_max": float(d_max), "tol": tol}
    checks = []
    if margin is not None:
        past = min((d for d in cache if d > margin and not cache[d].stable), default=None)
        if past is not None:
            r0 = cache[past].roots[0]
            out.update(root_past=complex(r0), frequency_hz=float(abs(r0.imag) / (2 * np.pi)),
                       converged=bool(cache[past].converged))
        if simulate:
            for f in (0.9, 1.1):
                r = _delay_eig(case, f * margin, N, 6, y_ideal)
                chk = _grows(case, f * margin, r.max_real, y_ideal)
                chk.update(max_real=r.max_real, stable=r.stable,
                           agrees=bool(chk["grows"] == (not r.stable)))
                checks.append(chk)
    scan = sorted(cache.items())
    return DelayMargin(case=case, result=out, delays=np.array([d for d, _ in scan]),
                       max_real=np.array([r.max_real for _, r in scan]),
                       converged=np.array([r.converged for _, r in scan]), checks=checks)


@dataclass(eq=False)
class DelayModes:
    """Result of :func:`dcmg.delay_eig`: the rightmost characteristic roots of the linearization
    with every link delayed by ``delay`` [s] (refined, with their relative residuals), the
    verdict without the conserved modes, and whether they are trusted (``converged``): the
    argument principle counted as many roots right of a line left of them as the discretization
    found (``verified``; ``check`` has the line ``abscissa``, the ``count``, the ``found`` and the
    eigen-``solver``), or, when no count could be made, the rightmost root with ``2 N`` nodes
    (``rightmost_2N``) agrees to 1e-6."""

    case: Case
    delay: float
    roots: np.ndarray
    residuals: np.ndarray
    max_real: float
    stable: bool
    converged: bool
    N: int
    rightmost_2N: complex | None
    verified: bool | None = None
    check: dict = field(default_factory=dict)

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"re": self.roots.real, "im": self.roots.imag,
                             "freq_hz": np.abs(self.roots.imag) / (2 * np.pi),
                             "residual": self.residuals})

    def to_dict(self) -> dict:
        return {"case": self.case.name, "scheme": self.case.variant, "delay_s": self.delay,
                "stable": self.stable, "max_real": self.max_real, "converged": self.converged,
                "N": self.N, "verified": self.verified, "check": dict(self.check),
                "rightmost_2N": (None if self.rightmost_2N is None else
                                 [self.rightmost_2N.real, self.rightmost_2N.imag]),
                "roots": [[float(z.real), float(z.imag)] for z in self.roots],
                "residuals": self.residuals.tolist()}

    def save(self, out: str | Path) -> list[Path]:
        """``delay_modes.csv``, ``delay_modes.json`` and ``delay_modes.png``."""
        return save(out, lambda d: [write_frame(self.to_frame(), d / "delay_modes.csv"),
                                    write_text(d / "delay_modes.json", to_json(self.to_dict())),
                                    *save_figures(self.plot(), d / "delay_modes.png",
                                                  d / "delay_modes.pdf")])

    def plot(self):
        """The roots in the complex plane."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
        ax.plot(self.roots.real, self.roots.imag, "x")
        ax.axvline(0.0, color="k", lw=0.7)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.grid(alpha=0.3)
        ax.set_title(f"Rightmost roots, link delay {self.delay:g} s: {self.case.label}",
                     fontsize=9)
        return fig


@dataclass(eq=False)
class DelayMargin:
    """Result of :func:`dcmg.delay_margin`: ``result`` (``margin_s`` or None, the rightmost root
    just past it and its frequency), the scanned delays with the rightmost non-conserved real part
    at each and whether the spectral discretization converged there, and the simulation checks
    at 0.9 and 1.1 times the margin."""

    case: Case
    result: dict
    delays: np.ndarray
    max_real: np.ndarray
    converged: np.ndarray
    checks: list

    @property
    def margin_s(self) -> float | None:
        return self.result["margin_s"]

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"delay_s": self.delays, "max_real": self.max_real,
                             "stable": self.max_real < 0, "converged": self.converged}
                            ).set_index("delay_s")

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, complex | np.complexfloating):
                return [float(v.real), float(v.imag)]
            if isinstance(v, float | np.floating):
                return float(v) if np.isfinite(v) else None
            return v.item() if isinstance(v, np.generic) else v

        return {"case": self.case.name, "scheme": self.case.variant,
                **{k: clean(v) for k, v in self.result.items()},
                "scan": [{"delay_s": float(d), "max_real": float(r), "converged": bool(c)}
                         for d, r, c in zip(self.delays, self.max_real, self.converged,
                                            strict=True)],
                "simulation_checks": [{k: clean(v) for k, v in c.items()} for c in self.checks]}

    def save(self, out: str | Path) -> list[Path]:
        """``delay_margin.csv``, ``delay_margin.json`` and ``delay_margin.png``."""
        return save(out, lambda d: [write_frame(self.to_frame(), d / "delay_margin.csv"),
                                    write_text(d / "delay_margin.json", to_json(self.to_dict())),
                                    *save_figures(self.plot(), d / "delay_margin.png",
                                                  d / "delay_margin.pdf")])

    def plot(self):
        """The rightmost non-conserved real part against the common link delay."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7.0, 3.4), layout="constrained")
        ax.semilogx(self.delays, self.max_real, "o-", ms=3, lw=1.1)
        ax.axhline(0.0, color="k", lw=0.7)
        if self.margin_s is not None:
            ax.axvline(self.margin_s, color="tab:red", ls="--", lw=0.9)
            ax.annotate(f"delay margin {self.margin_s:.4g} s", (self.margin_s, 0.0),
                        xytext=(4, 6), textcoords="offset points", color="tab:red", fontsize=8)
        ax.set_xlabel("delay of every link [s]")
        ax.set_ylabel("rightmost root, Re [1/s]")
        ax.grid(alpha=0.3, which="both")
        ax.set_title(f"Delay margin: {self.case.label}", fontsize=10)
        return fig
