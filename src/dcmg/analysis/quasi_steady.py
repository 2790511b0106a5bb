"""Quasi-steady state h(lambda) of the fast subsystem and its sensitivity dh/dlambda.

The fast subsystem (paper eqs. a-d, with B_v) for frozen lambda is solved in reduced form. The
network part of its steady state is linear: with ``Y = beta_E^T R_E^-1 beta_E + beta_G^T R_G^-1
beta_G + G`` (the bus admittance seen with the DG filters), ``I_G = A_u u + b`` where
``A_u = R_G^-1 - R_G^-1 beta_G Y^-1 beta_G^T R_G^-1`` and ``b = R_G^-1 beta_G Y^-1 I_cte``
(one sparse factorization of Y). What remains per DG are the unknowns ``(p, I_G)``, p being the
well-conditioned substitute for v of :mod:`dcmg.steady`::

    e(p) - sigma(lambda) + Lambda I_G = 0                      (v-equation, p.u.)
    Lambda (I_G - A_u u - b) = 0,  u = V* + D1 w(p) - D2 tanh(k_p (Lambda I_G - lambda))

It is solved by damped Newton with the analytic Jacobian, vectorized over many lambda points at
once; points that fail are retried by continuation along the straight path from the equilibrium
lambda. ``dh/dlambda`` follows from the implicit function theorem with one (batched) linear solve.
A point whose scaled residual stays above the tolerance is reported as not converged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import control as ctl
from ..model import Model
from ..steady import _dphi, _Sub, v_of_p


@dataclass
class FastSolution:
    """Quasi-steady states at N lambda points (arrays lead with N)."""

    lam: np.ndarray        # (N, m) lambda of the connected DGs
    p: np.ndarray          # (N, m)
    v: np.ndarray          # (N, m)
    I_G: np.ndarray        # (N, m) [A]
    u: np.ndarray          # (N, m) [V]
    residual: np.ndarray   # (N,) max abs scaled residual
    converged: np.ndarray  # (N,) bool
    dI_dlam: np.ndarray | None = None   # (N, m, m) dh^{I_G}/dlambda [A]


class FastSubsystem:
    """Reduced fast subsystem of ``model`` (its operating state; connected DGs only).

    Parameters
    ----------
    model : Model
        Any model of the grid; only its network, controller and operating state are used.
    """

    def __init__(self, model: Model):
        self.model = model
        net, c, op = model.net, model.ctrl, model.op
        self.dgs = np.flatnonzero(op.dg_on)
        d = self.dgs
        self.m = d.size
        bus = op.bus_on
        kb = np.flatnonzero(bus)
        line = op.line_on
        bE = net.beta_E(line)[np.flatnonzero(line)][:, kb]
        bG = net.beta_G(op.dg_on)[d][:, kb]
        iRG = 1.0 / net.R_dg[d]
        iRE = 1.0 / net.R_line[np.flatnonzero(line)]
        Y = (bE.T @ sp.diags(iRE) @ bE + bG.T @ sp.diags(iRG) @ bG + sp.diags(op.G_bus[kb])).tocsc()
        lu = spla.splu(Y)
        X = lu.solve(np.asarray((bG.T @ sp.diags(iRG)).todense()))     # Y^-1 beta_G^T R_G^-1
        self.A_u = np.diag(iRG) - np.diag(iRG) @ np.asarray(bG @ X)
        self.b = iRG * np.asarray(bG @ lu.solve(op.I_bus[kb])).ravel()
        self._bus_idx, self._Ylu, self._bG, self._bE = kb, lu, bG, bE
        self.Lam = 1.0 / net.I_rated[d]
        self.c = c
        sub = lambda a: np.asarray(a)[d]  # noqa: E731
        self.K_v, self.alpha, self.B_v = sub(c.K_v), sub(c.alpha), sub(c.B_v)
        self.D1, self.D2, self.k_p = sub(c.D1), sub(c.D2), sub(c.k_p)
        self.K_I, self.D_I = sub(c.K_I), sub(c.D_I)
        self._sub = _Sub(c, self.D1)

    # --- maps ------------------------------------------------------------------------------------
    def _w_e(self, p):
        v = v_of_p(p, self.c, self.dgs)
        d, w1, de = _dphi(v, self._sub, self.K_v, self.alpha, self.B_v)
        w = ctl.omega1_unit(v, self.D1)
        e = p - w
        return v, w, e, w1 / d, de / d   # v, w(p), e(p), dw/dp, de/dp

    def residual_jac(self, lam, p, I):
        """Scaled residual (N, 2m), Jacobian in (p, I) (N, 2m, 2m) and d residual / d lambda."""
        m = self.m
        v, w, e, dw, de = self._w_e(p)
        Lam = self.Lam
        s2 = ctl.d_omega2_dI(lam, I, Lam, self.D2, self.k_p) / Lam   # d omega2 / d(Lambda I)
        u = self.c.V_star + self.D1 * w - ctl.omega2(lam, I, Lam, self.D2, self.k_p)
        sig = ctl.sigma(lam, self.K_I, self.D_I)
        dsig = ctl.d_sigma(lam, self.D_I)
        F1 = e - sig + Lam * I
        F2 = Lam * (I - u @ self.A_u.T - self.b)
        N = lam.shape[0]
        J = np.zeros((N, 2 * m, 2 * m))
        ii = np.arange(m)
        J[:, ii, ii] = de
        J[:, ii, m + ii] = Lam
        LA = Lam[:, None] * self.A_u                          # Lambda A_u
        J[:, m:, :m] = -LA[None] * (self.D1 * dw)[:, None, :]
        J[:, m:, m:] = LA[None] * (s2 * Lam)[:, None, :]
        J[:, m + ii, m + ii] += Lam
        dF = np.zeros((N, 2 * m, m))
        dF[:, ii, ii] = -dsig
        dF[:, m:, :] = -LA[None] * s2[:, None, :]
        return np.concatenate([F1, F2], axis=1), J, dF, (v, u)

    # --- solve -----------------------------------------------------------------------------------
    def solve(self, lam: np.ndarray, tol: float = 1e-11, max_iter: int = 60,
              guess: tuple[np.ndarray, np.ndarray] | None = None, sensitivity: bool = True,
              continuation_from: np.ndarray | None = None, steps: int = 16) -> FastSolution:
        """h(lambda) at the rows of ``lam`` (N, m); ``continuation_from`` is a lambda (m,) with a
        known easy solution (the equilibrium) used to retry points that fail."""
        lam = np.atleast_2d(np.asarray(lam, float))
        N, m = lam.shape
        if guess is None:
            p = np.zeros((N, m))
            I = np.tile(self.A_u @ np.full(m, self.c.V_star) + self.b, (N, 1))
        else:
            p, I = (np.array(g, float, copy=True) for g in guess)
        p, I, r = self._newton(lam, p, I, tol, max_iter)
        bad = ~(r <= tol)
        if bad.any() and continuation_from is not None:
            p, I, r = self._continue(lam, p, I, r, bad, np.asarray(continuation_from, float), tol,
                                     max_iter, steps)
        F, J, dF, (v, u) = self.residual_jac(lam, p, I)
        out = FastSolution(lam=lam, p=p, v=v, I_G=I, u=u, residual=r, converged=r <= tol)
        if sensitivity:
            dx = -np.linalg.solve(J, dF)                      # (N, 2m, m)
            out.dI_dlam = dx[:, m:, :]
        return out

    def _newton(self, lam, p, I, tol, max_iter):
        m = self.m
        F, J, _, _ = self.residual_jac(lam, p, I)
        r = np.max(np.abs(F), axis=1)
        for _ in range(max_iter):
            act = r > tol
            if not act.any():
                break
            a = np.flatnonzero(act)
            try:
                dx = -np.linalg.solve(J[a], F[a][..., None])[..., 0]
            except np.linalg.LinAlgError:  # a singular point: least squares, point by point
                dx = -np.stack([np.linalg.lstsq(J[i], F[i], rcond=None)[0] for i in a])
            f0 = np.sum(F[a] ** 2, axis=1)
            step = np.ones(a.size)
            pending = np.ones(a.size, bool)
            pn, In, Fn = p[a].copy(), I[a].copy(), F[a].copy()
            for _ in range(30):
                k = np.flatnonzero(pending)
                tp = p[a][k] + step[k, None] * dx[k, :m]
                tI = I[a][k] + step[k, None] * dx[k, m:]
                Ft, _, _, _ = self.residual_jac(lam[a][k], tp, tI)
                ok = np.sum(Ft ** 2, axis=1) <= (1 - 1e-4 * step[k]) * f0[k]
                ok |= step[k] < 1e-8
                kk = k[ok]
                pn[kk], In[kk], Fn[kk] = tp[ok], tI[ok], Ft[ok]
                pending[kk] = False
                step[k[~ok]] *= 0.5
                if not pending.any():
                    break
            p[a], I[a] = pn, In
            F2, J2, _, _ = self.residual_jac(lam[a], p[a], I[a])
            F[a], J[a] = F2, J2
            r[a] = np.max(np.abs(F2), axis=1)
        return p, I, r

    def _continue(self, lam, p, I, r, bad, lam0, tol, max_iter, steps):
        idx = np.flatnonzero(bad)
        L0 = np.broadcast_to(lam0, (idx.size, lam.shape[1]))
        pc = np.zeros((idx.size, self.m))
        Ic = np.tile(self.A_u @ np.full(self.m, self.c.V_star) + self.b, (idx.size, 1))
        for s in np.linspace(0.0, 1.0, steps + 1):
            Ls = L0 + s * (lam[idx] - L0)
            pc, Ic, rc = self._newton(Ls, pc, Ic, tol, max_iter)
        better = rc < r[idx]
        p[idx[better]], I[idx[better]], r[idx[better]] = pc[better], Ic[better], rc[better]
        return p, I, r

    # --- full state ------------------------------------------------------------------------------
    def full_state(self, sol: FastSolution, k: int) -> np.ndarray:
        """Full model state at point ``k``: fast states from h, lambda from the point, zeta = 0."""
        mdl = self.model
        lay, net = mdl.layout, mdl.net
        y = np.zeros(lay.n)
        d = self.dgs
        I = sol.I_G[k]
        y[lay.I_G.start + d] = I
        u = sol.u[k]
        iRG = 1.0 / net.R_dg[d]
        rhs = np.asarray(self._bG.T @ (iRG * u)).ravel() - mdl.op.I_bus[self._bus_idx]
        V = self._Ylu.solve(rhs)
        y[lay.V_N.start + self._bus_idx] = V
        lines = np.flatnonzero(mdl.op.line_on)
        y[lay.I_E.start + lines] = -(self._bE @ V) / net.R_line[lines]
        y[lay.v.start + d] = sol.v[k]
        y[lay.lam.start + d] = sol.lam[k]
        return y
