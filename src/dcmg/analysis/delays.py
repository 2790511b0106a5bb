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
instead of ``n (N + 1)``. Each
approximation is then refined by Newton's method on the characteristic matrix (with the
eigenvector normalized), and the rightmost root is computed again with ``2 N`` nodes to show that
the discretization has converged.

The delay margin is the smallest common delay at which the rightmost non-conserved root reaches
the imaginary axis: a scan of delays, then bisection in the first interval where stability is
lost.
"""

from __future__ import annotations

import numpy as np

from ..case import Case, require_case
from ..errors import InputError
from ..links import CHANNELS, sources
from ..model import Model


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


def generator(A0: np.ndarray, As: list[np.ndarray], taus: list[float], N: int) -> np.ndarray:
    """The discretized infinitesimal generator of ``x' = A0 x + sum A_l x(t - tau_l)`` on
    ``N + 1`` Chebyshev nodes of ``[-max tau, 0]``. Only the states that enter delayed (the
    nonzero columns S of the ``A_l``) need a past: the unknowns are ``x(0)`` (all n states) and
    ``x_S`` at the N other nodes, size ``n + N |S|``."""
    n = A0.shape[0]
    tmax = max(taus) if taus else 0.0
    if tmax <= 0:
        return A0 + sum(As, np.zeros_like(A0))
    S = np.flatnonzero(np.any(np.abs(np.stack(As)) > 0, axis=(0, 1)))
    m = S.size
    x, D = cheb(N)
    theta = tmax * (x - 1.0) / 2.0                # theta_0 = 0, theta_N = -tmax
    Dt = (2.0 / tmax) * D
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
    U, S, Vh = np.linalg.svd(Mof(s))
    v = Vh[-1].conj()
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


def rightmost_roots(A0: np.ndarray, As: list[np.ndarray], taus: list[float], N: int = 24,
                    k: int = 12, refine: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` rightmost characteristic roots (sorted by decreasing real part) and their
    relative residuals."""
    ev = np.linalg.eigvals(generator(A0, As, taus, N))
    ev = ev[np.argsort(-ev.real)][: 3 * k]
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


def delayed_model(case: Case, delay: float | np.ndarray) -> tuple[Case, Model, np.ndarray]:
    """``case`` with every link continuous and delayed by ``delay`` [s] (a number or one per link),
    its model with the receivers' copies, and the equilibrium state (the ideal links' one, the
    copies equal to their sources)."""
    from dataclasses import replace

    from ..links import init_copies
    from ..steady import equilibrium_of, with_lambda_star

    require_case(case, "delayed_model")
    net = case.network
    d = np.broadcast_to(np.asarray(delay, float), (net.n_link,)).copy()
    if not (np.all(np.isfinite(d)) and np.all(d >= 0)):
        raise InputError(f"{case.source}: delay = {delay!r}: must be >= 0 s")
    lm = net.link_model.replace(period=np.zeros(net.n_link), jitter=np.zeros(net.n_link),
                                loss=np.zeros(net.n_link), delay=d, copies=bool(net.n_link))
    c = with_lambda_star(case.replace(network=replace(net, link_model=lm)))
    from ..events import normal_operation

    op = normal_operation(c)
    y = equilibrium_of(Model(c.network, c.controller, op))["y"]
    m = Model(c.network, c.controller, op, links=True)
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
        link = (np.arange(rx.size) // len(CHANNELS)) // 2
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


def delay_eig(case: Case, delay: float | None, N: int = 24, k: int = 12):
    """The rightmost characteristic roots of ``case`` linearized at its equilibrium with every
    link delayed by ``delay`` [s] (None: each link by its own :func:`equivalent_delays`), the
    verdict (conserved modes excluded) and the discretization's convergence: the rightmost root
    with ``N`` and ``2 N`` nodes; when they disagree, N is doubled (up to 96) until they agree.

    Returns
    -------
    DelayModes
    """
    from ..results import DelayModes

    require_case(case, "delay_eig")
    if delay is None:
        d = equivalent_delays(case)
        c, m, y = delayed_model(case, d)
        return _modes(case, m, y, float(np.max(d, initial=0.0)), N, k, DelayModes)
    if not (isinstance(delay, int | float | np.floating) and np.isfinite(delay) and delay >= 0):
        raise InputError(f"{case.source}: delay = {delay!r}: must be a number of seconds >= 0")
    if not (isinstance(N, int) and 2 <= N <= 96):
        raise InputError(f"{case.source}: N = {N!r}: the number of nodes must be an integer in "
                         "[2, 96]")
    c, m, y = delayed_model(case, delay)
    return _modes(case, m, y, float(delay), N, k, DelayModes)


def _modes(case, m, y, delay, N, k, DelayModes):
    A0, As, taus, _ = delay_system(m, y)
    while True:
        roots, res = rightmost_roots(A0, As, taus, N, k)
        roots2, _ = rightmost_roots(A0, As, taus, 2 * N, 1)
        converged = bool(abs(roots2[0] - roots[0]) <= 1e-6 * max(1.0, abs(roots[0])))
        if converged or 2 * N > 96:
            break
        N *= 2
    n_cons = len(m.invariants)
    rest = np.delete(roots, np.argsort(np.abs(roots))[:n_cons]) if n_cons else roots
    mr = float(rest.real.max())
    return DelayModes(case=case, delay=delay, roots=roots, residuals=res, max_real=mr,
                      stable=bool(mr < 0), converged=converged, N=N,
                      rightmost_2N=complex(roots2[0]))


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


def _grows(case: Case, delay: float, max_real: float) -> dict:
    """The verdict checked by simulation: a run started at the equilibrium with every link
    delayed by ``delay``, nudged by a 1 % step of the largest load's constant current for 1 s; the
    deviation of the DG currents from the equilibrium in the last quarter of the run set against
    its peak in the first second after the nudge (``grows``: larger). The run lasts 10 time
    constants of the rightmost mode (20 to 600 s)."""
    from dataclasses import replace

    from ..events import Event, Scenario
    from ..simulate import simulate

    c, m, y_eq = delayed_model(case, delay)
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
    from ..results import DelayMargin

    require_case(case, "delay_margin")
    if not (isinstance(d_max, int | float) and np.isfinite(d_max) and d_max > 0):
        raise InputError(f"{case.source}: d_max = {d_max!r}: must be a positive number of seconds")
    cache: dict[float, dict] = {}

    def verdict(d):
        r = cache[d] = delay_eig(case, d, N=N, k=6)
        return r.stable

    if not (isinstance(points, int) and 2 <= points <= 10_000):
        raise InputError(f"{case.source}: points = {points!r}: must be an integer in [2, 10000]")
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
                r = delay_eig(case, f * margin, N=N, k=6)
                chk = _grows(case, f * margin, r.max_real)
                chk.update(max_real=r.max_real, stable=r.stable,
                           agrees=bool(chk["grows"] == (not r.stable)))
                checks.append(chk)
    scan = sorted(cache.items())
    return DelayMargin(case=case, result=out, delays=np.array([d for d, _ in scan]),
                       max_real=np.array([r.max_real for _, r in scan]),
                       converged=np.array([r.converged for _, r in scan]), checks=checks)
