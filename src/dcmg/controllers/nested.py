"""The paper's nested controller and its predecessor.

The paper's controller (docs/model.md, Equations), per DG::

    u = omega1(v) - omega2(lambda, I_G)
    tau   dv/dt      = -rho(v) v + K_v (sigma(lambda) - Lambda I_G) - B_v v
    tau_p dlambda/dt = Lambda I_G - sigma(lambda) - Lap zeta - k Lap lambda - B_lambda (lambda - lambda*)
    tau_d dzeta/dt   = Lap lambda - B_zeta zeta

The predecessor (the controller the paper modifies, its Section I): the same loops without the
paper's modifications, i.e. lambda enters the inner loop and the primal dynamics directly
(``sigma(lambda) = lambda``), there is no proportional channel (``D1 = D``, ``omega2 = 0``) and
no constant leakages (``B_v = B_zeta = B_lambda = 0``). The smooth leakage rho(v) is kept so that
the model stays differentiable (the paper's modification 3 replaced a non-smooth one, which the
paper does not give).

The linear terms are written here as sparse triplets (:meth:`Nested.assemble`); the nonlinear ones
(omega1, omega2, sigma, rho) too: their parameters packed by :func:`kernel_parameters`, their six
DG-diagonal Jacobian blocks by :func:`jacobian_pattern`, and the terms themselves by
:func:`add_terms` and :func:`add_jacobian`, which the compiled kernels of :mod:`dcmg.model.kernels`
call with the static functions of :mod:`dcmg.controllers.nested_functions`.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from . import nested_functions as ctl
from .base import Assembly, ControllerType, Part, State
from .params import Band, Param

#: the parameters of the nested family (the paper's controller and its predecessor)
V_TOL = Param("v_tol", r"v_\mathrm{tol}", "V", None, 0.0, 1e7, False,
              "saturation tolerance of the leakage knees v_pos, v_neg", lo_open=True,
              symbolic=True, rule="in (0, D); default 0.1 V x V_n / 48 V",
              derive=lambda band: 0.1 * band.V_n / 48.0, hi_symbol="D")
PHI = Param("phi", r"\varphi", "", 1.0, 1e-6, 1e3, True,
            "current set-point range, sigma in [1 - phi, 1 + phi] p.u. (K_I = 1, D_I = phi)")
TAU = Param("tau", r"\tau", "s", 1.0, 1e-9, 1e7, True, "inner integrator time constant")
TAU_P = Param("tau_p", r"\tau_p", "s", 10.0, 1e-9, 1e7, True,
              "primal (lambda) communication time constant")
TAU_D = Param("tau_d", r"\tau_d", "s", 10.0, 1e-9, 1e7, True,
              "dual (zeta) communication time constant")
K_V = Param("K_v", r"K_v", "V", "V*", 1e-9, 1e9, True, "integrator gain", symbolic=True)
K = Param("k", "k", "", 10.0, 1e-9, 1e9, False, "consensus gain on lambda")
B = Param("b", "b", "", 5.0, 1e-6, 1e6, False, "steepness of the leakage rho(v)")
ALPHA = Param("alpha", r"\alpha", "", "V_max", 0.0, 1e9, True, "leakage coefficient of rho(v)",
              symbolic=True)
K_P = Param("k_p", r"k_p", "", 0.0, 0.0, 1e9, True, "proportional gain of omega2")
D1 = Param("D1", r"\Delta_1", "V", "D", 0.0, 1e9, True, "weight of omega1", lo_open=True,
           symbolic=True, rule="D1 + D2 = D")
D2 = Param("D2", r"\Delta_2", "V", 0.0, 0.0, 1e9, True, "weight of omega2", symbolic=True,
           rule="D1 + D2 = D")
B_V = Param("B_v", r"B_v", "", 0.0, 0.0, 1e9, True, "constant leakage on v")
B_ZETA = Param("B_zeta", r"B_\zeta", "", 0.0, 0.0, 1e9, True, "constant leakage on zeta")
B_LAMBDA = Param("B_lambda", r"B_\lambda", "", 0.0, 0.0, 1e9, True,
                 "virtual leakage on lambda (towards lambda*)")

STATES = (State("v", "V", "the integrator of the inner voltage loop (omega1's argument)",
                scale="D", box="v"),
          State("lambda", "p.u.", "the primal consensus state (the current set-point's argument)",
                box="lambda", equilibrium_start=True),
          State("zeta", "p.u.", "the dual consensus state", box="zeta", equilibrium_start=True))


#: the nested family's per-DG kernel parameters (rows of ``P``, :mod:`dcmg.model.kernels`), by name
P_ROWS = ("iLG", "itau", "itaup", "Lam", "D1", "D2", "k_p", "K_I", "D_I", "K_v", "alpha", "fam",
          "sat")
(P_ILG, P_ITAU, P_ITAUP, P_LAM, P_D1, P_D2, P_KP, P_KI, P_DI, P_KV, P_ALPHA, P_FAM,
 P_SAT) = range(len(P_ROWS))
#: its global kernel parameters (entries of ``S``)
S_ENTRIES = ("V*", "b", "v_pos", "v_neg", "control_on", "has_omega2")
S_VSTAR, S_B, S_VPOS, S_VNEG, S_ON, S_HAS2 = range(len(S_ENTRIES))


def kernel_parameters(ctrl, active: np.ndarray, Lam: np.ndarray, inv_L: np.ndarray,
                      control_on: bool) -> tuple[np.ndarray, np.ndarray]:
    """The arrays the compiled kernels read for the nested family's nonlinear terms: ``P``
    (:data:`P_ROWS` x n_dg; the inverse time constants masked by ``active``, ``iLG`` the filter's
    ``inv_L`` that the set-point drives) and ``S`` (:data:`S_ENTRIES`)."""
    c, fam = ctrl, ctrl.nested_family
    on = active & fam
    n = fam.size
    rows = {"iLG": inv_L, "itau": on / c.tau, "itaup": on / c.tau_p, "Lam": Lam,
            "D1": c.D1, "D2": c.D2, "k_p": c.k_p, "K_I": c.K_I, "D_I": c.D_I, "K_v": c.K_v,
            "alpha": c.alpha, "fam": fam.astype(float), "sat": c.saturates.astype(float)}
    P = np.ascontiguousarray(np.vstack([np.broadcast_to(rows[r], (n,)) for r in P_ROWS]),
                             dtype=float)
    has2 = float(np.any((c.D2 * c.k_p != 0) & fam))
    vals = {"V*": c.V_star, "b": c.b, "v_pos": c.v_pos, "v_neg": c.v_neg,
            "control_on": float(control_on), "has_omega2": has2}
    return P, np.array([vals[k] for k in S_ENTRIES])


#: the nonlinear Jacobian blocks, (row block, column block), in the order of :func:`add_jacobian`'s
#: positions ``nlpos``
JACOBIAN_BLOCKS = (("I_G", "v"), ("I_G", "I_G"), ("I_G", "lambda"), ("v", "v"), ("v", "lambda"),
                   ("lambda", "lambda"))


#: the blocks the set-point's nonlinear part depends on, in the order of the rows of
#: :func:`add_jacobian`'s ``dNu`` (an averaged converter's loops take that part)
SET_POINT_BLOCKS = ("v", "lambda", "I_G")


def kernel_offsets(offsets: dict, n_dg: int) -> np.ndarray:
    """``off`` of :func:`add_terms`: the offsets of ``I_G``, ``v``, ``lambda`` (0 when absent)
    and ``n_dg``."""
    return np.array([offsets["I_G"], offsets.get("v", 0), offsets.get("lambda", 0), n_dg],
                    dtype=np.int64)


def jacobian_pattern(fam: np.ndarray, offsets: dict) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the nonlinear terms' Jacobian entries for the nested-family DGs
    ``fam`` (indices), block by block as :data:`JACOBIAN_BLOCKS` (``offsets``: the state
    vector's blocks; ``v`` and ``lambda`` taken as 0 when absent, with ``fam`` then empty)."""
    def o(b):
        return offsets.get(b, 0)
    rows = np.concatenate([o(r) + fam for r, _ in JACOBIAN_BLOCKS])
    cols = np.concatenate([o(c) + fam for _, c in JACOBIAN_BLOCKS])
    return rows, cols


@register_jitable(inline="always")
def add_terms(f, y, P, S, off, unl):
    """Add the nested family's nonlinear terms to the right-hand side ``f`` at state ``y``:
    ``u = omega1(v) - omega2(lambda, I_G)`` into ``L_G dI_G/dt``, ``K_v sigma - rho(v) v`` into
    ``tau dv/dt`` and ``-sigma`` into ``tau_p dlambda/dt`` (``P``, ``S`` from
    :func:`kernel_parameters`; ``off`` the offsets of ``I_G``, ``v``, ``lambda`` and ``n_dg``).
    When ``unl`` is not empty, the set-points' nonlinear part ``u`` is written into it per DG (an
    averaged converter's loops take it, :mod:`dcmg.components.converter`)."""
    if S[S_ON] == 0.0:
        return
    want = unl.size > 0
    oI, ov, ol, ni = off[0], off[1], off[2], off[3]
    Vs, b, vp, vn = S[S_VSTAR], S[S_B], S[S_VPOS], S[S_VNEG]
    has2 = S[S_HAS2] != 0.0
    for i in range(ni):
        if P[P_FAM, i] == 0.0:
            continue
        v = y[ov + i]
        lam = y[ol + i]
        u = ctl.omega1(v, Vs, P[P_D1, i])
        if has2:
            u -= ctl.omega2(lam, y[oI + i], P[P_LAM, i], P[P_D2, i], P[P_KP, i])
        sg = ctl.sigma(lam, P[P_KI, i], P[P_DI, i]) if P[P_SAT, i] != 0.0 else lam
        f[oI + i] += P[P_ILG, i] * u
        f[ov + i] += P[P_ITAU, i] * (P[P_KV, i] * sg - ctl.gamma(v, P[P_ALPHA, i], b, vp, vn))
        f[ol + i] -= P[P_ITAUP, i] * sg
        if want:
            unl[i] = u


@register_jitable(inline="always")
def add_jacobian(data, y, nlpos, P, S, off, unl, dNu):
    """Add the derivatives of :func:`add_terms` to the Jacobian's data at the positions ``nlpos``
    (6 x n_dg, the blocks of :data:`JACOBIAN_BLOCKS`). When ``unl`` is not empty, the set-points'
    nonlinear part goes into it and its derivatives in ``v``, ``lambda``, ``I_G`` into the rows of
    ``dNu`` (3 x n_dg)."""
    if S[S_ON] == 0.0:
        return
    want = unl.size > 0
    oI, ov, ol, ni = off[0], off[1], off[2], off[3]
    Vs, b, vp, vn = S[S_VSTAR], S[S_B], S[S_VPOS], S[S_VNEG]
    has2 = S[S_HAS2] != 0.0
    for i in range(ni):
        if P[P_FAM, i] == 0.0:
            continue
        v = y[ov + i]
        lam = y[ol + i]
        d1 = ctl.d_omega1(v, P[P_D1, i])
        data[nlpos[0, i]] += P[P_ILG, i] * d1
        if want:
            dNu[0, i] = d1
            unl[i] = ctl.omega1(v, Vs, P[P_D1, i])
        if has2:
            g = ctl.d_omega2_dI(lam, y[oI + i], P[P_LAM, i], P[P_D2, i], P[P_KP, i])
            data[nlpos[1, i]] -= P[P_ILG, i] * g
            data[nlpos[2, i]] += P[P_ILG, i] * g / P[P_LAM, i]
            if want:
                dNu[1, i] = g / P[P_LAM, i]
                dNu[2, i] = -g
                unl[i] -= ctl.omega2(lam, y[oI + i], P[P_LAM, i], P[P_D2, i], P[P_KP, i])
        data[nlpos[3, i]] -= P[P_ITAU, i] * ctl.d_gamma(v, P[P_ALPHA, i], b, vp, vn)
        ds = ctl.d_sigma(lam, P[P_DI, i]) if P[P_SAT, i] != 0.0 else 1.0
        data[nlpos[4, i]] += P[P_ITAU, i] * P[P_KV, i] * ds
        data[nlpos[5, i]] -= P[P_ITAUP, i] * ds


def set_point(ctrl, v: np.ndarray, lam: np.ndarray, I_G: np.ndarray,
              Lam: np.ndarray) -> np.ndarray:
    """The set-point ``u = omega1(v) - omega2(lambda, I_G)`` [V] (any leading axes; numpy, the
    expression :func:`add_terms` compiles)."""
    return (ctl.omega1(v, ctrl.V_star, ctrl.D1)
            - ctl.omega2(lam, I_G, Lam, ctrl.D2, ctrl.k_p))


def sigma_centre(ctrl) -> np.ndarray:
    """Centre ``K_I`` of sigma per DG: 1 p.u. for the paper's controller, 0 for the predecessor
    (whose sigma is the identity); 1 for DGs outside the family (unused)."""
    return np.where(ctrl.nested_family & ~ctrl.saturates, 0.0, 1.0)


def sigma_width(ctrl) -> np.ndarray:
    """Half-width ``D_I = phi`` of sigma per DG [p.u.]."""
    return np.asarray(ctrl.values["phi"], float)


def leakage_knees(ctrl) -> tuple[float, float]:
    """The knees ``v_pos, v_neg`` of the leakage rho(v): ``D atanh((V_max - v_tol - V*) / D)`` and
    ``D atanh((V_min + v_tol - V*) / D)`` (with the band's D, not D1)."""
    D = ctrl.D
    return (float(D * np.arctanh((ctrl.V_max - ctrl.v_tol - ctrl.V_star) / D)),
            float(D * np.arctanh((ctrl.V_min + ctrl.v_tol - ctrl.V_star) / D)))


def current_set_point(ctrl, lam: np.ndarray) -> np.ndarray:
    """The current set-point the inner loop tracks [p.u.]: ``sigma(lambda)`` on nested DGs,
    ``lambda`` itself on predecessor DGs (any leading axes; the one home of this rule)."""
    sig = ctl.sigma(lam, ctrl.K_I, ctrl.D_I)
    return np.where(ctrl.saturates, sig, lam)


def integration_error(ctrl, I_G: np.ndarray, I_rated: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``Lambda I_G - sigma(lambda)`` per DG [p.u.] (``Lambda I_G - lambda`` for the predecessor;
    NaN for DGs outside the nested family, which have no such error)."""
    err = I_G / I_rated - current_set_point(ctrl, lam)
    return np.where(ctrl.nested_family, err, np.nan)


class Nested(ControllerType):
    name = "nested"
    title = "the paper's nested nonlinear controller (PI variant with k_p, D2 > 0)"
    source = ("the paper, eq. (Control-Layer): decentralized integral loop with tanh containment "
              "and anti-windup leakage, distributed consensus on lambda and zeta")
    params = (V_TOL, PHI, TAU, TAU_P, TAU_D, K_V, K, B, ALPHA, K_P, D1, D2, B_V, B_ZETA, B_LAMBDA)
    states = STATES
    communicates = True
    nested_kernel = True
    saturates = True
    certificate = ""

    def check(self, values, idx, band: Band, dgs):
        s = values["D1"][idx] + values["D2"][idx]
        bad = ~np.isclose(s, band.D, rtol=1e-9, atol=1e-12)
        if bad.any():
            i = int(idx[np.flatnonzero(bad)[0]])
            return (f"controller.D1 + controller.D2 = {float(s[np.flatnonzero(bad)[0]]):.6g} V "
                    f"(DG {dgs[i]}): must equal D = (V_max - V_min)/2 = {band.D:.6g} V")
        return None

    def assemble(self, asm: Assembly) -> Part:
        c, idx, o = asm.ctrl, asm.idx, asm.offsets
        oI, ov, ol, oz = o["I_G"], o["v"], o["lambda"], o["zeta"]
        on = asm.active[idx]
        itau = on / c.tau[idx]
        itaup = on / c.tau_p[idx]
        itaud = on / c.tau_d[idx]
        full_p = np.zeros(asm.active.size)
        full_d = np.zeros(asm.active.size)
        full_p[idx], full_d[idx] = itaup, itaud
        li, lj, lw = asm.lap_i, asm.lap_j, asm.lap_w
        Lam = asm.Lam[idx]
        rl = asm.recv("lambda", ol + lj)          # the neighbours' lambda and zeta as received
        rz = asm.recv("zeta", oz + lj)
        part = Part()
        part.A = [
            (ov + idx, oI + idx, -itau * c.K_v[idx] * Lam),      # tau dv: -K_v Lambda I_G
            (ov + idx, ov + idx, -itau * c.B_v[idx]),            #         -B_v v
            (ol + idx, oI + idx, itaup * Lam),                   # tau_p dlam: +Lambda I_G
            (ol + li, rl, -full_p[li] * c.k * lw),               #   -k Lap lambda
            (ol + idx, ol + idx, -itaup * c.B_lambda[idx]),      #   -B_lambda lambda
            (ol + li, rz, -full_p[li] * lw),                     #   -Lap zeta
            (oz + li, rl, full_d[li] * lw),                      # tau_d dzeta: +Lap lambda
            (oz + idx, oz + idx, -itaud * c.B_zeta[idx]),        #   -B_zeta zeta
        ]
        part.c = [(ol + idx, itaup * c.B_lambda[idx] * c.lambda_star[idx])]  # +B_lambda lambda*
        return part

    def row_scale(self, ctrl, idx, net):
        # v is solved for in the p variable (dcmg.steady), already p.u.; lambda, zeta are p.u.
        rows = np.vstack([-ctrl.tau[idx] / ctrl.K_v[idx], ctrl.tau_p[idx], ctrl.tau_d[idx]])
        return rows, np.ones((3, idx.size))

    def time_constant(self, ctrl, idx):
        return np.maximum(np.maximum(ctrl.tau[idx], ctrl.tau_p[idx]), ctrl.tau_d[idx])

    def initial_states(self, ctrl, idx, share):
        lam0 = np.where(ctrl.saturates[idx],
                        ctrl.D_I[idx] * np.arctanh(np.clip((share - ctrl.K_I[idx]) / ctrl.D_I[idx],
                                                           -0.99, 0.99)),
                        share)
        return np.vstack([np.zeros(idx.size), lam0, np.zeros(idx.size)])


class Predecessor(Nested):
    name = "predecessor"
    title = "the predecessor nested controller (no sigma, no omega2, no constant leakages)"
    source = ("the controller the paper modifies (its Section I lists the modifications: sigma "
              "saturation of lambda in the inner loop and the primal dynamics, omega2, the "
              "constant leakages)")
    params = (V_TOL, TAU, TAU_P, TAU_D, K_V, K, B, ALPHA)
    saturates = False
    fixed = {"D1": "D", "D2": 0.0, "k_p": 0.0, "B_v": 0.0, "B_zeta": 0.0, "B_lambda": 0.0}

    def check(self, values, idx, band, dgs):
        return None
    certificate = ("the certificate's proof (Theorem 2, Assumption 4 on M = sigma - Lambda h) "
                   "rests on the paper's modifications, which the predecessor lacks")

    def invariants(self, asm: Assembly):
        # without B_zeta, sum_i tau_d,i zeta_i is conserved (1^T Lap = 0) over the connected DGs
        on = asm.idx[asm.active[asm.idx]]
        if on.size == 0:
            return []
        oz = asm.offsets["zeta"]
        return [(int(oz + on[0]), oz + on, asm.ctrl.tau_d[on].astype(float))]
