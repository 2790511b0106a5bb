"""Stiff integrators: linearly implicit Rosenbrock methods with the model's analytic Jacobian,
written once (one compiled step loop, a tableau object, three linear solvers), and scipy's Radau
and BDF as cross-check methods.

Why Rosenbrock methods, written here: the grids couple lightly damped LC modes (kHz on feeders) with
controller modes of seconds and a leakage mode of 1e5 s. The integrator must be L-stable (strong
damping of the unresolved stiff modes; BDF of order > 2, scipy's default stiff choice, is not even
A-stable, so it cuts its order or its step on oscillatory modes) and should exploit the exact
Jacobian we have. A Rosenbrock method does exactly that: each step is linearly implicit, needs no
Newton iteration (no convergence failures when a tanh saturates) and costs one Jacobian, one LU and
one right-hand side per stage. scipy ships no Rosenbrock method and runs its step loop in Python
(about 0.1-0.3 ms per step); here the whole loop is compiled with numba, with a dense LU for small
systems and a compiled sparse LU on the fixed pattern (:mod:`dcmg.sparselu`) for large ones, so no
Python runs per step at any size.

Methods (:data:`METHODS`; ``Options.method``):

- ``rodas4`` (Hairer & Wanner's RODAS, II sec. IV.7): 6 stages, order 4 with an embedded order-3
  solution, stiffly accurate, L-stable, gamma = 1/4; the default (``auto``). Against Rodas3 at
  rtol = 1e-6 it takes 2.6x fewer steps on paper4 and is 4x more accurate (0.037 s against
  0.049 s), and on the feeders 1.7x-3x faster.
- ``rodas3`` (Sandu et al., Atmos. Environ. 31, 1997): 4 stages, order 3 with an embedded order-2
  solution, stiffly accurate, L-stable, gamma = 1/2 (dcmg's default before Rodas4).
- ``ros34pw2`` (Rang & Angermann, BIT 45, 2005): 4 stages, order 3 (embedded 2), stiffly accurate,
  L-stable, and a *W-method*: it keeps order 3 with any matrix in place of the Jacobian (Rodas3
  drops to order 1). Selectable; used with the exact Jacobian. (Left out of ``W``, the inter-DG
  couplings below made it 100-1,000 times less accurate than its tolerance on feeders: the W-method's
  error constants grow with the stiff part, so dcmg refines the solves instead.)
- ``auto`` (default): ``rodas4``.
- ``radau``, ``bdf``: scipy's ``solve_ivp`` given the same analytic sparse Jacobian, through the same
  windows, packet events and outputs; cross-checks (slower; no delayed continuous links).

Linear solver (:func:`plan`): dense LU up to ``Options.dense_max`` states; above, the compiled
sparse LU. On large grids with ideal communication the consensus couplings between DGs (a few
entries per link) fill the LU in: a ring of 1,000 DGs over a 10,000-bus feeder makes one
factorization cost 38 million multiply-adds instead of 40 thousand. Where the fill would make a
step's linear algebra more than four times dearer, ``W`` is factored without them and every solve
is refined (the splitting iteration, to a thousandth of the local error tolerance) to the solve
with the exact ``W``; a step where it does not converge (very large steps) uses the full LU, or,
where that is too large to keep (:data:`FULL_OPS_MAX`), is retried with half the size.

Every Rosenbrock method is used in the transformed form of Hairer & Wanner (II, sec. IV.7),
computed from its standard tables by :class:`Tableau` (``a = alpha Gamma^-1``, ``C = diag(1/gamma)
- Gamma^-1``, ``m = b Gamma^-1``). Output at arbitrary times is by cubic Hermite interpolation on
each accepted step (third order). Step-size control: ``h_new = h * clip(0.9 err^(-1/p), 0.2,
5)`` for a method of order ``p``, with the weighted RMS norm ``err = rms(e / (atol + rtol
max(|y|, |y_new|)))`` over the states that move in the window (held states of units that are
out are excluded).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numba as nb
import numpy as np

from . import kernels as K
from . import sparselu as SLU


@dataclass(frozen=True)
class Tableau:
    """A Rosenbrock method in standard form (``alpha``, ``Gamma`` with constant diagonal ``gamma``,
    ``b``, ``b_hat``) and its transformed form (:attr:`transformed`).

    Attributes
    ----------
    name : str
    order : int
        Order of the main solution (the embedded one has ``order - 1``).
    w_order : int
        Order kept with an arbitrary matrix in place of the Jacobian (a W-method if it equals
        ``order``).
    """

    name: str
    order: int
    w_order: int
    alpha: np.ndarray
    Gamma: np.ndarray
    b: np.ndarray
    b_hat: np.ndarray
    reference: str = ""

    @property
    def stages(self) -> int:
        return self.b.size

    @property
    def gamma(self) -> float:
        g = np.diag(self.Gamma)
        if not np.allclose(g, g[0], rtol=0, atol=1e-15):
            raise ValueError(f"{self.name}: Gamma needs a constant diagonal")
        return float(g[0])

    @cached_property
    def transformed(self) -> dict[str, np.ndarray]:
        """``a``, ``C``, ``m``, ``e = m - m_hat``, the stage times ``c`` (row sums of ``alpha``) and
        ``g`` (row sums of ``Gamma``, the coefficients of the ``dF/dt`` term)."""
        Gi = np.linalg.inv(self.Gamma)
        m, mh = self.b @ Gi, self.b_hat @ Gi
        return {"a": self.alpha @ Gi, "C": np.diag(1 / np.diag(self.Gamma)) - Gi, "m": m,
                "e": m - mh, "c": self.alpha.sum(1), "g": self.Gamma.sum(1)}

    def args(self) -> tuple:
        """The compiled loop's tableau arguments (the last: the step-size exponent 1/order)."""
        T = self.transformed
        return (np.ascontiguousarray(T["a"]), np.ascontiguousarray(T["C"]), T["m"].copy(),
                T["e"].copy(), T["c"].copy(), T["g"].copy(), self.gamma, 1.0 / self.order)

    @classmethod
    def from_transformed(cls, name: str, order: int, w_order: int, a: np.ndarray,
                         C: np.ndarray, m: np.ndarray, e: np.ndarray, gamma: float,
                         reference: str = "") -> Tableau:
        """A method published in transformed form (``a``, ``C``, ``m``, ``e = m - m_hat``):
        ``Gamma = (diag(1/gamma) - C)^-1``, ``alpha = a Gamma``, ``b = m Gamma``."""
        s = len(m)
        G = np.linalg.inv(np.eye(s) / gamma - np.asarray(C, float))
        G = np.tril(G)
        np.fill_diagonal(G, gamma)          # exact in exact arithmetic
        return cls(name, order, w_order, alpha=np.tril(np.asarray(a, float) @ G, -1), Gamma=G,
                   b=np.asarray(m, float) @ G, b_hat=(np.asarray(m, float) - e) @ G,
                   reference=reference)


RODAS3 = Tableau(
    "rodas3", 3, 1,
    alpha=np.array([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [0.75, -0.25, 0.5, 0]], float),
    Gamma=np.array([[0.5, 0, 0, 0], [1, 0.5, 0, 0], [-0.25, -0.25, 0.5, 0],
                    [1 / 12, 1 / 12, -2 / 3, 0.5]], float),
    b=np.array([5 / 6, -1 / 6, -1 / 6, 0.5]), b_hat=np.array([0.75, -0.25, 0.5, 0.0]),
    reference="Sandu et al., Atmos. Environ. 31 (1997) 3459-3472")

_G = 4.3586652150845900e-1
ROS34PW2 = Tableau(
    "ros34pw2", 3, 3,
    alpha=np.array([[0, 0, 0, 0], [8.7173304301691801e-1, 0, 0, 0],
                    [8.4457060015369423e-1, -1.1299064236484185e-1, 0, 0], [0, 0, 1, 0]]),
    Gamma=np.array([[_G, 0, 0, 0], [-8.7173304301691801e-1, _G, 0, 0],
                    [-9.0338057013044082e-1, 5.4180672388095326e-2, _G, 0],
                    [2.4212380706095346e-1, -1.2232505839045147, 5.4526025533510214e-1, _G]]),
    b=np.array([2.4212380706095346e-1, -1.2232505839045147, 1.5452602553351020, _G]),
    b_hat=np.array([3.7810903145819369e-1, -9.6042292212423178e-2, 0.5, 2.1793326075422950e-1]),
    reference="Rang & Angermann, BIT Numer. Math. 45 (2005) 761-787")

_A5 = [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950]
RODAS4 = Tableau.from_transformed(
    "rodas4", 4, 1,
    a=np.array([[0, 0, 0, 0, 0, 0], [1.544, 0, 0, 0, 0, 0],
                [0.9466785280815826, 0.2557011698983284, 0, 0, 0, 0],
                [3.314825187068521, 2.896124015972201, 0.9986419139977817, 0, 0, 0],
                _A5 + [0, 0], _A5 + [1, 0]]),
    C=np.array([[0, 0, 0, 0, 0, 0], [-5.6688, 0, 0, 0, 0, 0],
                [-2.430093356833875, -0.2063599157091915, 0, 0, 0, 0],
                [-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0, 0, 0],
                [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160,
                 0, 0],
                [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
                 -6.058818238834054, 0]]),
    m=np.array(_A5 + [1.0, 1.0]), e=np.array([0, 0, 0, 0, 0, 1.0]), gamma=0.25,
    reference="Hairer & Wanner, Solving ODEs II (1996), sec. IV.7, RODAS")

#: the Rosenbrock methods by name; ``radau`` and ``bdf`` are scipy's (:data:`METHOD_NAMES`)
METHODS = {"rodas3": RODAS3, "ros34pw2": ROS34PW2, "rodas4": RODAS4}
METHOD_NAMES = ("auto", "rodas3", "rodas4", "ros34pw2", "radau", "bdf")


class Status(enum.IntEnum):
    """How a window's integration ended."""

    SUCCESS = 0
    MAX_STEPS = -1
    STEP_TOO_SMALL = -2
    NON_FINITE = -3
    FAILED = -4

    @property
    def message(self) -> str:
        return {0: "reached the end of the window", -1: "too many steps (max_steps)",
                -2: "step size became too small", -3: "non-finite state",
                -4: "the cross-check method failed"}[int(self)]


STATUS = {int(s): s.message for s in Status}

#: the counters of a window: accepted and rejected steps, right-hand sides, Jacobians, LU
#: factorizations, steps retried because a static pivot was too small (:mod:`dcmg.sparselu`),
#: iterative-refinement iterations, factorizations of the full LU (:class:`Plan`), and steps
#: retried with half the size because refinement did not converge and no full LU was kept
STAT_NAMES = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "lu_decompositions",
              "pivot_retries", "refinements", "full_lu", "refinement_retries")
#: refinement iterations per solve before a step falls back to the full LU, and the target: the
#: weighted RMS norm of the last correction, as a fraction of the local error tolerance
MAX_REFINE = 8
KAPPA = 1e-3
#: the largest full LU (multiply-adds) kept as the refinement's fallback; its operation lists
#: take 16 bytes per multiply-add (10,000 buses: 38 million, 600 MB). Above it a step where
#: refinement does not converge is retried with half the size.
FULL_OPS_MAX = 4_000_000


@dataclass
class Options:
    """Integrator options.

    Parameters
    ----------
    rtol, atol : float
        Relative and absolute tolerances (``atol`` may be per state, see :func:`atol_vector`).
    h_max : float
        Largest step [s] (``inf``: none).
    max_steps : int
        Step limit per event window.
    dense_max : int
        Largest system solved with the dense LU; above it the compiled sparse LU is used.
    method : str
        One of :data:`METHOD_NAMES`.
    solver : str
        Linear solver: ``auto`` (:func:`plan`), ``dense``, ``sparse`` (the full sparse LU) or
        ``refined`` (the LU without the inter-DG couplings, refined; ``sparse`` where there are
        none).
    """

    rtol: float = 1e-6
    atol: float | np.ndarray = 1e-8
    h_max: float = np.inf
    max_steps: int = 1_000_000
    dense_max: int = 16
    method: str = "auto"
    solver: str = "auto"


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
def _wrms(e, y, ynew, rtol, atol, wmov):
    """Weighted RMS norm over the states that move (``wmov`` 1 for them, 0 for held states)."""
    s = 0.0
    cnt = 0.0
    for i in range(e.size):
        if wmov[i] != 0.0:
            sc = atol[i] + rtol * max(abs(y[i]), abs(ynew[i]))
            s += (e[i] / sc) ** 2
            cnt += 1.0
    return np.sqrt(s / max(cnt, 1.0))


@nb.njit(cache=True, nogil=True)
def _hermite(y0, f0, y1, f1, h, th):
    t2 = th * th
    t3 = t2 * th
    # increment form: exact for states that do not move (held units)
    return y0 + (3 * t2 - 2 * t3) * (y1 - y0) + h * ((t3 - 2 * t2 + th) * f0 + (t3 - t2) * f1)


@nb.njit(cache=True, nogil=True)
def _initial_step(y, f0, t_span, rtol, atol, h_max, rhs_args):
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
    f1 = K.rhs(y + h0 * f0, *rhs_args)
    d2 = 0.0
    for i in range(n):
        sc = atol[i] + rtol * abs(y[i])
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = np.sqrt(d2 / n) / h0
    m = max(d1, d2)
    h1 = max(1e-6, h0 * 1e-3) if m <= 1e-15 else (0.01 / m) ** (1.0 / 4.0)
    return min(100 * h0, h1, h_max, t_span)


@nb.njit(cache=True, nogil=True)
def _step_factor(err, expo):
    if not np.isfinite(err):
        return 0.2
    if err == 0.0:
        return 5.0
    return min(5.0, max(0.2, 0.9 * err ** (-expo)))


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
def _hist_at(Ht, Hy, Hf, hn, s, col):
    """Value and derivative of history column ``col`` at time ``s`` (:class:`History`)."""
    if hn == 1:
        return Hy[0, col], 0.0
    k = np.searchsorted(Ht[:hn], s, side="right") - 1
    k = min(max(k, 0), hn - 2)
    h = Ht[k + 1] - Ht[k]
    if h <= 0.0:                         # the two points of an event: take the later one
        h = 1.0
        th = 1.0
    else:
        th = min(max((s - Ht[k]) / h, 0.0), 1.0)
    y0, y1, f0, f1 = Hy[k, col], Hy[k + 1, col], Hf[k, col], Hf[k + 1, col]
    t2 = th * th
    t3 = t2 * th
    val = y0 + (3 * t2 - 2 * t3) * (y1 - y0) + h * ((t3 - 2 * t2 + th) * f0 + (t3 - t2) * f1)
    der = (6 * th - 6 * t2) * (y1 - y0) / h + (3 * t2 - 4 * th + 1) * f0 + (3 * t2 - 2 * th) * f1
    if s <= Ht[0]:
        val = Hy[0, col]
    if s < Ht[0]:                        # before the start: the initial value, at rest
        der = 0.0
    return val, der


@nb.njit(cache=True, nogil=True)
def _set_copies(z, s, rx, pos, tau, Ht, Hy, Hf, hn):
    for q in range(rx.size):
        z[rx[q]] = _hist_at(Ht, Hy, Hf, hn, s - tau[q], pos[q])[0]


@nb.njit(cache=True, nogil=True)
def _push(Ht, Hy, Hf, hn, t, y, f, cols):
    """Append ``(t, y[cols], f[cols])`` to the history, doubling its arrays when full."""
    if hn == Ht.size:
        Ht2 = np.empty(2 * Ht.size)
        Hy2 = np.empty((2 * Ht.size, Hy.shape[1]))
        Hf2 = np.empty((2 * Ht.size, Hf.shape[1]))
        Ht2[:hn] = Ht[:hn]
        Hy2[:hn] = Hy[:hn]
        Hf2[:hn] = Hf[:hn]
        Ht, Hy, Hf = Ht2, Hy2, Hf2
    Ht[hn] = t
    for j in range(cols.size):
        Hy[hn, j] = y[cols[j]]
        Hf[hn, j] = f[cols[j]]
    return Ht, Hy, Hf, hn + 1


@nb.njit(cache=True, nogil=True)
def _solve(kind, LU, piv, lv, slrow, slcol, uv, surow, sucol, rd, sperm, b):
    if kind == 0:
        return lu_solve(LU, piv, b)
    return SLU.solve(lv, slrow, slcol, uv, surow, sucol, rd, sperm, b)


@nb.njit(cache=True, nogil=True)
def rosenbrock(y0, t0, t1, t_out, rtol, atol, wmov, h_max, max_steps,
               ta, tC, tm, te, tc, tg, gam, expo,
               ev_t, ev_op, buf,
               kind, sperm, sjmap, sdiag, sptr, sdpos, slpos, slrow, slcol, supos, surow, sucol,
               soptr, sopt, sopu, slast, snol,
               fperm, fjmap, fdiag, fptr, fdpos, flpos, flrow, flcol, fupos, furow, fucol,
               foptr, fopt, fopu, flast, fnol, has_full, kappa, drow, dcol, dent,
               rx, pos, tau, brk, hcols, Ht, Hy, Hf, hn,
               rhs_args, jac_args, Jind, Jptr):
    """Integrate one window with a Rosenbrock method: the one step loop of dcmg.

    The system: ``rhs_args`` and ``jac_args``, the arguments after the state of
    :func:`dcmg.kernels.rhs` and :func:`dcmg.kernels.jac_data` (passed on, never read here), and
    the Jacobian's compressed-column pattern ``Jind, Jptr``.

    Tableau (transformed form, :meth:`Tableau.args`): ``ta, tC, tm, te, tc, tg, gam, expo``. Linear
    solver ``kind``: 0 dense LU with partial pivoting (:func:`lu_factor`), 1 the compiled sparse
    LU on the pattern ``sperm, ...`` (:meth:`dcmg.sparselu.Symbolic.arrays`),
    2 that LU without the entries with ``sjmap < 0`` (``J[drow, dcol] = jdata[dent]``) as a
    preconditioner ``P``: ``x = P^-1 r``, then corrections ``dx = P^-1 (J_left_out dx_prev)``
    (the splitting iteration for ``W = P - J_left_out``) until the weighted RMS norm of a
    correction is below ``kappa``; where refinement does not
    converge in :data:`MAX_REFINE` iterations, the step uses the full sparse LU on ``fperm, ...``
    (and keeps it while the step stays within a factor 2 of that one). ``wmov``: 1 for the states in the error
    norm, 0 for held ones. ``ev_t``, ``ev_op``: the window's packet events (:func:`apply_packets`;
    steps end on them, and an output time at a packet time gets the state just after it, as at a
    scenario event); ``buf``: the packets in flight (updated in place).

    Continuous delayed links (``rx`` not empty: the method of steps): copy ``rx[q]`` is history
    column ``pos[q]`` (state ``hcols[pos[q]]``) ``tau[q]`` earlier, read from the history
    ``Ht, Hy, Hf`` (its first ``hn`` points, cubic Hermite) at every stage's own time; steps are at
    most the smallest delay and end on the breakpoints ``brk``; the non-autonomous term ``g_i h
    dF/dt`` is the copies' Jacobian columns times the history's derivative; the history grows
    with the accepted steps.

    Returns ``(y_end, Y_out, stats, status, t_reached, Ht, Hy, Hf, hn)``: ``Y_out[k]`` is the
    state at ``t_out[k]``, ``stats`` the counters of :data:`STAT_NAMES`, ``status`` a
    :class:`Status` value.
    """
    n = y0.size
    ns = tm.size
    Y = np.empty((t_out.size, n))
    stats = np.zeros(9, np.int64)
    y = y0.copy()
    t = t0
    k = 0
    ke = apply_packets(y, buf, ev_t, ev_op, 0, t)
    nd = rx.size
    if nd:
        _set_copies(y, t, rx, pos, tau, Ht, Hy, Hf, hn)
    while k < t_out.size and t_out[k] <= t0:
        Y[k] = y
        k += 1
    if t1 <= t0:
        return y, Y, stats, 0, t, Ht, Hy, Hf, hn
    f0 = K.rhs(y, *rhs_args)
    if nd:
        Ht, Hy, Hf, hn = _push(Ht, Hy, Hf, hn, t, y, f0, hcols)
        h_max = min(h_max, np.min(tau))
    h = _initial_step(y, f0, t1 - t0, rtol, atol, h_max, rhs_args)
    stats[2] += 3
    need_jac = True
    jd = np.empty(0)
    Jd = np.empty((1, 1))
    LU = np.empty((1, 1))
    piv = np.zeros(1, np.int64)
    val = np.empty(sptr[-1] if kind >= 1 else 0)
    lv = np.empty(slpos.size if kind >= 1 else 0)
    uv = np.empty(supos.size if kind >= 1 else 0)
    fval = np.empty(fptr[-1] if kind == 2 else 0)
    flv = np.empty(flpos.size if kind == 2 else 0)
    fuv = np.empty(fupos.size if kind == 2 else 0)
    work = np.empty(n if kind >= 1 else 0)
    rd = np.empty(n if kind >= 1 else 0)
    frd = np.empty(n if kind == 2 else 0)
    h_full = np.inf                    # kind 2: the full LU is used for steps >= h_full / 2
    use_full = False
    U = np.empty((ns, n))
    Ft = np.zeros(n)
    last_rejected = False
    status = 0
    kb = 0
    while t < t1:
        if stats[0] + stats[1] >= max_steps:
            status = -1
            break
        t_stop = min(t1, ev_t[ke]) if ke < ev_t.size else t1
        while kb < brk.size and brk[kb] <= t + 1e-12 * max(1.0, abs(t)):
            kb += 1
        h_free = h
        if kb < brk.size and t + 1.05 * h >= brk[kb] and brk[kb] < t_stop:
            h = brk[kb] - t                 # a breakpoint of the delays: end the step on it
        clamped = t + 1.05 * h >= t_stop
        if clamped:
            h = t_stop - t
        if h <= 1e-14 * max(1.0, abs(t)):
            if t_stop < t1:               # a packet due (almost) now: take it and go on
                ke = apply_packets(y, buf, ev_t, ev_op, ke, t_stop)
                f0 = K.rhs(y, *rhs_args)
                stats[2] += 1
                h = h_free
                continue
            status = -2
            break
        if need_jac:
            jd = K.jac_data(y, *jac_args)
            if kind == 0:
                Jd = K.csc_to_dense(jd, Jind, Jptr, n)
            if nd:                        # dF/dt through the copies: J[:, rx] d(copies)/dt
                Ft[:] = 0.0
                for q in range(nd):
                    dq = _hist_at(Ht, Hy, Hf, hn, t - tau[q], pos[q])[1]
                    col = rx[q]
                    for p in range(Jptr[col], Jptr[col + 1]):
                        Ft[Jind[p]] += jd[p] * dq
            stats[3] += 1
            need_jac = False
        d = 1.0 / (gam * h)
        use_full = kind == 2 and h >= 0.5 * h_full
        if kind == 0:
            W = -Jd
            for i in range(n):
                W[i, i] += d
            LU, piv = lu_factor(W)
        else:
            if use_full:
                SLU.assemble(fval, jd, fjmap, fdiag, d)
                bad = SLU.factor(fval, fdpos, flpos, flrow, flcol, foptr, fopt, fopu, flast,
                                 fnol, SLU.PIVOT_TOL, d, frd, work) >= 0
                if not bad:
                    SLU.pack(fval, frd, flpos, fupos, furow, flv, fuv)
                stats[7] += 1
            else:
                SLU.assemble(val, jd, sjmap, sdiag, d)
                bad = SLU.factor(val, sdpos, slpos, slrow, slcol, soptr, sopt, sopu, slast, snol,
                                 SLU.PIVOT_TOL, d, rd, work) >= 0
                if not bad:
                    SLU.pack(val, rd, slpos, supos, surow, lv, uv)
            if bad:
                stats[5] += 1             # a tiny static pivot: retry with half the step
                h = 0.5 * h
                last_rejected = True
                continue
        stats[4] += 1
        restart = False
        for i in range(ns):
            same = True
            yi = y.copy()
            for j in range(i):
                if ta[i, j] != 0.0:
                    yi += ta[i, j] * U[j]
                    same = False
            if same and (tc[i] == 0.0 or nd == 0):
                r = f0.copy()
            else:
                if nd:
                    _set_copies(yi, t + tc[i] * h, rx, pos, tau, Ht, Hy, Hf, hn)
                r = K.rhs(yi, *rhs_args)
                stats[2] += 1
            for j in range(i):
                if tC[i, j] != 0.0:
                    r += (tC[i, j] / h) * U[j]
            if nd and tg[i] != 0.0:
                r += (h * tg[i]) * Ft
            if kind == 2 and use_full:
                U[i] = SLU.solve(flv, flrow, flcol, fuv, furow, fucol, frd, fperm, r)
            elif kind == 2:
                x = SLU.solve(lv, slrow, slcol, uv, surow, sucol, rd, sperm, r)
                dx = x
                ok = False
                for _ in range(MAX_REFINE):   # dx <- P^-1 (J_left_out dx)
                    res = np.zeros(n)
                    for q in range(dent.size):
                        res[drow[q]] += jd[dent[q]] * dx[dcol[q]]
                    dx = SLU.solve(lv, slrow, slcol, uv, surow, sucol, rd, sperm, res)
                    x += dx
                    stats[6] += 1
                    if _wrms(dx, y, y, rtol, atol, wmov) <= kappa:
                        ok = True
                        break
                if not ok:                # switch this step to the full LU and redo it
                    if has_full:
                        h_full = h
                    else:                 # or, without one, retry with half the step
                        stats[8] += 1
                        h = 0.5 * h
                        last_rejected = True
                    restart = True
                    break
                U[i] = x
            else:
                U[i] = _solve(kind, LU, piv, lv, slrow, slcol, uv, surow, sucol, rd, sperm, r)
        if restart:
            continue
        ynew = y.copy()
        ee = np.zeros(n)
        for j in range(ns):
            if tm[j] != 0.0:
                ynew += tm[j] * U[j]
            if te[j] != 0.0:
                ee += te[j] * U[j]
        tn = t + h
        if nd:
            _set_copies(ynew, tn, rx, pos, tau, Ht, Hy, Hf, hn)
        err = _wrms(ee, y, ynew, rtol, atol, wmov)
        fac = _step_factor(err, expo)
        if err <= 1.0:
            f1 = K.rhs(ynew, *rhs_args)
            stats[2] += 1
            if not np.all(np.isfinite(f1)):
                status = -3
                break
            pk = clamped and t_stop < t1        # an output at a packet time: after it
            while k < t_out.size and (t_out[k] < tn or (t_out[k] == tn and not pk)):
                Y[k] = _hermite(y, f0, ynew, f1, h, (t_out[k] - t) / h)
                if nd:
                    _set_copies(Y[k], t_out[k], rx, pos, tau, Ht, Hy, Hf, hn)
                k += 1
            t = tn
            y = ynew
            f0 = f1
            if nd:
                Ht, Hy, Hf, hn = _push(Ht, Hy, Hf, hn, t, y, f0, hcols)
            stats[0] += 1
            need_jac = True
            h = h * (min(1.0, fac) if last_rejected else fac)
            last_rejected = False
            if clamped and t_stop < t1:   # packets arrive: the held copies jump
                ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
                f0 = K.rhs(y, *rhs_args)
                stats[2] += 1
                h = max(h, h_free)        # the step was cut short by the event, not the error
        else:
            stats[1] += 1
            h = h * fac
            last_rejected = True
        h = min(h, h_max)
        if h < 0.25 * h_full:             # small steps again: back to the preconditioner
            h_full = np.inf
    if status == 0 and ke < ev_t.size:      # packets at the window's end (the run's last time)
        ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
        j = k - 1
        while j >= 0 and t_out[j] >= t - 1e-12 * max(1.0, abs(t)):
            Y[j] = y
            j -= 1
    while k < t_out.size:
        Y[k] = y
        k += 1
    return y, Y, stats, status, t, Ht, Hy, Hf, hn


# --- tolerances --------------------------------------------------------------------------------

#: state groups for per-group absolute tolerances, by unit (``atol={"A": 1e-6, "V": 1e-5}``); a
#: block name (``"lambda"``, ``"V_N"``) overrides its group; a controller's states join the group
#: they declare (:class:`dcmg.controllers.State`, ``"ctrl"`` for the shipped ones); receiver
#: copies follow their channel
ATOL_GROUPS = {"A": ("I_G", "I_E", "i_L", "x_v"), "V": ("V_N", "v_C", "x_c"), "ctrl": ()}


def _state_groups() -> dict[str, str]:
    """The tolerance group of every registered controller state, by name."""
    from .controllers import CONTROLLERS

    return {st.name: st.group for ct in CONTROLLERS.values() for st in ct.states}


def atol_keys() -> tuple[str, ...]:
    """The keys a per-group ``atol`` mapping accepts."""
    from .model import CONVERTER_BLOCKS, NETWORK_BLOCKS

    return tuple(ATOL_GROUPS) + NETWORK_BLOCKS + tuple(_state_groups()) + CONVERTER_BLOCKS


def atol_vector(layout, atol, default: float = 1e-6) -> np.ndarray:
    """Absolute tolerance per state: ``atol`` a number, an array of one per state, or a mapping
    of :func:`atol_keys` to numbers (states not named get ``default``)."""
    n = layout.n
    if not isinstance(atol, dict):
        return np.broadcast_to(np.asarray(atol, float), (n,)).copy()
    bad = sorted(set(atol) - set(atol_keys()))
    if bad:
        raise ValueError(f"atol: unknown state group {bad[0]!r} (known: {', '.join(atol_keys())})")
    out = np.full(n, float(default))
    groups = _state_groups()

    def value(block):
        if block in atol:
            return float(atol[block])
        for g, blocks in ATOL_GROUPS.items():
            if (block in blocks or groups.get(block) == g) and g in atol:
                return float(atol[g])
        return float(default)

    for b in layout.blocks:
        if b != "rx":
            out[layout.slice(b)] = value(b)
    if layout.n_rx:
        chans = layout.channels
        ch = np.tile(np.array([value("V_N" if c == "V_bus" else c) for c in chans]),
                     layout.n_rx // len(chans))
        out[layout.slice("rx")] = ch
    return out


# --- the linear-solver plan of a window --------------------------------------------------------


class Plan(NamedTuple):
    """How a window is integrated: the method's tableau and the linear solver: ``kind`` 0 dense
    LU, 1 sparse LU on ``sym``, 2 the sparse LU on ``sym`` of ``W`` without the couplings
    between different DGs' controller states as a preconditioner, refined iteratively to the
    exact solve (the full LU on ``full`` where refinement does not converge)."""

    tableau: Tableau
    kind: int
    sym: SLU.Symbolic | None
    full: SLU.Symbolic | None = None
    #: kind 2: rows, columns and data positions of the Jacobian entries left out of ``sym``
    left_out: tuple | None = None

    @property
    def description(self) -> str:
        s = {"rodas3": "Rodas3 (L-stable Rosenbrock)", "rodas4": "Rodas4 (L-stable Rosenbrock)",
             "ros34pw2": "ROS34PW2 (L-stable Rosenbrock-W)"}[self.tableau.name]
        return s + (", dense LU", ", sparse LU", ", sparse LU with refinement")[self.kind]

    def args(self, kappa: float = None) -> tuple:
        """The compiled loop's linear-solver arguments."""
        kappa = KAPPA if kappa is None else kappa
        if self.kind == 0:
            one = np.zeros(1, np.int64)
            none = (_Z, _Z, _Z, one) + (_Z,) * 7 + (one,) + (_Z,) * 4
            return (0, *none, *none, False, kappa, _Z, _Z, _Z)
        s = self.sym
        f = self.full if self.full is not None else s
        return (self.kind, *s.arrays(), *f.arrays(), self.full is not None, kappa,
                *(self.left_out if self.kind == 2 else (_Z, _Z, _Z)))


_SYMBOLIC: dict = {}


def _symbolic(model, keep: np.ndarray | None, ops: bool = True) -> SLU.Symbolic:
    """The sparse LU's symbolic analysis for ``model``'s Jacobian pattern (cached by pattern);
    ``ops=False``: without the operation lists, for a cost estimate."""
    ind, ptr = model.jac_indices, model.jac_indptr
    key = (model.layout.n, hash(ind.tobytes()), hash(ptr.tobytes()),
           None if keep is None else hash(keep.tobytes()))
    if key not in _SYMBOLIC or (ops and not _SYMBOLIC[key].has_ops):
        if len(_SYMBOLIC) >= 32:
            _SYMBOLIC.pop(next(iter(_SYMBOLIC)))
        _SYMBOLIC[key] = SLU.analyse(ind, ptr, model.layout.n, keep, ops=ops)
    return _SYMBOLIC[key]


def inter_dg_couplings(model) -> np.ndarray:
    """Mask of the Jacobian entries (data order) that couple controller or converter states of
    two different DGs: the consensus terms of ideal communication links."""
    from .model import CONVERTER_BLOCKS

    lay = model.layout
    owner = np.full(lay.n, -1, np.int64)
    for b in lay.states:
        owner[lay.slice(b)] = np.arange(lay.n_dg)
    if lay.n_cv:
        for b in CONVERTER_BLOCKS:
            owner[lay.slice(b)] = model.net.converter.idx
    ind, ptr = model.jac_indices, model.jac_indptr
    col = np.repeat(np.arange(lay.n), np.diff(ptr))
    ro, co = owner[ind], owner[col]
    return (ro >= 0) & (co >= 0) & (ro != co)


def _cost(sym: SLU.Symbolic) -> float:
    """A step's linear-algebra work on ``sym``: one factorization and four pairs of solves."""
    return SLU.flops(sym) + 9.0 * sym.nnz


def plan(model, opts: Options) -> Plan:
    """The tableau and linear solver for ``model`` under ``opts``: dense up to
    ``opts.dense_max`` states, else the sparse LU, refined from the LU without the inter-DG
    couplings where their fill-in would make a step's linear algebra (:func:`_cost`) more than
    four times dearer (with the refinement's typical two to three iterations per solve)."""
    method = opts.method
    if method not in METHODS and method != "auto":
        raise ValueError(f"method = {method!r}: the Rosenbrock methods are "
                         f"{', '.join(('auto',) + tuple(METHODS))}")
    if opts.solver not in ("auto", "dense", "sparse", "refined"):
        raise ValueError(f"solver = {opts.solver!r}: one of auto, dense, sparse, refined")
    tab = RODAS4 if method == "auto" else METHODS[method]
    if opts.solver == "dense" or (opts.solver == "auto" and model.layout.n <= opts.dense_max):
        return Plan(tab, 0, None)
    full = _symbolic(model, None, ops=False)
    cross = inter_dg_couplings(model) if opts.solver != "sparse" else np.zeros(0, bool)
    if cross.any():
        split = _symbolic(model, ~cross)
        if opts.solver == "refined" or _cost(full) > 4.0 * _cost(split):
            e = np.flatnonzero(cross)
            col = np.repeat(np.arange(model.layout.n), np.diff(model.jac_indptr))
            fb = _symbolic(model, None) if SLU.flops(full) <= FULL_OPS_MAX else None
            return Plan(tab, 2, split, fb, (model.jac_indices[e].astype(np.int64),
                                            col[e].astype(np.int64), e.astype(np.int64)))
    return Plan(tab, 1, _symbolic(model, None))


# --- one window --------------------------------------------------------------------------------


def warmup(model, opts: Options) -> float:
    """Compile (or load from numba's on-disk cache) the loop ``model`` will use; seconds spent."""
    import time

    t0 = time.perf_counter()
    n = model.layout.n
    y = np.zeros(n)
    if opts.method not in ("radau", "bdf"):
        rosenbrock(y, 0.0, 0.0, np.zeros(0), 1.0, np.ones(n), np.ones(n), 1.0, 1,
                   *RODAS3.args(), *NO_PACKETS(), *Plan(RODAS3, 0, None).args(), *_no_history(),
                   model.rhs_args, model.jac_args, model.jac_indices, model.jac_indptr)
    else:
        K.rhs(y, *model.rhs_args)
        K.jac_data(y, *model.jac_args)
    return time.perf_counter() - t0


class WindowResult(NamedTuple):
    """One window's integration: the end state, the states at the output times, the counters
    (:data:`STAT_NAMES`), the status (:class:`Status`; 0 = the end was reached) and the time
    reached."""

    y: np.ndarray
    Y: np.ndarray
    stats: np.ndarray
    status: int
    t: float


def NO_PACKETS() -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: N802
    """Empty packet-event arrays (a window without sampled links)."""
    return np.zeros(0), np.zeros((5, 0), np.int64), np.zeros(0)


_Z = np.zeros(0, np.int64)


def _no_history():
    return (_Z, _Z, np.zeros(0), np.zeros(0), _Z, np.zeros(1), np.zeros((1, 0)),
            np.zeros((1, 0)), 0)


def integrate_window(model, y0: np.ndarray, t0: float, t1: float, t_out: np.ndarray,
                     opts: Options, packets: tuple | None = None,
                     history: History | None = None) -> WindowResult:
    """Integrate ``model`` from ``(t0, y0)`` to ``t1``; states at the sorted times ``t_out``.
    ``packets``: ``(ev_t, ev_op, buf)`` of the window (:mod:`dcmg.links`; ``buf`` is updated in
    place), default none; ``history``: the past of the states links carry, for a run with
    continuous delayed links (it grows with the run)."""
    ev = NO_PACKETS() if packets is None else packets
    y0 = np.asarray(y0, float)
    t_out = np.asarray(t_out, float)
    atol = atol_vector(model.layout, opts.atol)
    if opts.method in ("radau", "bdf"):
        if history is not None:
            raise ValueError(f"method {opts.method!r}: continuous delayed links need a "
                             "Rosenbrock method (the method of steps)")
        return _scipy_window(model, y0, float(t0), float(t1), t_out, opts, atol, ev)
    pl = plan(model, opts)
    wmov = (~model.held).astype(float)
    if history is not None:
        rx, src, tau = delayed_copies(model)
        if t0 > history.breaks[-1]:
            history.breaks.append(float(t0))
        if tau.size:   # a jump of the derivative reappears one, two and three delays later
            brk = np.unique(np.asarray(history.breaks)[:, None]
                            + np.unique(tau)[None, :] * np.array([1, 2, 3])[:, None, None])
            brk = brk[(brk > t0) & (brk < t1)]
        else:
            brk = np.zeros(0)
        dde = (rx, np.searchsorted(history.cols, src), tau, brk, history.cols, history.t,
               history.y, history.f, history.n)
    else:
        dde = _no_history()
    y, Y, st, status, t, Ht, Hy, Hf, hn = rosenbrock(
        y0, float(t0), float(t1), t_out, float(opts.rtol), atol, wmov, float(opts.h_max),
        int(opts.max_steps), *pl.tableau.args(), *ev, *pl.args(), *dde, model.rhs_args,
        model.jac_args, model.jac_indices, model.jac_indptr)
    if history is not None:
        history.t, history.y, history.f, history.n = Ht, Hy, Hf, int(hn)
    return WindowResult(y, Y, st, int(status), float(t))


def _scipy_window(model, y0, t0, t1, t_out, opts, atol, ev) -> WindowResult:
    """A window with scipy's ``solve_ivp`` (Radau or BDF) given the analytic sparse Jacobian; the
    packet events split it into segments, as the Rosenbrock loop ends its steps on them."""
    from scipy.integrate import solve_ivp

    ev_t, ev_op, buf = ev
    y = y0.copy()
    ke = apply_packets(y, buf, ev_t, ev_op, 0, t0)
    Y = np.empty((t_out.size, y.size))
    k = int(np.searchsorted(t_out, t0, side="right"))
    Y[:k] = y
    st = np.zeros(len(STAT_NAMES), np.int64)
    ends = np.unique(np.concatenate([ev_t[(ev_t > t0) & (ev_t < t1)], [t1]])) if t1 > t0 else []
    t = t0
    for b in ends:
        sol = solve_ivp(model.rhs, (t, b), y, method=opts.method.capitalize()
                        if opts.method == "radau" else "BDF", jac=model.jac, rtol=opts.rtol,
                        atol=atol, max_step=opts.h_max, dense_output=True)
        if not sol.success:
            Y[k:] = y
            return WindowResult(y, Y, st, int(Status.FAILED), float(t))
        k1 = int(np.searchsorted(t_out, b, side="left"))
        if k1 > k:
            Y[k:k1] = sol.sol(t_out[k:k1]).T
            k = k1
        y, t = sol.y[:, -1].copy(), float(b)
        st[:5] += np.array([sol.t.size - 1, 0, sol.nfev, sol.njev, sol.nlu])
        if st[0] > opts.max_steps:
            Y[k:] = y
            return WindowResult(y, Y, st, int(Status.MAX_STEPS), t)
        ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
    Y[k:] = y
    return WindowResult(y, Y, st, 0, float(t))


# --- transport delays: the method of steps with the integrator's dense output ------------------


class History:
    """The past of the states that delayed links carry: the accepted steps' times, values and
    derivatives (cubic Hermite between them, the initial value before the first; an event leaves
    two points at its time, before and after), grown by the compiled loop (amortized doubling)."""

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
        self.t, self.y, self.f, self.n = _push(self.t, self.y, self.f, 0, float(t0),
                                               np.asarray(y0, float), np.asarray(f0, float),
                                               self.cols)


def delayed_copies(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The receivers' copies that a continuous delayed link feeds in this window: copy index,
    source state and delay (:mod:`dcmg.links`)."""
    from .links import sources

    lay, net, op = model.layout, model.net, model.op
    if not (model.links and lay.n_rx):
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0)
    link = np.repeat(np.arange(2 * net.n_link) // 2, len(lay.channels))
    sel = (op.link_period[link] == 0) & (op.link_delay[link] > 0)
    rx = np.arange(lay.slice("rx").start, lay.slice("rx").stop)[sel]
    return rx, sources(lay, net).ravel()[sel], op.link_delay[link][sel]
