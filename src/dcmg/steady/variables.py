"""The steady-state solve's unknowns: the nested family's well-conditioned variable ``p`` in place of
the inner integrator state ``v`` (:func:`p_map`, :func:`v_of_p`), and the model's right-hand side
scaled row by row with the unknowns in p.u. (:class:`ScaledSystem`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..components import converter
from ..controllers import CONTROLLERS
from ..controllers import nested_functions as ctl
from ..model import Model


def p_map(v, c, K_v, alpha, B_v):
    g = ctl.gamma(v, alpha, c.b, c.v_pos, c.v_neg) + B_v * v
    return ctl.omega1_unit(v, c.D1) + g / K_v


def p_map_derivative(v, c, K_v, alpha, B_v):
    w1 = ctl.d_omega1(v, c.D1) / c.D1
    dg = ctl.d_gamma(v, alpha, c.b, c.v_pos, c.v_neg) + B_v
    return w1 + dg / K_v, w1, dg / K_v


def p_of_v(v: np.ndarray, c) -> np.ndarray:
    """``p = tanh(v / D1) + (rho(v) + B_v) v / K_v`` per DG."""
    return p_map(v, c, c.K_v, c.alpha, c.B_v)


def v_of_p(p: np.ndarray, c, idx=None) -> np.ndarray:
    """Invert :func:`p_of_v` (vectorized safeguarded Newton on a bracket; ``idx`` selects DGs)."""
    sel = slice(None) if idx is None else idx
    K_v, alpha, B_v, D1 = c.K_v[sel], c.alpha[sel], c.B_v[sel], c.D1[sel]
    cc = SubsetController(c, D1)
    p = np.asarray(p, float)
    lo = -np.ones_like(p)
    hi = np.ones_like(p)
    for _ in range(2000):
        bad = p_map(lo, cc, K_v, alpha, B_v) > p
        if not bad.any():
            break
        lo[bad] *= 4.0
    for _ in range(2000):
        bad = p_map(hi, cc, K_v, alpha, B_v) < p
        if not bad.any():
            break
        hi[bad] *= 4.0
    v = np.clip(D1 * np.arctanh(np.clip(p, -0.999999, 0.999999)), lo, hi)
    f_prev = np.full_like(p, np.inf)
    for _ in range(200):
        f = p_map(v, cc, K_v, alpha, B_v) - p
        lo = np.where(f < 0, v, lo)
        hi = np.where(f > 0, v, hi)
        d, _, _ = p_map_derivative(v, cc, K_v, alpha, B_v)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = f / d
        vn = v - step
        mid = np.where(lo * hi > 0, np.sign(hi) * np.sqrt(np.abs(lo * hi)), 0.5 * (lo + hi))
        # bisect when Newton leaves the bracket or stalls (a Newton cycle across the steep knee of
        # the leakage: |f| not halved since the previous step)
        out = ~np.isfinite(vn) | (vn <= lo) | (vn >= hi) | (np.abs(f) > 0.5 * f_prev)
        f_prev = np.abs(f)
        vn = np.where(out, mid, vn)
        # converged: residual at rounding level, bracket collapsed, or a Newton step below the
        # rounding of v (the residual's own rounding error grows with |gamma(v)| / K_v)
        done = ((np.abs(f) <= 4e-16 * (1.0 + np.abs(p))) | (hi - lo <= 1e-15 * np.abs(v))
                | (np.abs(step) <= 1e-15 * np.abs(v)))
        v = np.where(done, v, vn)
        if done.all():
            break
    return v


class SubsetController:
    """Controller view with a DG subset's D1 (scalar fields shared)."""

    def __init__(self, c, D1):
        self.D1, self.b, self.v_pos, self.v_neg = D1, c.b, c.v_pos, c.v_neg


class ScaledSystem:
    """Scaled residual and Jacobian over the free states, with v replaced by p on the DGs of the
    nested family, and the redundant rows of conserved sums replaced by the sums themselves."""

    def __init__(self, model: Model):
        self.m = m = model
        lay, net, c = m.layout, m.net, m.ctrl
        self.free = free = ~m.held
        n = lay.n
        I_ref = float(np.mean(net.I_rated))
        row = np.ones(n)
        col = np.ones(n)
        row[lay.I_G] = net.L_dg / net.V_n
        row[lay.I_E] = net.L_line / net.V_n
        row[lay.V_N] = net.C / I_ref
        col[lay.I_G] = net.I_rated
        col[lay.I_E] = I_ref
        col[lay.V_N] = net.V_n
        if lay.n_cv:                     # averaged converters: p.u. of volts and amperes
            conv = net.converter
            for b, (r, k) in converter.solve_scales(conv, net.I_rated[conv.idx],
                                                    net.V_n).items():
                row[lay.slice(b)], col[lay.slice(b)] = r, k
        for name, idx in c.groups.items():
            r, k = CONTROLLERS[name].row_scale(c, idx, net)
            for q, st in enumerate(CONTROLLERS[name].state_names):
                o = lay.offsets[st]
                row[o + idx] = r[q]
                col[o + idx] = k[q]
        self.row, self.col = row[free], col[free]
        self.vmask = np.zeros(n, bool)
        fam = c.nested_family
        if fam.any():                    # the nested family's v is solved for in p
            self.vmask[lay.v.start + np.flatnonzero(fam)] = True
            self.v_dg = np.flatnonzero(free[lay.v] & fam)
        else:
            self.v_dg = np.zeros(0, int)
        self.vmask_f = self.vmask[free]
        self.names = np.array(lay.names(net, c))[free]
        # conserved sums: (position of the replaced row among the free states, columns, weights)
        pos = np.full(n, -1)
        pos[free] = np.arange(int(free.sum()))
        self.inv = []
        for r0, cols, w in m.invariants:
            wz = w * col[cols]
            self.inv.append((int(pos[r0]), pos[cols], wz / np.sum(np.abs(wz))))

    def state(self, z: np.ndarray) -> np.ndarray:
        y = np.zeros(self.m.layout.n)
        x = z * self.col
        yf = x.copy()
        if self.v_dg.size:
            yf[self.vmask_f] = v_of_p(x[self.vmask_f], self.m.ctrl, self.v_dg)
        y[self.free] = yf
        return y

    def z_of_state(self, y: np.ndarray) -> np.ndarray:
        x = y[self.free].copy()
        if self.v_dg.size:
            vv = y[self.m.layout.v][self.v_dg]
            c = self.m.ctrl
            x[self.vmask_f] = p_map(vv, SubsetController(c, c.D1[self.v_dg]), c.K_v[self.v_dg],
                                   c.alpha[self.v_dg], c.B_v[self.v_dg])
        return x / self.col

    def _pin(self, F: np.ndarray, z: np.ndarray) -> np.ndarray:
        for r, cols, w in self.inv:
            F[r] = float(w @ z[cols])
        return F

    def fun(self, z: np.ndarray) -> np.ndarray:
        """Scaled residual only."""
        return self._pin(self.m.rhs(0.0, self.state(z))[self.free] * self.row, z)

    def fun_jac(self, z: np.ndarray):
        y = self.state(z)
        m = self.m
        F = self._pin(m.rhs(0.0, y)[self.free] * self.row, z)
        J = m.jac(0.0, y)[self.free][:, self.free]
        dydx = np.ones(self.free.sum())
        if self.v_dg.size:
            c = m.ctrl
            vv = y[m.layout.v][self.v_dg]
            d, _, _ = p_map_derivative(vv, SubsetController(c, c.D1[self.v_dg]), c.K_v[self.v_dg],
                                       c.alpha[self.v_dg], c.B_v[self.v_dg])
            dydx[self.vmask_f] = 1.0 / d
        J = sp.diags(self.row) @ J @ sp.diags(dydx * self.col)
        if self.inv:
            nf = F.size
            keep = np.ones(nf)
            rr, cc, vv = [], [], []
            for r, cols, w in self.inv:
                keep[r] = 0.0
                rr.append(np.full(cols.size, r))
                cc.append(cols)
                vv.append(w)
            R = sp.csr_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))),
                              shape=(nf, nf))
            J = sp.diags(keep) @ J + R
        return F, J
