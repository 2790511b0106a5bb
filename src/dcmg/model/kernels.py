"""Compiled kernels: the right-hand side and the Jacobian values of :class:`dcmg.model.Model`.

The constant part (network and every linear controller term) is a sparse matrix product; the
nonlinear terms are those of the nested family of controllers (:mod:`dcmg.controllers.nested`).
The controller's static functions are those of :mod:`dcmg.control`, compiled by numba (one source
for the numpy post-processing and for the kernels). The model packs its data into flat arrays:

- the constant part ``A y + c`` as the rows, columns and values of ``A``'s entries in CSR order
  ``(Arow, Aind, Adat)`` and ``c`` (one flat loop over the entries: no inner loops of varying
  length, whose mispredicted branches cost more than the arithmetic; the sums are the same);
- ``P`` (13 x n_dg, packed by :func:`dcmg.controllers.nested.kernel_parameters`; its rows are
  named by the constants ``P_*`` there): ``iLG, itau, itaup, Lam, D1, D2, k_p, K_I, D_I, K_v,
  alpha, fam, sat``, where the ``i*`` rows are inverse inertias already masked by connection
  and control activation, ``fam`` marks the DGs of the nested family (the only ones with
  nonlinear terms) and ``sat`` those whose lambda enters through sigma (the paper's controller;
  the predecessor uses lambda);
- ``S`` (``S_*``): ``V*, b, v_pos, v_neg, control_on, has_omega2``;
- ``off``: offsets of the ``I_G``, ``v``, ``lambda`` blocks and ``n_dg``;
- the constant-power loads (:mod:`dcmg.loads`), one column per connected load with ``P != 0``:
  ``Qi`` (2 x n_q, int) its bus-voltage state and the position of that state's diagonal in the
  Jacobian's data, ``Qf`` (3 x n_q) ``P / C`` of its bus, its threshold ``V_P`` and width ``w``;
- the averaged converters' nonlinear terms (:mod:`dcmg.converter`; their linear terms are in ``A``):
  ``Ci``, ``Cf``, ``Dptr``, ``Di``, ``Dc`` as documented in ``Model._converter_terms``. A
  converter's inner loops receive the nested set-point's nonlinear part, and with duty-cycle
  limits the correction ``clip(m) - m`` of its inductor and current-integrator rows.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .. import control as C
from .. import converter as CV
from .. import loads as LD
from ..controllers.nested import (  # the rows of P and entries of S: compile-time constants
    P_ALPHA,
    P_D1,
    P_D2,
    P_DI,
    P_FAM,
    P_ILG,
    P_ITAU,
    P_ITAUP,
    P_KI,
    P_KP,
    P_KV,
    P_LAM,
    P_SAT,
    S_B,
    S_HAS2,
    S_ON,
    S_VNEG,
    S_VPOS,
    S_VSTAR,
)

_jit = nb.njit(cache=True, nogil=True)

omega1, d_omega1, omega2, d_omega2_dI = C.omega1, C.d_omega1, C.omega2, C.d_omega2_dI
sigma, d_sigma, gamma, d_gamma = C.sigma, C.d_sigma, C.gamma, C.d_gamma
cpl_current, d_cpl_current = LD.cpl_current, LD.d_cpl_current
duty_clip, d_duty_clip = CV.clip, CV.d_clip


@_jit
def rhs(y, Arow, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc):
    """``A y + c + N(y)``."""
    f = c.copy()
    for k in range(Adat.size):
        f[Arow[k]] += Adat[k] * y[Aind[k]]
    for q in range(Qi.shape[1]):
        r = Qi[0, q]
        f[r] -= cpl_current(y[r], Qf[0, q], Qf[1, q], Qf[2, q])
    ncv = Ci.shape[1]
    unl = np.zeros(off[3] if ncv else 0)      # the nested set-points, for the converters' loops
    if S[S_ON] != 0.0:
        oI, ov, ol, ni = off[0], off[1], off[2], off[3]
        Vs, b, vp, vn = S[S_VSTAR], S[S_B], S[S_VPOS], S[S_VNEG]
        has2 = S[S_HAS2] != 0.0
        for i in range(ni):
            if P[P_FAM, i] == 0.0:
                continue
            v = y[ov + i]
            lam = y[ol + i]
            u = omega1(v, Vs, P[P_D1, i])
            if has2:
                u -= omega2(lam, y[oI + i], P[P_LAM, i], P[P_D2, i], P[P_KP, i])
            sg = sigma(lam, P[P_KI, i], P[P_DI, i]) if P[P_SAT, i] != 0.0 else lam
            f[oI + i] += P[P_ILG, i] * u
            f[ov + i] += P[P_ITAU, i] * (P[P_KV, i] * sg - gamma(v, P[P_ALPHA, i], b, vp, vn))
            f[ol + i] -= P[P_ITAUP, i] * sg
            if ncv:
                unl[i] = u
    for q in range(ncv):
        if Ci[4, q] == 0:
            continue
        Nu = unl[Ci[0, q]]
        f[Ci[1, q]] += Cf[0, q] * Nu
        f[Ci[2, q]] += Cf[1, q] * Nu
        f[Ci[3, q]] += Cf[2, q] * Nu
        if Ci[5, q] != 0:
            m = Cf[9, q] + Cf[3, q] * Nu
            for k in range(Dptr[q], Dptr[q + 1]):
                m += Dc[k] * y[Di[0, k]]
            ex = duty_clip(m, Cf[6, q], Cf[7, q], Cf[8, q]) - m
            f[Ci[2, q]] += Cf[4, q] * ex
            f[Ci[3, q]] += Cf[5, q] * ex
    return f


@_jit
def jac_data(y, J0, nlpos, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc):
    """Values of the Jacobian on its fixed CSC pattern (``J0`` holds the constant part)."""
    data = J0.copy()
    for q in range(Qi.shape[1]):
        data[Qi[1, q]] -= d_cpl_current(y[Qi[0, q]], Qf[0, q], Qf[1, q], Qf[2, q])
    ncv = Ci.shape[1]
    nd = off[3] if ncv else 0
    unl = np.zeros(nd)
    dNu = np.zeros((3, nd))                   # d(set-point) / d(v, lambda, I_G)
    if S[S_ON] != 0.0:
        oI, ov, ol, ni = off[0], off[1], off[2], off[3]
        Vs, b, vp, vn = S[S_VSTAR], S[S_B], S[S_VPOS], S[S_VNEG]
        has2 = S[S_HAS2] != 0.0
        for i in range(ni):
            if P[P_FAM, i] == 0.0:
                continue
            v = y[ov + i]
            lam = y[ol + i]
            d1 = d_omega1(v, P[P_D1, i])
            data[nlpos[0, i]] += P[P_ILG, i] * d1
            if ncv:
                dNu[0, i] = d1
                unl[i] = omega1(v, Vs, P[P_D1, i])
            if has2:
                g = d_omega2_dI(lam, y[oI + i], P[P_LAM, i], P[P_D2, i], P[P_KP, i])
                data[nlpos[1, i]] -= P[P_ILG, i] * g
                data[nlpos[2, i]] += P[P_ILG, i] * g / P[P_LAM, i]
                if ncv:
                    dNu[1, i] = g / P[P_LAM, i]
                    dNu[2, i] = -g
                    unl[i] -= omega2(lam, y[oI + i], P[P_LAM, i], P[P_D2, i], P[P_KP, i])
            data[nlpos[3, i]] -= P[P_ITAU, i] * d_gamma(v, P[P_ALPHA, i], b, vp, vn)
            ds = d_sigma(lam, P[P_DI, i]) if P[P_SAT, i] != 0.0 else 1.0
            data[nlpos[4, i]] += P[P_ITAU, i] * P[P_KV, i] * ds
            data[nlpos[5, i]] -= P[P_ITAUP, i] * ds
    for q in range(ncv):
        if Ci[4, q] == 0:
            continue
        i = Ci[0, q]
        dc = 0.0                              # d clip / dm - 1
        if Ci[5, q] != 0:
            m = Cf[9, q] + Cf[3, q] * unl[i]
            for k in range(Dptr[q], Dptr[q + 1]):
                m += Dc[k] * y[Di[0, k]]
            dc = d_duty_clip(m, Cf[6, q], Cf[7, q], Cf[8, q]) - 1.0
        for k in range(Dptr[q], Dptr[q + 1]):
            dN = dNu[Di[1, k], i] if Di[1, k] >= 0 else 0.0
            dm = Dc[k] + Cf[3, q] * dN
            data[Di[2, k]] += Cf[0, q] * dN
            data[Di[3, k]] += Cf[1, q] * dN + Cf[4, q] * dc * dm
            data[Di[4, k]] += Cf[2, q] * dN + Cf[5, q] * dc * dm
    return data


@_jit
def csc_to_dense(data, ind, ptr, n):
    """Dense copy of a CSC matrix."""
    M = np.zeros((n, n))
    for j in range(n):
        for k in range(ptr[j], ptr[j + 1]):
            M[ind[k], j] += data[k]
    return M
