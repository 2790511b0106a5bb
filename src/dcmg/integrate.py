"""Stiff integrator: the L-stable Rosenbrock method Rodas3 with the model's analytic Jacobian.

Why a Rosenbrock method, written here: the grids couple lightly damped LC modes (kHz on feeders) with
controller modes of seconds and a leakage mode of 1e5 s. The integrator must be L-stable (strong
damping of the unresolved stiff modes; BDF of order > 2, scipy's default stiff choice, is not even
A-stable, so it cuts its order or its step on oscillatory modes) and should exploit the exact
Jacobian we have. A Rosenbrock method does exactly that: each step is linearly implicit, needs no
Newton iteration (no convergence failures when a tanh saturates) and costs one Jacobian, one LU and
three right-hand sides. scipy ships no Rosenbrock method and runs its step loop in Python (about
0.1-0.3 ms per step); here the loop is compiled with numba for grids small enough for dense linear
algebra (up to 200 states, the measured crossover), and runs in Python around a sparse LU (SuperLU,
minimum-degree ordering) for large grids, where the factorization dominates anyway.

Method: Rodas3 (Sandu et al., Atmos. Environ. 31, 1997), 4 stages, order 3 with an embedded order-2
solution, stiffly accurate, L-stable, gamma = 1/2. In standard form::

    alpha = [[0,0,0,0], [0,0,0,0], [1,0,0,0], [3/4,-1/4,1/2,0]]
    Gamma = [[1/2,0,0,0], [1,1/2,0,0], [-1/4,-1/4,1/2,0], [1/12,1/12,-2/3,1/2]]
    b = [5/6,-1/6,-1/6,1/2],  b_hat = [3/4,-1/4,1/2,0]

It is used in the transformed form of Hairer & Wanner (II, sec. IV.7), computed from these tables
in :func:`rodas3_tableau` (``a = alpha Gamma^-1``, ``C = diag(1/gamma) - Gamma^-1``,
``m = b Gamma^-1``). Output at arbitrary times is by cubic Hermite interpolation on each accepted
step (third order, like the method). Step-size control: ``h_new = h * clip(0.9 err^(-1/3), 0.2, 5)``
with the weighted RMS norm ``err = rms(e / (atol + rtol max(|y|, |y_new|)))``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import kernels as K

GAMMA = 0.5


def rodas3_tableau() -> dict[str, np.ndarray]:
    """Rodas3 coefficients, standard form and the transformed (implementation) form."""
    alpha = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [0.75, -0.25, 0.5, 0]], float)
    Gam = np.array([[0.5, 0, 0, 0], [1, 0.5, 0, 0], [-0.25, -0.25, 0.5, 0],
                    [1 / 12, 1 / 12, -2 / 3, 0.5]], float)
    b = np.array([5 / 6, -1 / 6, -1 / 6, 0.5])
    bh = np.array([0.75, -0.25, 0.5, 0.0])
    Gi = np.linalg.inv(Gam)
    return {"alpha": alpha, "Gamma": Gam, "b": b, "b_hat": bh,
            "a": alpha @ Gi, "C": np.diag(1 / np.diag(Gam)) - Gi, "m": b @ Gi, "m_hat": bh @ Gi}


_T = rodas3_tableau()
# the transformed tableau is sparse and exact in binary: a31 = a41 = 2, a43 = 1, c21 = 4,
# c31 = c41 = 1, c32 = c42 = -1, c43 = -8/3, m = (2, 0, 1, 1), m_hat = (2, 0, 1, 0)
A31, A41, A43 = _T["a"][2, 0], _T["a"][3, 0], _T["a"][3, 2]
C21, C31, C32 = _T["C"][1, 0], _T["C"][2, 0], _T["C"][2, 1]
C41, C42, C43 = _T["C"][3, 0], _T["C"][3, 1], _T["C"][3, 2]
assert np.allclose(_T["a"][1], 0) and np.allclose(_T["a"][3, 1], 0)
assert np.allclose(_T["m"], [A41, 0, A43, 1]) and np.allclose(_T["m_hat"], [A41, 0, A43, 0])

STATUS = {0: "reached the end of the window", -1: "too many steps",
          -2: "step size became too small", -3: "non-finite state"}


@dataclass
class Options:
    """Integrator options.

    Parameters
    ----------
    rtol, atol : float
        Relative and absolute tolerances (``atol`` may be per state).
    h_max : float
        Largest step [s] (``inf``: none).
    max_steps : int
        Step limit per event window.
    dense_max : int
        Largest system integrated with the compiled dense loop; above it the sparse loop is used.
    """

    rtol: float = 1e-6
    atol: float | np.ndarray = 1e-8
    h_max: float = np.inf
    max_steps: int = 1_000_000
    dense_max: int = 200


@nb.njit(cache=True, nogil=True)
def lu_factor(M):
    """In-place LU factorization with partial pivoting (Doolittle); returns ``(LU, piv)``.

    numba exposes no LU factorization (only ``solve``/``inv``), and LAPACK through ctypes pointers
    would disable numba's compile cache; this is the textbook algorithm (Golub & Van Loan 3.4.1).
    """
    n = M.shape[0]
    piv = np.arange(n)
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > big:
                big = abs(M[i, k])
                p = i
        if p != k:
            for j in range(n):
                tmp = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = tmp
            tmp2 = piv[k]
            piv[k] = piv[p]
            piv[p] = tmp2
        d = M[k, k]
        if d == 0.0:
            continue
        for i in range(k + 1, n):
            l = M[i, k] / d
            if l != 0.0:
                M[i, k] = l
                for j in range(k + 1, n):
                    M[i, j] -= l * M[k, j]
    return M, piv


@nb.njit(cache=True, nogil=True)
def lu_solve(LU, piv, b):
    """Solve ``M x = b`` from :func:`lu_factor` (``piv`` is the row permutation)."""
    n = b.size
    x = np.empty(n)
    for i in range(n):
        s = b[piv[i]]
        for j in range(i):
            s -= LU[i, j] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * x[j]
        x[i] = s / LU[i, i]
    return x


@nb.njit(cache=True, nogil=True)
def _wrms(e, y, ynew, rtol, atol):
    s = 0.0
    n = e.size
    for i in range(n):
        sc = atol[i] + rtol * max(abs(y[i]), abs(ynew[i]))
        s += (e[i] / sc) ** 2
    return np.sqrt(s / n)


@nb.njit(cache=True, nogil=True)
def _hermite(y0, f0, y1, f1, h, th):
    t2 = th * th
    t3 = t2 * th
    # increment form: exact for states that do not move (held units)
    return y0 + (3 * t2 - 2 * t3) * (y1 - y0) + h * ((t3 - 2 * t2 + th) * f0 + (t3 - t2) * f1)


@nb.njit(cache=True, nogil=True)
def _initial_step(y, f0, t_span, rtol, atol, h_max, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci,
                  Cf, Dptr, Di, Dc):
    """Hairer-Wanner starting step for a method of order 3."""
    n = y.size
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol[i] + rtol * abs(y[i])
        d0 += (y[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, t_span)
    f1 = K.rhs(y + h0 * f0, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
    d2 = 0.0
    for i in range(n):
        sc = atol[i] + rtol * abs(y[i])
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = np.sqrt(d2 / n) / h0
    m = max(d1, d2)
    h1 = max(1e-6, h0 * 1e-3) if m <= 1e-15 else (0.01 / m) ** (1.0 / 4.0)
    return min(100 * h0, h1, h_max, t_span)


@nb.njit(cache=True, nogil=True)
def _step_factor(err):
    if not np.isfinite(err):
        return 0.2
    if err == 0.0:
        return 5.0
    return min(5.0, max(0.2, 0.9 * err ** (-1.0 / 3.0)))


@nb.njit(cache=True, nogil=True)
def apply_packets(y, buf, ev_t, ev_op, ke, t):
    """Apply the packet events (:class:`dcmg.links.Schedule`) due at time ``t`` from index ``ke``
    on; returns the index of the next one. Rows of ``ev_op``: kind, a, b, c, d. Kinds: 0 copy
    ``y[b] = y[a]`` (stamp ``buf[c]``), 1 capture ``buf[b] = y[a]`` (its time into ``buf[c]``),
    2 delivery ``y[b] = buf[a]`` unless its capture time ``buf[d]`` is older than the copy's
    stamp ``buf[c]``."""
    tol = 1e-12 * max(1.0, abs(t))
    while ke < ev_t.size and ev_t[ke] <= t + tol:
        kind, a, b, c = ev_op[0, ke], ev_op[1, ke], ev_op[2, ke], ev_op[3, ke]
        if kind == 0:
            y[b] = y[a]
            buf[c] = ev_t[ke]
        elif kind == 1:
            buf[b] = y[a]
            buf[c] = ev_t[ke]
        elif buf[ev_op[4, ke]] >= buf[c]:
            y[b] = buf[a]
            buf[c] = buf[ev_op[4, ke]]
        ke += 1
    return ke


@nb.njit(cache=True, nogil=True)
def rodas3_dense(y0, t0, t1, t_out, rtol, atol, h_max, max_steps, ev_t, ev_op, buf,
                 Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc, J0, Jind, Jptr,
                 nlpos):
    """Integrate one window with the compiled dense loop.

    Returns ``(y_end, Y_out, stats, status, t_reached)``; ``Y_out[k]`` is the state at
    ``t_out[k]`` (all in ``[t0, t1]``), ``stats = [accepted, rejected, rhs_evals, jac_evals,
    lu_decompositions]`` and ``t_reached`` the time of ``y_end`` (``t1`` unless ``status != 0``).
    ``ev_t``, ``ev_op``: the window's packet events (:func:`apply_packets`; steps end on them, and
    an output time at a packet time gets the state just after it, as at a scenario event);
    ``buf``: the packets in flight (updated in place).
    """
    n = y0.size
    Y = np.empty((t_out.size, n))
    stats = np.zeros(5, np.int64)
    y = y0.copy()
    t = t0
    k = 0
    ke = apply_packets(y, buf, ev_t, ev_op, 0, t)
    while k < t_out.size and t_out[k] <= t0:
        Y[k] = y
        k += 1
    if t1 <= t0:
        return y, Y, stats, 0, t
    f0 = K.rhs(y, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
    h = _initial_step(y, f0, t1 - t0, rtol, atol, h_max, Aptr, Aind, Adat, c, P, S, off, Qi, Qf,
                      Ci, Cf, Dptr, Di, Dc)
    stats[2] += 3
    need_jac = True
    Jd = np.empty((n, n))
    last_rejected = False
    status = 0
    while t < t1:
        if stats[0] + stats[1] >= max_steps:
            status = -1
            break
        t_stop = min(t1, ev_t[ke]) if ke < ev_t.size else t1
        h_free = h
        clamped = t + 1.05 * h >= t_stop
        if clamped:
            h = t_stop - t
        if h <= 1e-14 * max(1.0, abs(t)):
            if t_stop < t1:               # a packet due (almost) now: take it and go on
                ke = apply_packets(y, buf, ev_t, ev_op, ke, t_stop)
                f0 = K.rhs(y, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
                stats[2] += 1
                h = h_free
                continue
            status = -2
            break
        if need_jac:
            Jd = K.csc_to_dense(K.jac_data(y, J0, nlpos, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc),
                                Jind, Jptr, n)
            stats[3] += 1
            need_jac = False
        W = -Jd
        d = 1.0 / (GAMMA * h)
        for i in range(n):
            W[i, i] += d
        LU, piv = lu_factor(W)
        stats[4] += 1
        u1 = lu_solve(LU, piv, f0)
        u2 = lu_solve(LU, piv, f0 + (C21 / h) * u1)
        y3 = y + A31 * u1
        u3 = lu_solve(LU, piv, K.rhs(y3, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
                      + (C31 * u1 + C32 * u2) / h)
        y4 = y + A41 * u1 + A43 * u3
        u4 = lu_solve(LU, piv, K.rhs(y4, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
                      + (C41 * u1 + C42 * u2 + C43 * u3) / h)
        stats[2] += 2
        ynew = y4 + u4
        err = _wrms(u4, y, ynew, rtol, atol)
        fac = _step_factor(err)
        if err <= 1.0:
            f1 = K.rhs(ynew, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
            stats[2] += 1
            if not np.all(np.isfinite(f1)):
                status = -3
                break
            tn = t + h
            pk = clamped and t_stop < t1        # an output at a packet time: after it
            while k < t_out.size and (t_out[k] < tn or (t_out[k] == tn and not pk)):
                Y[k] = _hermite(y, f0, ynew, f1, h, (t_out[k] - t) / h)
                k += 1
            t = tn
            y = ynew
            f0 = f1
            stats[0] += 1
            need_jac = True
            h = h * (min(1.0, fac) if last_rejected else fac)
            last_rejected = False
            if clamped and t_stop < t1:   # packets arrive: the held copies jump
                ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
                f0 = K.rhs(y, Aptr, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc)
                stats[2] += 1
                h = max(h, h_free)        # the step was cut short by the event, not the error
        else:
            stats[1] += 1
            h = h * fac
            last_rejected = True
        h = min(h, h_max)
    if status == 0 and ke < ev_t.size:      # packets at the window's end (the run's last time)
        ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
        j = k - 1
        while j >= 0 and t_out[j] >= t - 1e-12 * max(1.0, abs(t)):
            Y[j] = y
            j -= 1
    while k < t_out.size:
        Y[k] = y
        k += 1
    return y, Y, stats, status, t


def _hermite_rows(y0, f0, y1, f1, h, th):
    th = th[:, None]
    t2, t3 = th * th, th * th * th
    return y0 + (3 * t2 - 2 * t3) * (y1 - y0) + h * ((t3 - 2 * t2 + th) * f0 + (t3 - t2) * f1)


def warmup(model, opts: Options) -> float:
    """Compile (or load from numba's on-disk cache) the kernels ``model`` will use; seconds spent."""
    import time

    t0 = time.perf_counter()
    n = model.layout.n
    y = np.zeros(n)
    atol = np.ones(n)
    a = model.kernel_args
    if n <= opts.dense_max:
        rodas3_dense(y, 0.0, 0.0, np.zeros(0), 1.0, atol, 1.0, 1, *NO_PACKETS(), *a)
    else:
        f = K.rhs(y, *model.rhs_args)
        K.jac_data(y, *model.jac_args)
        _initial_step(y, f, 1.0, 1.0, atol, 1.0, *model.rhs_args)
        _wrms(y, y, y, 1.0, atol)
    return time.perf_counter() - t0


class WindowResult(NamedTuple):
    """One window's integration: the end state, the states at the output times, the counters
    ``[accepted, rejected, rhs_evals, jac_evals, lu_decompositions]``, the status (0 = the end
    was reached, see :data:`STATUS`) and the time reached."""

    y: np.ndarray
    Y: np.ndarray
    stats: np.ndarray
    status: int
    t: float


def NO_PACKETS() -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: N802
    """Empty packet-event arrays (a window without sampled links)."""
    return np.zeros(0), np.zeros((5, 0), np.int64), np.zeros(0)


def integrate_window(model, y0: np.ndarray, t0: float, t1: float, t_out: np.ndarray,
                     opts: Options, packets: tuple | None = None,
                     history: History | None = None) -> WindowResult:
    """Integrate ``model`` from ``(t0, y0)`` to ``t1``; states at the sorted times ``t_out``.
    ``packets``: ``(ev_t, ev_op, buf)`` of the window (:mod:`dcmg.links`; ``buf`` is updated in
    place), default none; ``history``: the past of the states links carry, for a run with
    continuous delayed links (then every window is integrated by :func:`rodas3_sparse`, which
    grows it)."""
    n = model.layout.n
    ev = NO_PACKETS() if packets is None else packets
    if history is not None or n > opts.dense_max:
        y, Y, st, status, t = rodas3_sparse(model, np.asarray(y0, float), float(t0), float(t1),
                                            np.asarray(t_out, float), opts, ev, history)
        return WindowResult(y, Y, st, int(status), float(t))
    atol = np.broadcast_to(np.asarray(opts.atol, float), (n,)).copy()
    y, Y, st, status, t = rodas3_dense(np.asarray(y0, float), float(t0), float(t1),
                                       np.asarray(t_out, float), float(opts.rtol), atol,
                                       float(opts.h_max), int(opts.max_steps), *ev,
                                       *model.kernel_args)
    return WindowResult(y, Y, st, int(status), float(t))


# --- transport delays: the method of steps with the integrator's dense output ------------------


class History:
    """The past of the states that delayed links carry: the accepted steps' times, values and
    derivatives (cubic Hermite between them, the initial value before the first; an event leaves
    two points at its time, before and after), growing as the run goes (amortized doubling)."""

    def __init__(self, cols: np.ndarray, t0: float, y0: np.ndarray, f0: np.ndarray):
        self.cols = np.asarray(cols, np.int64)
        m = self.cols.size
        self.t = np.empty(64)
        self.y = np.empty((64, m))
        self.f = np.empty((64, m))
        self.n = 0
        self.t_start = float(t0)
        #: times where the derivative may jump (the start and the event-window boundaries)
        self.breaks = [float(t0)]
        self.push(t0, y0, f0)

    def push(self, t: float, y: np.ndarray, f: np.ndarray) -> None:
        """Append a point; a point at the time of the last one (a restart at an event) keeps both:
        the past before the event ends on the first, the past after it starts on the second."""
        if self.n == self.t.size:
            k = 2 * self.t.size
            self.t = np.resize(self.t, k)
            self.y = np.resize(self.y, (k, self.y.shape[1]))
            self.f = np.resize(self.f, (k, self.f.shape[1]))
        self.t[self.n] = t
        self.y[self.n] = y[self.cols]
        self.f[self.n] = f[self.cols]
        self.n += 1

    def at(self, s: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and derivatives of history columns ``which`` (indices into ``cols``) at times
        ``s`` (one per entry); before the start: the initial value, derivative 0."""
        s = np.asarray(s, float)
        t = self.t[: self.n]
        k = np.clip(np.searchsorted(t, s, side="right") - 1, 0, max(self.n - 2, 0))
        before = s < t[0]                # at the start: the right-hand derivative
        if self.n == 1:
            return self.y[0, which].copy(), np.zeros(s.size)
        h = t[k + 1] - t[k]
        flat = h <= 0                    # the two points of an event: take the later one
        h = np.where(flat, 1.0, h)
        th = np.where(flat, 1.0, np.clip((s - t[k]) / h, 0.0, 1.0))
        y0, y1 = self.y[k, which], self.y[k + 1, which]
        f0, f1 = self.f[k, which], self.f[k + 1, which]
        t2, t3 = th * th, th * th * th
        val = y0 + (3 * t2 - 2 * t3) * (y1 - y0) + h * ((t3 - 2 * t2 + th) * f0 + (t3 - t2) * f1)
        der = (6 * th - 6 * t2) * (y1 - y0) / h + (3 * t2 - 4 * th + 1) * f0 + (3 * t2 - 2 * th) * f1
        val = np.where(s <= t[0], self.y[0, which], val)
        der = np.where(before, 0.0, der)
        return val, der


def delayed_copies(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The receivers' copies that a continuous delayed link feeds in this window: copy index,
    source state and delay (:mod:`dcmg.links`)."""
    from .links import CHANNELS, sources

    lay, net, op = model.layout, model.net, model.op
    if not (model.links and lay.n_rx):
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0)
    link = np.repeat(np.arange(2 * net.n_link) // 2, len(CHANNELS))
    sel = (op.link_period[link] == 0) & (op.link_delay[link] > 0)
    rx = np.arange(lay.slice("rx").start, lay.slice("rx").stop)[sel]
    return rx, sources(lay, net).ravel()[sel], op.link_delay[link][sel]


def rodas3_sparse(model, y0, t0, t1, t_out, opts: Options, packets, hist: History | None = None):
    """The method, step control, packet events and output of :func:`rodas3_dense`, in Python
    around a sparse LU (SuperLU, minimum-degree ordering): for large grids, and for the delay
    differential equation of continuous delayed links (``hist`` given: the method of steps).

    With delays each copy is its source ``d`` earlier, read from ``hist`` by cubic Hermite
    interpolation on the accepted steps (third order, like the method). Steps are at most the
    smallest delay, so every delayed time is in the past, and they end on the breakpoints; the
    stages see the copies at their own times, and the non-autonomous term ``gamma_i h dF/dt`` of
    the Rosenbrock stages is the copies' Jacobian columns times the history's derivative;
    ``hist`` grows with the accepted steps. Returns ``(y_end, Y_out, stats, status, t)``."""
    if hist is None:
        rx = src = np.zeros(0, np.int64)
        tau = np.zeros(0)
    else:
        rx, src, tau = delayed_copies(model)
    pos = np.searchsorted(hist.cols, src) if hist is not None else src
    n = y0.size
    ev_t, ev_op, buf = packets
    rtol, atol = float(opts.rtol), np.broadcast_to(np.asarray(opts.atol, float), (n,)).copy()
    h_max = min(float(opts.h_max), float(np.min(tau))) if tau.size else float(opts.h_max)
    args = model.rhs_args
    Y = np.empty((t_out.size, n))
    stats = np.zeros(5, np.int64)
    y = np.asarray(y0, float).copy()
    t = float(t0)
    k = int(np.searchsorted(t_out, t0, side="right"))
    ke = apply_packets(y, buf, ev_t, ev_op, 0, t)
    Y[:k] = y

    def with_copies(z, s):
        if not rx.size:
            return z
        z = z.copy()
        z[rx] = hist.at(s - tau, pos)[0]
        return z

    def dhist(s):                     # d/dt of the copies: the history's derivative
        return hist.at(s - tau, pos)[1] if rx.size else np.zeros(0)

    y = with_copies(y, t)
    if t1 <= t0:
        return y, Y, stats, 0, t
    f0 = K.rhs(y, *args)
    if hist is not None:
        hist.push(t, y, f0)
        if t > hist.breaks[-1]:
            hist.breaks.append(float(t))
    h = _initial_step(y, f0, t1 - t0, rtol, atol, h_max, *args)
    stats[2] += 3
    eye = sp.identity(n, format="csc")
    J = None
    last_rejected = False
    status = 0
    g1, g2 = _T["Gamma"][0].sum(), _T["Gamma"][1].sum()     # gamma_i of the f_t term
    # breakpoints: a jump in the derivative at an event (or at the start) reappears one, two and
    # three delays later in the delayed terms; steps end on them (third order is kept)
    brk = (np.unique(np.concatenate([np.asarray(hist.breaks)[:, None] + q * np.unique(tau)[None, :]
                                     for q in (1, 2, 3)], axis=None)) if tau.size else np.zeros(0))
    brk = brk[(brk > t0) & (brk < t1)]
    kb = 0
    while t < t1:
        if stats[0] + stats[1] >= opts.max_steps:
            status = -1
            break
        t_stop = min(t1, ev_t[ke]) if ke < ev_t.size else t1
        while kb < brk.size and brk[kb] <= t + 1e-12 * max(1.0, abs(t)):
            kb += 1
        t_brk = brk[kb] if kb < brk.size else np.inf
        h_free = h
        if t + 1.05 * h >= t_brk and t_brk < t_stop:   # a breakpoint: end the step on it
            h = t_brk - t
        clamped = t + 1.05 * h >= t_stop
        if clamped:
            h = t_stop - t
        if h <= 1e-14 * max(1.0, abs(t)):
            if t_stop < t1:
                ke = apply_packets(y, buf, ev_t, ev_op, ke, t_stop)
                f0 = K.rhs(y, *args)
                stats[2] += 1
                h = h_free
                continue
            status = -2
            break
        if J is None:
            J = model.jac(t, y)
            Jc = J[:, rx].tocsr() if rx.size else None
            stats[3] += 1
        lu = spla.splu((eye / (GAMMA * h) - J).tocsc(), permc_spec="MMD_AT_PLUS_A")
        stats[4] += 1
        if rx.size:
            Ft = Jc @ dhist(t)
            u1 = lu.solve(f0 + h * g1 * Ft)
            u2 = lu.solve(f0 + (C21 / h) * u1 + h * g2 * Ft)
        else:
            u1 = lu.solve(f0)
            u2 = lu.solve(f0 + (C21 / h) * u1)
        tn = t + h
        u3 = lu.solve(K.rhs(with_copies(y + A31 * u1, tn), *args) + (C31 * u1 + C32 * u2) / h)
        y4 = with_copies(y + A41 * u1 + A43 * u3, tn)
        u4 = lu.solve(K.rhs(y4, *args) + (C41 * u1 + C42 * u2 + C43 * u3) / h)
        stats[2] += 2
        ynew = y4 + u4
        if rx.size:
            ynew[rx] = y4[rx]
        err = _wrms(u4, y, ynew, rtol, atol)
        fac = _step_factor(err)
        if err <= 1.0:
            f1 = K.rhs(ynew, *args)
            stats[2] += 1
            if not np.all(np.isfinite(f1)):
                status = -3
                break
            k1 = int(np.searchsorted(t_out, tn, side="left" if clamped and t_stop < t1
                                     else "right"))
            if k1 > k:
                th = (t_out[k:k1] - t) / h
                Yk = _hermite_rows(y, f0, ynew, f1, h, th)
                for q in range(k1 - k if rx.size else 0):
                    Yk[q, rx] = hist.at(t_out[k + q] - tau, pos)[0]
                Y[k:k1] = Yk
                k = k1
            t, y, f0 = tn, ynew, f1
            if hist is not None:
                hist.push(t, y, f0)
            stats[0] += 1
            J = None
            h = h * (min(1.0, fac) if last_rejected else fac)
            last_rejected = False
            if clamped and t_stop < t1:
                ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
                f0 = K.rhs(y, *args)
                stats[2] += 1
                h = max(h, h_free)
        else:
            stats[1] += 1
            h = h * fac
            last_rejected = True
        h = min(h, h_max)
    if status == 0 and ke < ev_t.size:      # packets at the window's end (the run's last time)
        ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
        Y[np.searchsorted(t_out, t - 1e-12 * max(1.0, abs(t))):k] = y
    Y[k:] = y
    return y, Y, stats, status, t
