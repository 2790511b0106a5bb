"""Quasi-steady state h(lambda) of the fast subsystem and its sensitivity dh/dlambda.

The fast subsystem (paper eqs. a-d, with B_v) for frozen lambda is solved in reduced form. With
linear loads the network part of its steady state is linear: with
``Y = beta_E^T R_E^-1 beta_E + beta_G^T R_G^-1 beta_G + G`` (the bus admittance seen with the DG
filters), ``I_G = A_u u + b`` where
``A_u = R_G^-1 - R_G^-1 beta_G Y^-1 beta_G^T R_G^-1`` and ``b = R_G^-1 beta_G Y^-1 I_cte``
(one sparse factorization of Y). What remains per DG are the unknowns ``(p, I_G)``, p being the
well-conditioned substitute for v of :mod:`dcmg.steady`::

    e(p) - sigma(lambda) + Lambda I_G = 0                      (v-equation, p.u.)
    Lambda (I_G - A_u u - b) = 0,  u = V* + D1 w(p) - D2 tanh(k_p (Lambda I_G - lambda))

With constant-power loads (:mod:`dcmg.components.loads`) the network part is nonlinear and the energized
bus voltages ``V`` join the unknowns, with ``R_G I_G = u - beta_G V`` in place of the affine map and
KCL at every bus, ``Y_net V + I_cte + I_P(V) = beta_G^T I_G`` (``Y_net`` without the DG filters).
It is solved by damped Newton with the analytic Jacobian, vectorized over many lambda points at
once; points that fail are retried by continuation along the straight path from the equilibrium
lambda. ``dh/dlambda`` follows from the implicit function theorem with one (batched) linear solve.
A point whose scaled residual stays above the tolerance is reported as not converged.

Averaged converters (:mod:`dcmg.components.converter`) do not change h: at a steady state their inner loops'
integral action makes the output equal the set-point, so the reduced equations are those of the
zero-order model; their states are filled in from it (:meth:`FastSubsystem.full_state`). A point
where a converter would need a duty cycle beyond its limits has no such steady state and is
reported as not converged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..components.loads import W_P, cpl_current, d_cpl_current
from ..controllers import nested_functions as ctl
from ..model import Model
from .network import network_steady_state
from .variables import SubsetController, p_map, p_map_derivative, v_of_p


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
    V: np.ndarray | None = None         # (N, n_bus energized) bus voltages, with constant power
    duty_ok: np.ndarray | None = None   # (N,) every averaged converter's duty cycle within limits


class FastSubsystem:
    """Reduced fast subsystem of ``model`` (its operating state; connected DGs only).

    Parameters
    ----------
    model : Model
        Any model of the grid; only its network, controller and operating state are used.
    """

    def __init__(self, model: Model, start: np.ndarray | None = None):
        self.model = model
        self._start = None if start is None else np.asarray(start, float)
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
        #: the energized buses and the incidence matrices of the connected lines and DGs (what a
        #: verified reduction of the network rebuilds: dcmg.analysis.proof)
        self.bus_idx, self.beta_E, self.beta_G = kb, bE, bG
        self.Lam = 1.0 / net.I_rated[d]
        self.c = c
        sub = lambda a: np.asarray(a)[d]  # noqa: E731
        self.K_v, self.alpha, self.B_v = sub(c.K_v), sub(c.alpha), sub(c.B_v)
        self.D1, self.D2, self.k_p = sub(c.D1), sub(c.D2), sub(c.k_p)
        self.K_I, self.D_I = sub(c.K_I), sub(c.D_I)
        self._sub = SubsetController(c, self.D1)
        # constant-power loads: the network part is not affine in u; the bus voltages join the
        # unknowns (KCL at every energized bus, scaled by the mean rating)
        q = np.flatnonzero((op.P_on != 0) & op.load_on)
        self.cpl = bool(q.size)
        self.nb = kb.size if self.cpl else 0
        self.nx = 2 * self.m + self.nb
        if self.cpl:
            pos = np.full(net.n_bus, -1)
            pos[kb] = np.arange(kb.size)
            self._Q = np.zeros((q.size, kb.size))
            self._Q[np.arange(q.size), pos[net.load_bus[q]]] = 1.0
            self._q_P, self._q_VP = op.P_on[q], net.V_P_load[q]
            self._q_w = W_P * self._q_VP
            self._Ynet = (bE.T @ sp.diags(iRE) @ bE + sp.diags(op.G_bus[kb])).toarray()
            self._bGd = np.asarray(bG.todense())
            self._iRG = iRG
            self._Ib = op.I_bus[kb]
            self._Iref = float(np.mean(net.I_rated[d]))

    # --- maps ------------------------------------------------------------------------------------
    def _w_e(self, p):
        v = v_of_p(p, self.c, self.dgs)
        d, w1, de = p_map_derivative(v, self._sub, self.K_v, self.alpha, self.B_v)
        w = ctl.omega1_unit(v, self.D1)
        e = p - w
        return v, w, e, w1 / d, de / d   # v, w(p), e(p), dw/dp, de/dp

    def residual_jac(self, lam, x):
        """Scaled residual (N, n_x), Jacobian in the unknowns x = (p, I_G[, V]) (N, n_x, n_x),
        d residual / d lambda (N, n_x, m), and (v, u)."""
        m = self.m
        p, I = x[:, :m], x[:, m:2 * m]
        v, w, e, dw, de = self._w_e(p)
        Lam = self.Lam
        s2 = ctl.d_omega2_dI(lam, I, Lam, self.D2, self.k_p) / Lam   # d omega2 / d(Lambda I)
        u = self.c.V_star + self.D1 * w - ctl.omega2(lam, I, Lam, self.D2, self.k_p)
        sig = ctl.sigma(lam, self.K_I, self.D_I)
        dsig = ctl.d_sigma(lam, self.D_I)
        F1 = e - sig + Lam * I
        N, nx = lam.shape[0], self.nx
        J = np.zeros((N, nx, nx))
        dF = np.zeros((N, nx, m))
        ii = np.arange(m)
        J[:, ii, ii] = de
        J[:, ii, m + ii] = Lam
        dF[:, ii, ii] = -dsig
        if not self.cpl:
            F2 = Lam * (I - u @ self.A_u.T - self.b)
            LA = Lam[:, None] * self.A_u                          # Lambda A_u
            J[:, m:, :m] = -LA[None] * (self.D1 * dw)[:, None, :]
            J[:, m:, m:] = LA[None] * (s2 * Lam)[:, None, :]
            J[:, m + ii, m + ii] += Lam
            dF[:, m:, :] = -LA[None] * s2[:, None, :]
            return np.concatenate([F1, F2], axis=1), J, dF, (v, u)
        # constant-power loads: the bus voltages are unknowns too (KCL at every bus)
        V = x[:, 2 * m:]
        iR, bG, Q, Iref = self._iRG, self._bGd, self._Q, self._Iref
        F2 = Lam * (I - iR * (u - V @ bG.T))
        Vq = V @ Q.T                                              # (N, n_q) the loads' buses
        Iq = cpl_current(Vq, self._q_P, self._q_VP, self._q_w)
        dIq = d_cpl_current(Vq, self._q_P, self._q_VP, self._q_w)
        F3 = (V @ self._Ynet.T + self._Ib + Iq @ Q - I @ bG) / Iref
        kk = 2 * m + np.arange(self.nb)
        J[:, m + ii, ii] = -Lam * iR * self.D1 * dw
        J[:, m + ii, m + ii] = Lam * (1.0 + iR * s2 * Lam)
        J[:, m:2 * m, 2 * m:] = (Lam * iR)[:, None] * bG
        J[:, 2 * m:, m:2 * m] = -bG.T / Iref
        J[:, 2 * m:, 2 * m:] = self._Ynet / Iref
        J[:, kk, kk] += (dIq @ Q) / Iref
        dF[:, m + ii, ii] = -Lam * iR * s2
        return np.concatenate([F1, F2, F3], axis=1), J, dF, (v, u)

    # --- solve -----------------------------------------------------------------------------------
    def _guess(self, N: int, from_start: bool = False) -> np.ndarray:
        """The start of Newton: p = 0 and the network's steady state under u = V*; with constant
        power, ``from_start`` and a ``start`` state (the equilibrium), that state instead: the
        continuation from the equilibrium's lambda then starts at its solution."""
        if not self.cpl:
            I0 = self.A_u @ np.full(self.m, self.c.V_star) + self.b
            return np.tile(np.concatenate([np.zeros(self.m), I0]), (N, 1))
        mdl = self.model
        lay = mdl.layout
        if from_start and self._start is not None:     # a closed-loop state (the equilibrium)
            y = self._start
            p0 = p_map(y[lay.v][self.dgs], self._sub, self.K_v, self.alpha, self.B_v)
        else:
            y = network_steady_state(Model(mdl.net, mdl.ctrl, mdl.op.replace(control_on=False)))
            p0 = np.zeros(self.m)
        x0 = np.concatenate([p0, y[lay.I_G][self.dgs], y[lay.V_N][self._bus_idx]])
        return np.tile(x0, (N, 1))

    def solve(self, lam: np.ndarray, tol: float = 1e-11, max_iter: int = 60,
              guess: np.ndarray | None = None, sensitivity: bool = True,
              continuation_from: np.ndarray | None = None, steps: int = 16) -> FastSolution:
        """h(lambda) at the rows of ``lam`` (N, m); ``continuation_from`` is a lambda (m,) with a
        known easy solution (the equilibrium) used to retry points that fail; ``guess``: start
        values of the unknowns (N, n_x)."""
        lam = np.atleast_2d(np.asarray(lam, float))
        N, m = lam.shape
        x = self._guess(N) if guess is None else np.array(guess, float, copy=True)
        x, r = self._newton(lam, x, tol, max_iter)
        bad = ~(r <= tol)
        if bad.any() and continuation_from is not None:
            x, r = self._continue(lam, x, r, bad, np.asarray(continuation_from, float), tol,
                                  max_iter, steps)
        F, J, dF, (v, u) = self.residual_jac(lam, x)
        ok = r <= tol
        conv = self.model.net.converter
        sel = np.flatnonzero(conv.averaged[self.dgs] & conv.limited[self.dgs])
        duty_ok = None
        if sel.size:             # a converter that would need a duty cycle beyond its limits
            st = conv.steady(x[:, m + sel], u[:, sel], self.dgs[sel])
            duty_ok = np.all(st["feasible"], axis=1)
            ok &= duty_ok
        out = FastSolution(lam=lam, p=x[:, :m], v=v, I_G=x[:, m:2 * m], u=u, residual=r,
                           converged=ok, V=x[:, 2 * m:] if self.cpl else None, duty_ok=duty_ok)
        if sensitivity:
            dx = -np.linalg.solve(J, dF)                      # (N, n_x, m)
            out.dI_dlam = dx[:, m:2 * m, :]
        return out

    def _newton(self, lam, x, tol, max_iter):
        """Damped Newton per point; a point stops when it converges or stagnates (its residual not
        reduced by 10 % over the last 4 iterations, from the 8th on: no root nearby)."""
        F, J, _, _ = self.residual_jac(lam, x)
        r = np.max(np.abs(F), axis=1)
        hist = [r.copy()]
        stalled = np.zeros(r.size, bool)
        for it in range(max_iter):
            if it >= 8:
                stalled |= r > 0.9 * hist[-5]
            act = (r > tol) & ~stalled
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
            xn, Fn = x[a].copy(), F[a].copy()
            for _ in range(30):
                k = np.flatnonzero(pending)
                tx = x[a][k] + step[k, None] * dx[k]
                Ft, _, _, _ = self.residual_jac(lam[a][k], tx)
                ok = np.sum(Ft ** 2, axis=1) <= (1 - 1e-4 * step[k]) * f0[k]
                ok |= step[k] < 1e-8
                kk = k[ok]
                xn[kk], Fn[kk] = tx[ok], Ft[ok]
                pending[kk] = False
                step[k[~ok]] *= 0.5
                if not pending.any():
                    break
            x[a] = xn
            F2, J2, _, _ = self.residual_jac(lam[a], x[a])
            F[a], J[a] = F2, J2
            r[a] = np.max(np.abs(F2), axis=1)
            hist.append(r.copy())
        return x, r

    def _continue(self, lam, x, r, bad, lam0, tol, max_iter, steps):
        idx = np.flatnonzero(bad)
        L0 = np.broadcast_to(lam0, (idx.size, lam.shape[1]))
        xc = self._guess(idx.size, from_start=True)
        rc = np.full(idx.size, np.inf)
        alive = np.ones(idx.size, bool)         # a point whose path breaks off is not pursued
        for s in np.linspace(0.0, 1.0, steps + 1):
            a = np.flatnonzero(alive)
            if not a.size:
                break
            Ls = L0[a] + s * (lam[idx[a]] - L0[a])
            xc[a], rc[a] = self._newton(Ls, xc[a], tol, max_iter)
            alive[a] = rc[a] <= tol
        better = rc < r[idx]
        x[idx[better]], r[idx[better]] = xc[better], rc[better]
        return x, r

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
        if sol.V is not None:
            V = sol.V[k]
        else:
            rhs = np.asarray(self._bG.T @ (iRG * u)).ravel() - mdl.op.I_bus[self._bus_idx]
            V = self._Ylu.solve(rhs)
        y[lay.V_N.start + self._bus_idx] = V
        lines = np.flatnonzero(mdl.op.line_on)
        y[lay.I_E.start + lines] = -(self._bE @ V) / net.R_line[lines]
        y[lay.v.start + d] = sol.v[k]
        y[lay.lam.start + d] = sol.lam[k]
        return mdl.converter_steady(y)

    def duty(self, sol: FastSolution) -> np.ndarray:
        """(N, n_cv) the duty cycles the averaged converters need at the quasi-steady states
        (columns: the connected DGs with the averaged model); NaN where not converged."""
        conv = self.model.net.converter
        sel = np.flatnonzero(conv.averaged[self.dgs])       # among the connected DGs
        if not sel.size:
            return np.zeros((sol.lam.shape[0], 0))
        st = conv.steady(sol.I_G[:, sel], sol.u[:, sel], self.dgs[sel])
        return np.where(sol.converged[:, None], st["duty"], np.nan)
