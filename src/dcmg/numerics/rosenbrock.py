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
systems and a compiled sparse LU on the fixed pattern (:mod:`dcmg.numerics.sparselu`) for large ones, so no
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

import numba as nb
import numpy as np

from ..model import kernels as K
from . import sparselu as SLU
from .dense_lu import lu_factor, lu_solve
from .history import hist_at, push, set_copies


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
#: factorizations, steps retried because a static pivot was too small (:mod:`.sparselu`),
#: iterative-refinement iterations, factorizations of the full LU (:class:`Plan`), and steps
#: retried with half the size because refinement did not converge and no full LU was kept
STAT_NAMES = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "lu_decompositions",
              "pivot_retries", "refinements", "full_lu", "refinement_retries")


#: refinement iterations per solve before a step falls back to the full LU, and the target: the
#: weighted RMS norm of the last correction, as a fraction of the local error tolerance
MAX_REFINE = 8


KAPPA = 1e-3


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
    f1 = K.rhs(y + h0 * f0, rhs_args)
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
    """Apply the packet events (:class:`dcmg.components.links.Schedule`) due at time ``t`` from index ``ke``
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
def _workspace(kind, n, sym, full):
    """The sparse LU's value arrays (``sym``, and ``full`` for kind 2) and the solves' work
    vectors; empty for the dense LU."""
    sptr, slpos, supos = sym[3], sym[5], sym[8]
    fptr, flpos, fupos = full[3], full[5], full[8]
    val = np.empty(sptr[-1] if kind >= 1 else 0)
    lv = np.empty(slpos.size if kind >= 1 else 0)
    uv = np.empty(supos.size if kind >= 1 else 0)
    fval = np.empty(fptr[-1] if kind == 2 else 0)
    flv = np.empty(flpos.size if kind == 2 else 0)
    fuv = np.empty(fupos.size if kind == 2 else 0)
    work = np.empty(n if kind >= 1 else 0)
    rd = np.empty(n if kind >= 1 else 0)
    frd = np.empty(n if kind == 2 else 0)
    return val, lv, uv, fval, flv, fuv, work, rd, frd


@nb.njit(cache=True, nogil=True, inline="always")
def _jacobian(y, t, kind, n, jac_args, Jind, Jptr, rx, pos, tau, Ht, Hy, Hf, hn, Ft):
    """The Jacobian's values on the pattern (and its dense form for the dense LU); with delayed
    terms, ``Ft = dF/dt`` through the copies: ``J[:, rx] d(copies)/dt``."""
    jd = K.jac_data(y, jac_args)
    Jd = np.empty((1, 1))
    if kind == 0:
        Jd = K.csc_to_dense(jd, Jind, Jptr, n)
    if rx.size:
        Ft[:] = 0.0
        for q in range(rx.size):
            dq = hist_at(Ht, Hy, Hf, hn, t - tau[q], pos[q])[1]
            col = rx[q]
            for p in range(Jptr[col], Jptr[col + 1]):
                Ft[Jind[p]] += jd[p] * dq
    return jd, Jd


@nb.njit(cache=True, nogil=True, inline="always")
def _clamp(t, h, t1, ke, ev_t, kb, brk):
    """The step from ``t``, ended on the next delay breakpoint or packet (or the window's end)
    when it would reach within 5 % of it; returns ``(h, t_stop, clamped, kb)``."""
    t_stop = min(t1, ev_t[ke]) if ke < ev_t.size else t1
    while kb < brk.size and brk[kb] <= t + 1e-12 * max(1.0, abs(t)):
        kb += 1
    if kb < brk.size and t + 1.05 * h >= brk[kb] and brk[kb] < t_stop:
        h = brk[kb] - t                 # a breakpoint of the delays: end the step on it
    clamped = t + 1.05 * h >= t_stop
    if clamped:
        h = t_stop - t
    return h, t_stop, clamped, kb


@nb.njit(cache=True, nogil=True, inline="always")
def _combine(y, U, tm, te):
    """The step's new state and its error estimate from the stages."""
    ynew = y.copy()
    ee = np.zeros(y.size)
    for j in range(tm.size):
        if tm[j] != 0.0:
            ynew += tm[j] * U[j]
        if te[j] != 0.0:
            ee += te[j] * U[j]
    return ynew, ee


@nb.njit(cache=True, nogil=True, inline="always")
def _outputs(Y, k, t_out, t, tn, h, y, f0, ynew, f1, after, rx, pos, tau, Ht, Hy, Hf, hn):
    """The output times in the accepted step ``[t, tn]`` by cubic Hermite interpolation (a time
    at ``tn`` itself only when not ``after`` a packet there); returns the next output index."""
    while k < t_out.size and (t_out[k] < tn or (t_out[k] == tn and not after)):
        Y[k] = _hermite(y, f0, ynew, f1, h, (t_out[k] - t) / h)
        if rx.size:
            set_copies(Y[k], t_out[k], rx, pos, tau, Ht, Hy, Hf, hn)
        k += 1
    return k


@nb.njit(cache=True, nogil=True)
def _finish(Y, k, t_out, y, t, status, ke, buf, ev_t, ev_op):
    """Packets due at the window's end (the run's last time), and the outputs not reached."""
    if status == 0 and ke < ev_t.size:
        ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
        j = k - 1
        while j >= 0 and t_out[j] >= t - 1e-12 * max(1.0, abs(t)):
            Y[j] = y
            j -= 1
    while k < t_out.size:
        Y[k] = y
        k += 1


@nb.njit(cache=True, nogil=True)
def _start(y, t0, t1, t_out, Y, rtol, atol, h_max, buf, ev_t, ev_op, delayed, rhs_args, stats):
    """A window's start: the packets due at ``t0``, the delayed copies, the outputs at or before
    ``t0``, the right-hand side, the history's first point and the first step."""
    rx, pos, tau, brk, hcols, Ht, Hy, Hf, hn = delayed
    k = 0
    ke = apply_packets(y, buf, ev_t, ev_op, 0, t0)
    if rx.size:
        set_copies(y, t0, rx, pos, tau, Ht, Hy, Hf, hn)
    while k < t_out.size and t_out[k] <= t0:
        Y[k] = y
        k += 1
    f0 = K.rhs(y, rhs_args)
    h = 0.0
    if t1 > t0:
        if rx.size:
            Ht, Hy, Hf, hn = push(Ht, Hy, Hf, hn, t0, y, f0, hcols)
            h_max = min(h_max, np.min(tau))
        h = _initial_step(y, f0, t1 - t0, rtol, atol, h_max, rhs_args)
        stats[2] += 3
    return k, ke, f0, h, h_max, Ht, Hy, Hf, hn


@nb.njit(cache=True, nogil=True, inline="always")
def _sparse_w(v, jd, d, sym, r, work, lvv, uvv):
    """The sparse LU of ``W = d I - J`` on the pattern ``sym`` (:mod:`.sparselu`); True when a
    static pivot was too small."""
    perm, jmap, diag, ptr, dpos, lpos, lrow, lcol, upos, urow, ucol, optr, opt, opu, last, nol = sym
    SLU.assemble(v, jd, jmap, diag, d)
    bad = SLU.factor(v, dpos, lpos, lrow, lcol, optr, opt, opu, last, nol, SLU.PIVOT_TOL, d, r,
                     work) >= 0
    if not bad:
        SLU.pack(v, r, lpos, upos, urow, lvv, uvv)
    return bad


@nb.njit(cache=True, nogil=True)
def _refine(x, jd, left_out, lv, lrow, lcol, uv, urow, ucol, rd, perm, y, rtol, atol, wmov,
            kappa, stats):
    """The splitting iteration ``dx <- P^-1 (J_left_out dx)`` on the preconditioner's solve ``x``
    (in place) until the weighted RMS norm of a correction is below ``kappa``; whether it got
    there in :data:`MAX_REFINE` iterations."""
    drow, dcol, dent = left_out
    dx = x
    for _ in range(MAX_REFINE):
        res = np.zeros(x.size)
        for q in range(dent.size):
            res[drow[q]] += jd[dent[q]] * dx[dcol[q]]
        dx = SLU.solve(lv, lrow, lcol, uv, urow, ucol, rd, perm, res)
        x += dx
        stats[6] += 1
        if _wrms(dx, y, y, rtol, atol, wmov) <= kappa:
            return True
    return False


@nb.njit(cache=True, nogil=True, inline="always")
def _packets(y, buf, ev_t, ev_op, ke, t, rhs_args, stats):
    """The packets due at ``t`` applied (the held copies jump) and the right-hand side there."""
    ke = apply_packets(y, buf, ev_t, ev_op, ke, t)
    stats[2] += 1
    return ke, K.rhs(y, rhs_args)


@nb.njit(cache=True, nogil=True, inline="always")
def _factor(kind, use_full, Jd, jd, d, sym, full, ws, LU, piv, stats):
    """The LU of ``W = d I - J`` by the window's solver (the dense one replaces ``LU, piv``);
    ``bad``: a static pivot of the sparse LU was too small."""
    val, lv, uv, fval, flv, fuv, work, rd, frd = ws
    if kind == 0:
        W = -Jd
        for i in range(W.shape[0]):
            W[i, i] += d
        LU, piv = lu_factor(W)
        return LU, piv, False
    if use_full:
        stats[7] += 1
        return LU, piv, _sparse_w(fval, jd, d, full, frd, work, flv, fuv)
    return LU, piv, _sparse_w(val, jd, d, sym, rd, work, lv, uv)


@nb.njit(cache=True, nogil=True, inline="always")
def _stage_state(y, U, ta, i):
    """Stage ``i``'s state ``y + sum_j a_ij U_j``, and whether it is ``y`` itself."""
    same = True
    yi = y.copy()
    for j in range(i):
        if ta[i, j] != 0.0:
            yi += ta[i, j] * U[j]
            same = False
    return yi, same


@nb.njit(cache=True, nogil=True, inline="always")
def _stage_terms(r, U, tC, i, h, tg, Ft, nd):
    """Stage ``i``'s right-hand side completed: ``+ sum_j (C_ij / h) U_j`` and, with delayed
    terms, ``+ h g_i dF/dt``."""
    for j in range(i):
        if tC[i, j] != 0.0:
            r += (tC[i, j] / h) * U[j]
    if nd and tg[i] != 0.0:
        r += (h * tg[i]) * Ft


@nb.njit(cache=True, nogil=True)
def rosenbrock(y0, t0, t1, t_out, control, tableau, packets, solver, delayed, system):
    """One window with a Rosenbrock method, the one step loop of dcmg (arguments:
    :data:`LOOP_ARGUMENTS`). Returns ``(y_end, Y_out, stats, status, t_reached, Ht, Hy, Hf, hn)``:
    the states at ``t_out``, the counters of :data:`STAT_NAMES`, a :class:`Status` value, and the
    delayed terms' history grown by the accepted steps. Its per-step helpers are inlined
    (``inline="always"``) and the stages are written here: as calls they cost 8-25 % of its time
    on paper4, measured."""
    rtol, atol, wmov, h_max, max_steps = control
    ta, tC, tm, te, tc, tg, gam, expo = tableau
    ev_t, ev_op, buf = packets
    kind, sym, full, has_full, kappa, left_out = solver
    sperm, slrow, slcol, surow, sucol = sym[0], sym[6], sym[7], sym[9], sym[10]
    fperm, flrow, flcol, furow, fucol = full[0], full[6], full[7], full[9], full[10]
    rx, pos, tau, brk, hcols, Ht, Hy, Hf, hn = delayed
    rhs_args, jac_args, Jind, Jptr = system
    n, nd = y0.size, rx.size
    Y = np.empty((t_out.size, n))
    stats = np.zeros(9, np.int64)
    y, t = y0.copy(), t0
    k, ke, f0, h, h_max, Ht, Hy, Hf, hn = _start(y, t0, t1, t_out, Y, rtol, atol, h_max, buf, ev_t,
                                                  ev_op, delayed, rhs_args, stats)
    if t1 <= t0:
        return y, Y, stats, 0, t, Ht, Hy, Hf, hn
    ws = _workspace(kind, n, sym, full)
    val, lv, uv, fval, flv, fuv, work, rd, frd = ws
    jd, Jd = np.empty(0), np.empty((1, 1))
    LU, piv = np.empty((1, 1)), np.zeros(1, np.int64)
    U, Ft = np.empty((tm.size, n)), np.zeros(n)
    need_jac, last_rejected, h_full, status, kb = True, False, np.inf, 0, 0
    while t < t1:
        if stats[0] + stats[1] >= max_steps:
            status = -1
            break
        h_free = h
        h, t_stop, clamped, kb = _clamp(t, h, t1, ke, ev_t, kb, brk)
        if h <= 1e-14 * max(1.0, abs(t)):
            if t_stop < t1:               # a packet due (almost) now: take it and go on
                ke, f0 = _packets(y, buf, ev_t, ev_op, ke, t_stop, rhs_args, stats)
                h = h_free
                continue
            status = -2
            break
        if need_jac:
            jd, Jd = _jacobian(y, t, kind, n, jac_args, Jind, Jptr, rx, pos, tau, Ht, Hy, Hf, hn,
                               Ft)
            stats[3] += 1
            need_jac = False
        d = 1.0 / (gam * h)               # W = d I - J: dense LU, or the sparse one (kind 2: or
        use_full = kind == 2 and h >= 0.5 * h_full          # the full LU, refinement failing)
        LU, piv, bad = _factor(kind, use_full, Jd, jd, d, sym, full, ws, LU, piv, stats)
        if bad:                           # a tiny static pivot: retry with half the step
            stats[5] += 1
            h, last_rejected = 0.5 * h, True
            continue
        stats[4] += 1
        restart = False
        for i in range(tm.size):          # the stages
            yi, same = _stage_state(y, U, ta, i)
            if same and (tc[i] == 0.0 or nd == 0):
                r = f0.copy()
            else:
                if nd:
                    set_copies(yi, t + tc[i] * h, rx, pos, tau, Ht, Hy, Hf, hn)
                r = K.rhs(yi, rhs_args)
                stats[2] += 1
            _stage_terms(r, U, tC, i, h, tg, Ft, nd)
            if kind == 0:
                U[i] = lu_solve(LU, piv, r)
            elif use_full:
                U[i] = SLU.solve(flv, flrow, flcol, fuv, furow, fucol, frd, fperm, r)
            else:
                x = SLU.solve(lv, slrow, slcol, uv, surow, sucol, rd, sperm, r)
                if kind == 2 and not _refine(x, jd, left_out, lv, slrow, slcol, uv, surow, sucol,
                                             rd, sperm, y, rtol, atol, wmov, kappa, stats):
                    # refinement did not converge: switch this step to the full LU and redo it
                    if has_full:
                        h_full = h
                    else:                 # or, without one, retry with half the step
                        stats[8] += 1
                        h, last_rejected = 0.5 * h, True
                    restart = True
                    break
                U[i] = x
        if restart:
            continue
        ynew, ee = _combine(y, U, tm, te)
        tn = t + h
        if nd:
            set_copies(ynew, tn, rx, pos, tau, Ht, Hy, Hf, hn)
        err = _wrms(ee, y, ynew, rtol, atol, wmov)
        fac = _step_factor(err, expo)
        if err <= 1.0:
            f1 = K.rhs(ynew, rhs_args)
            stats[2] += 1
            if not np.all(np.isfinite(f1)):
                status = -3
                break
            k = _outputs(Y, k, t_out, t, tn, h, y, f0, ynew, f1, clamped and t_stop < t1, rx,
                         pos, tau, Ht, Hy, Hf, hn)
            t, y, f0 = tn, ynew, f1
            if nd:
                Ht, Hy, Hf, hn = push(Ht, Hy, Hf, hn, t, y, f0, hcols)
            stats[0] += 1
            need_jac = True
            h, last_rejected = h * (min(1.0, fac) if last_rejected else fac), False
            if clamped and t_stop < t1:   # packets arrive: the held copies jump
                ke, f0 = _packets(y, buf, ev_t, ev_op, ke, t, rhs_args, stats)
                h = max(h, h_free)        # the step was cut short by the event, not the error
        else:
            stats[1] += 1
            h, last_rejected = h * fac, True
        h = min(h, h_max)
        if h < 0.25 * h_full:             # small steps again: back to the preconditioner
            h_full = np.inf
    _finish(Y, k, t_out, y, t, status, ke, buf, ev_t, ev_op)
    return y, Y, stats, status, t, Ht, Hy, Hf, hn


#: the compiled loop's arguments, grouped as tuples (the window builds them: :mod:`.window`)
LOOP_ARGUMENTS = """
``control = (rtol, atol, wmov, h_max, max_steps)``: tolerances (``atol`` per state), ``wmov`` 1 for
the states in the error norm and 0 for held ones, the largest step, the step limit.

``tableau``: :meth:`Tableau.args` (transformed form: ``a, C, m, e, c, g, gamma, 1/order``).

``packets = (ev_t, ev_op, buf)``: the window's packet events (:func:`apply_packets`; steps end on
them, and an output time at a packet time gets the state just after it, as at a scenario event);
``buf``: the packets in flight (updated in place).

``solver = (kind, sym, full, has_full, kappa, left_out)`` (:meth:`dcmg.numerics.plan.Plan.args`):
``kind`` 0 dense LU with partial pivoting (:func:`dcmg.numerics.dense_lu.lu_factor`), 1 the
compiled sparse LU on the pattern ``sym`` (:meth:`dcmg.numerics.sparselu.Symbolic.arrays`), 2 that
LU without the entries ``left_out = (rows, columns, data positions)`` as a preconditioner ``P``:
``x = P^-1 r``, then corrections ``dx = P^-1 (J_left_out dx_prev)`` (the splitting iteration for
``W = P - J_left_out``) until the weighted RMS norm of a correction is below ``kappa``; where
refinement does not converge in :data:`MAX_REFINE` iterations, the step uses the full sparse LU
``full`` (and keeps it while the step stays within a factor 2 of that one).

``delayed = (rx, pos, tau, brk, hcols, Ht, Hy, Hf, hn)``, continuous delayed terms (``rx`` not
empty: the method of steps): copy ``rx[q]`` is history column ``pos[q]`` (state
``hcols[pos[q]]``) ``tau[q]`` earlier, read from the history ``Ht, Hy, Hf`` (its first ``hn``
points, cubic Hermite) at every stage's own time; steps are at most the smallest delay and end on
the breakpoints ``brk``; the non-autonomous term ``g_i h dF/dt`` is the copies' Jacobian columns
times the history's derivative; the history grows with the accepted steps.

``system = (rhs_args, jac_args, Jind, Jptr)``: the argument tuples of
:func:`dcmg.model.kernels.rhs` and :func:`dcmg.model.kernels.jac_data` after the state (each passed
on as one argument, never read here; passing them unpacked, ``K.rhs(y, *rhs_args)``, cost paper4's
40 s window 2-3 % more, measured) and the Jacobian's compressed-column pattern.
"""
