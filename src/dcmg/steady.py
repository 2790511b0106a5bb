"""Steady state of the closed loop: a Newton-type solve of the full model (not a long simulation).

Part of the numerical core (the simulation starts from these states); the public
:func:`dcmg.equilibrium` wraps it in a result object (:mod:`dcmg.analysis.equilibrium`).

The inner integrator state v is a bad unknown: with ``alpha = 1e-11`` and ``B_v = 1e-5`` a saturated
DG sits at ``v`` of order 1e5-1e7 where ``tanh(v / D1)`` is flat in floating point, so the Jacobian in
v is numerically singular. We solve in a well-conditioned variable instead::

    p = tanh(v / D1) + gamma_B(v) / K_v,        gamma_B(v) = (rho(v) + B_v) v

``p`` is strictly increasing in v (both terms are), ranges over the real line when ``alpha + B_v > 0``,
and carries the two things the equilibrium needs with bounded derivatives: the converter output
``w = tanh(v / D1)`` (inside the band) and the integration error ``e = gamma_B(v) / K_v`` (in
saturation). At an equilibrium the v-equation reads ``e(p) = sigma(lambda) - Lambda I_G``. v is
recovered from p by a safeguarded scalar Newton solve per DG.

The residual is the model's right-hand side scaled row by row (inertias and p.u. bases), the unknowns
are scaled to p.u., and the solve is ``scipy.optimize.root`` (Powell hybrid, MINPACK) with the analytic
Jacobian chained through ``dv/dp``; Levenberg-Marquardt is the fallback. The reported ``residual`` is
the max abs of the unscaled right-hand side at the returned state.

Conserved sums: controllers whose integrators only exchange differences with their neighbours
(the predecessor's zeta, the secondary control's observer and current integrator) conserve a
weighted sum of those states; the equilibrium is then a manifold parametrized by the sums. Each
controller declares them (:meth:`ControllerType.invariants`) and the solve replaces one redundant
equation per sum by the sum's value from a start at rest (zero).

Uniqueness: when the scaled Jacobian is singular to working precision the equilibrium is a manifold,
not a point (``B_v = 0`` leaves the common mode of v free, ``B_zeta = 0`` that of zeta): we raise
:class:`~dcmg.errors.NonUniqueEquilibrium` naming the free direction instead of returning a point.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import control as ctl
from .case import Case
from .controllers import CONTROLLERS
from .errors import ModelError, NonUniqueEquilibrium, SolverError
from .events import normal_operation
from .loads import drawn_power
from .model import Model

#: relative singular-value threshold below which the Jacobian counts as singular: the equilibrium is
#: declared non-unique when a leakage that pins a common mode is zero, ill-conditioned otherwise
SINGULAR_RTOL = 1e-11
#: below this the Jacobian is singular to working precision whatever the leakages
SINGULAR_EXACT = 1e-15
#: leakage coefficients up to this value pin v only by "alpha-sized terms" (docs/model.md)
ALPHA_WEAK = 1e-6
#: above this many unknowns the solve and the uniqueness test use sparse linear algebra
DENSE_MAX = 600


def network_steady_state(model: Model) -> np.ndarray:
    """Steady state of the network with the controller inactive (``u = V*``).

    Without constant-power loads the network is linear: ``A y + c = 0`` over the states that are
    not held (controller states are zero). With them, the steady state is continued along
    :func:`power_homotopy` from ``s = 0`` (each constant-power part replaced by its conductance at
    V_n: a linear network) to ``s = 1`` (:func:`continue_power`), which selects the high-voltage
    (operable) solution; raises :class:`SolverError` when the branch ends before ``s = 1`` (the
    loads exceed the network's loadability limit).
    """
    if model.op.control_on:
        raise ModelError("network_steady_state needs a model with the controller inactive")
    cpl = has_constant_power(model)
    m0 = power_homotopy(model, 0.0) if cpl else model
    free = ~m0.held
    y = np.zeros(m0.layout.n)
    A = m0.A.tocsc()[free][:, free]
    y[free] = spla.spsolve(A.tocsc(), -m0.c[free])
    if not cpl:
        if not has_duty_limits(model):
            return y
        y1 = _solve_network(model, y)    # the linear solve took the duty-cycle clip as identity
        if y1 is None:
            raise SolverError("no steady state of the network with the controller inactive "
                              "(u = V*): a converter's duty cycle would have to leave its limits "
                              "(converter.d_min, converter.d_max)")
        return y1
    s, y1, done = continue_power(model, y, 1.0, _solve_network, h0=1.0, model_at=power_homotopy)
    if not done:
        raise SolverError(
            "no steady state of the network with the controller inactive (u = V*): continued "
            "from the loads' equivalent conductance at V_n towards their constant power, the "
            f"solution branch ends at s = {s:.4g} (the loads exceed the loadability limit with "
            "u = V*)")
    return y1


def has_constant_power(model) -> bool:
    """Whether ``model`` has a connected load with a constant-power part."""
    return getattr(model, "_Qi", np.zeros((2, 0))).shape[1] > 0


def has_duty_limits(model: Model) -> bool:
    """Whether ``model`` has a connected averaged converter with a duty-cycle limit."""
    conv = model.net.converter
    cv = conv.idx
    return bool(np.any(conv.limited[cv] & model.op.dg_on[cv]))


def scaled_power(model: Model, s: float) -> Model:
    """``model`` with every load's constant power multiplied by ``s``."""
    return Model(model.net, model.ctrl, model.op.replace(P_load=s * model.op.P_load))


def power_homotopy(model: Model, s: float) -> Model:
    """``model`` with each constant-power part ``P`` replaced by ``(1 - s)`` of its conductance at
    V_n, ``P / V_n^2``, plus ``s P`` of constant power: a linear network at ``s = 0`` with the same
    demand at V_n, the model itself at ``s = 1``."""
    op = model.op
    G = op.G_load + (1.0 - s) * op.P_load / model.net.V_n**2
    return Model(model.net, model.ctrl, op.replace(G_load=G, P_load=s * op.P_load))


def _solve_network(model: Model, y0: np.ndarray, tol: float = 1e-10) -> np.ndarray | None:
    """Newton on the free states of a model from ``y0`` (no uniqueness test); None when it
    fails."""
    sysm = ScaledSystem(model)
    z = sysm.z_of_state(y0)
    try:
        with np.errstate(all="ignore"):
            F, J = sysm.fun_jac(z)
            r0 = r = float(np.max(np.abs(F), initial=0.0))
            for _ in range(15):        # plain Newton: from a close guess it converges fast, and a
                if not r > tol:        # failure (at a fold) must be cheap
                    break
                z = z - spla.splu(J.tocsc()).solve(F)
                F, J = sysm.fun_jac(z)
                r = float(np.max(np.abs(F)))
                if not r < 10.0 * r0:
                    return None
    except (RuntimeError, ValueError, ArithmeticError):     # a singular Jacobian (at a fold)
        return None
    return sysm.state(z) if np.isfinite(r) and r <= tol else None


def continue_power(model: Model, y0: np.ndarray, s_end: float, solve, s0: float = 0.0,
                   h0: float = 0.25, rel_tol: float = 1e-4, dv_max: float = 0.05,
                   fallback=None, leap: float = 0.0, info: dict | None = None,
                   model_at=scaled_power, stop=None):
    """Natural-parameter continuation of a steady state in the scale ``s`` of every load's
    constant power, from ``(s0, y0)`` towards ``s_end``.

    ``model_at(model, s)`` builds the model at ``s`` (:func:`scaled_power`, or
    :func:`power_homotopy` from linear loads) and ``solve(model_at_s, y_guess)`` returns the
    steady state or None. A step is accepted when the
    solve converges and no bus voltage moves by more than ``dv_max V_n`` (a larger jump means the
    solve left the branch); the step halves on failure and grows after success. ``fallback``, a
    more robust (slower) solve with the same signature, is tried once the step has become small,
    before a failure counts: a kink of the branch (a DG entering saturation) can stop a plain
    Newton where the branch goes on. Where the branch seems to end, ``leap > 0`` tries
    ``fallback`` once at ``s (1 + leap)``: next to a DG deep in saturation with a tiny alpha every
    solve can stall in a narrow band of ``s`` on a branch that goes on, and a point beyond the band
    within ``dv_max`` of the last one continues the branch (the leaps are counted in
    ``info["leaps"]``). ``stop(model_at_s, y)``, when given, ends the branch at the first point
    where it is true (a constant-power load leaving its regime, :func:`constant_power_loads`):
    such a point is refused like a failed solve, so the end is located to ``rel_tol`` as well,
    and ``info["stopped"]`` tells whether the last refusal was the predicate's (no leap is tried
    then). Returns ``(s, y, reached)``: the last point on the branch and whether it is
    ``s_end``; when not, the branch ends (the loadability limit) within ``rel_tol s`` above ``s``
    (or, with leaps, between ``s`` and ``s (1 + leap)``).
    """
    lay, Vn = model.layout, model.net.V_n
    s, y, h = s0, y0, h0
    budget = 3                  # failed fallback solves allowed (each can be slow) per call
    info = {} if info is None else info
    info["stopped"] = False

    def accept(y1, ms):         # sets info["stopped"]: refused by the predicate
        ok = y1 is not None and np.all(np.isfinite(y1)) and \
            float(np.max(np.abs(y1[lay.V_N] - y[lay.V_N]), initial=0.0)) <= dv_max * Vn
        info["stopped"] = bool(ok and stop is not None and stop(ms, y1))
        return ok and not info["stopped"]

    while s < s_end:
        s1 = min(s + h, s_end)
        ms = model_at(model, s1)
        y1 = solve(ms, y)
        ok = accept(y1, ms)
        if not ok and not info["stopped"] and fallback is not None and budget > 0 \
                and h <= 1e-2 * max(s, 1e-3):
            y1 = fallback(ms, y)
            ok = accept(y1, ms)
            budget -= not ok
        if ok:
            s, y, h = s1, y1, min(2.0 * h, 4.0 * h0 * max(1.0, s1))
        else:
            h *= 0.5
            if h <= rel_tol * max(s, 1e-3):
                if leap > 0 and fallback is not None and budget > 0 and not info["stopped"] \
                        and s * (1 + leap) < s_end:
                    budget -= 1
                    s1 = s * (1 + leap)
                    ms = model_at(model, s1)
                    y1 = fallback(ms, y)
                    if accept(y1, ms):
                        s, y, h = s1, y1, h0
                        info["leaps"] = info.get("leaps", 0) + 1
                        continue
                return s, y, False
    return s, y, True


# --- the p <-> v map -----------------------------------------------------------------------------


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


# --- the solve -----------------------------------------------------------------------------------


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
            cv = conv.idx
            g = {k: v[cv] for k, v in conv.gains().items()}
            Ir = net.I_rated[cv]
            for b, r, k in (("i_L", conv.L_f[cv] / net.V_n, Ir), ("v_C", conv.C_f[cv] / Ir, net.V_n),
                            ("x_v", 1.0 / (g["K_iv"] * net.V_n), Ir),
                            ("x_c", 1.0 / (g["K_ic"] * Ir), net.V_n)):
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


def _initial_guess(model: Model) -> np.ndarray:
    """The network's steady state under ``u = V*``, and each controller's guess of its states
    from the load's share of the ratings."""
    net, c, op = model.net, model.ctrl, model.op
    y0 = network_steady_state(Model(net.zero_order(), c, op.replace(control_on=False)))
    lay = model.layout
    y = np.zeros(lay.n)
    y[:y0.size] = y0                 # the converters' states are filled in below
    on = op.dg_on
    s = y[lay.I_G][on].sum() / net.I_rated[on].sum()
    for name, idx in c.groups.items():
        x = CONTROLLERS[name].initial_states(c, idx, s)
        for q, st in enumerate(CONTROLLERS[name].state_names):
            y[lay.offsets[st] + idx] = np.where(on[idx], x[q], 0.0)
    return model.converter_steady(y)


def solve_equilibrium(model: Model, y0: np.ndarray | None = None, tol: float = 1e-9,
                      check_unique: bool = True, settle: bool = True) -> dict:
    """Solve ``rhs(y) = 0`` over the free states of ``model`` (``settle``: when Newton stalls,
    retry from the state the closed loop settles to, a time integration). ``check_unique``: the
    uniqueness tests and the certain-infeasibility test before the solve
    (:func:`_certainly_infeasible`), off for the internal solves on stand-in models (the
    continuation's linear start), whose answers are not the user's grid's.

    Returns a dict with ``y``, ``residual`` (max abs unscaled RHS), ``residual_scaled``,
    ``nfev``, ``method``, ``sigma_min`` (smallest singular value of the scaled Jacobian relative to
    the largest) and ``direction`` (names of the states in the weakest direction).
    """
    sysm = ScaledSystem(model)
    if check_unique:
        _structural_uniqueness(model)
        why = _certainly_infeasible(model)
        if why:
            raise SolverError(f"no equilibrium: {why}")
    y0 = _initial_guess(model) if y0 is None else np.asarray(y0, float)
    z0 = sysm.z_of_state(y0)
    solve = _newton_sparse if z0.size > DENSE_MAX else _root_dense
    z, r_scaled, nfev, method = solve(sysm, z0, tol)
    if not r_scaled <= tol and model.op.control_on and settle:
        # near the edge of feasibility (a set-point at the steep end of sigma, a DG deep in
        # saturation) Newton may stall: let the closed loop itself settle, then solve from there
        y1 = _settled_state(model, sysm.state(z) if np.all(np.isfinite(z)) else y0)
        if y1 is not None:
            z1, r1, n1, m1 = solve(sysm, sysm.z_of_state(y1), tol)
            nfev += n1
            if r1 < r_scaled or not np.isfinite(r_scaled):
                z, r_scaled, method = z1, r1, f"{m1} after time integration"
    y = sysm.state(z)
    res = float(np.max(np.abs(model.rhs(0.0, y)[sysm.free]))) if sysm.free.any() else 0.0
    if not (np.all(np.isfinite(y)) and np.isfinite(res) and np.isfinite(r_scaled)):
        names = np.array(model.layout.names(model.net))[~np.isfinite(y)]
        raise SolverError(
            "equilibrium solve overflowed: non-finite "
            + (f"states {', '.join(names[:4])}" if names.size else "residual")
            + " (check the parameters near their plausibility bounds)")
    if r_scaled > tol:
        raise SolverError(
            f"equilibrium solve did not converge: scaled residual {r_scaled:.3g} > {tol:g} "
            f"(max abs RHS {res:.3g}) after {nfev} evaluations" + _feasibility_hint(model))
    s_rel, direction, conditioning = 1.0, [], None
    if check_unique and z.size:
        _, J = sysm.fun_jac(z)
        if not np.all(np.isfinite(J.data)):
            raise SolverError("the Jacobian at the equilibrium is not finite (overflow): the "
                              "uniqueness of the equilibrium cannot be judged")
        s_rel, vec = _smallest_singular(J)
        if not np.isfinite(s_rel):
            raise SolverError("the smallest singular value of the Jacobian is not finite: the "
                              "uniqueness of the equilibrium cannot be judged")
        big = np.abs(vec) > 0.2 * np.abs(vec).max()
        direction = [str(nm) for nm in sysm.names[big]]
        if s_rel <= SINGULAR_RTOL:
            hint = _hint(direction, model)
            if hint is not None or s_rel <= SINGULAR_EXACT:
                raise NonUniqueEquilibrium(
                    "the equilibrium is not unique: the Jacobian is singular "
                    f"(sigma_min/sigma_max = {s_rel:.1e}) along "
                    f"{', '.join(direction)}; {hint or 'singular to working precision'}")
            conditioning = (f"ill-conditioned: sigma_min/sigma_max = {s_rel:.1e} along "
                            f"{', '.join(direction)} (small leakages B_v, B_zeta pin the common "
                            "modes only weakly; the states in that direction are known to about "
                            "residual / sigma_min)")
    return {"y": y, "residual": res, "residual_scaled": r_scaled, "nfev": nfev, "method": method,
            "sigma_min": float(s_rel), "direction": direction, "conditioning": conditioning}


def equilibrium_of(model: Model, tol: float = 1e-9, margin: bool = False) -> dict:
    """The equilibrium every analysis uses: :func:`solve_equilibrium`, or with constant-power loads
    the high-voltage branch of :func:`solve_equilibrium_cpl` (the same one wherever it is
    asked for: the start of a run, eigenvalues, the public equilibrium)."""
    if model.layout.n_cv:
        sol = _equilibrium_with_converters(model, tol, margin)
    elif has_constant_power(model):
        sol = solve_equilibrium_cpl(model, tol=tol, margin=margin)
    else:
        sol = solve_equilibrium(model, tol=tol)
    check_steady_state(model, sol["y"])
    return sol


def check_steady_state(model: Model, y: np.ndarray) -> None:
    """What every steady state of the grid obeys, checked before a solved one is used: finite
    states, and no bus above the highest DG output (the network is resistive at a steady state and
    its loads only draw current: a maximum principle). A violation is a SolverError naming the bus
    and the two voltages, never a result."""
    from .errors import SolverError

    if not np.all(np.isfinite(y)):
        raise SolverError("the equilibrium found is not finite: not a steady state")
    op, lay = model.op, model.layout
    if not (op.dg_on.any() and op.bus_on.any()):
        return
    u_max = float(np.max(model.u(y)[op.dg_on]))
    V = y[lay.V_N][op.bus_on]
    hi = float(np.max(V))
    if hi > u_max + 1e-6 * max(abs(u_max), 1.0):
        k = int(np.flatnonzero(op.bus_on)[int(np.argmax(V))])
        raise SolverError(
            f"the equilibrium found has bus {model.net.buses[k]} at {hi:.6g} V, above the highest "
            f"DG output {u_max:.6g} V: a resistive network whose loads draw current has no such "
            "steady state (the solve did not find a physical one)")


def _limit(x: float) -> str:
    return f"{x:g}" if np.isfinite(x) else "none"


def _equilibrium_with_converters(model: Model, tol: float, margin: bool) -> dict:
    """The equilibrium of a model with averaged converters: the zero-order model's (the converters
    are transparent at a steady state, docs/model.md, Converters) with their states filled in,
    provided every connected converter's duty cycle there is inside its limits; a Newton polish
    on the full model when the filled state's residual is not at the zero-order one's level."""
    m0 = Model(model.net.zero_order(), model.ctrl, model.op)
    sol = equilibrium_of(m0, tol=tol, margin=margin)
    lay, net = model.layout, model.net
    y = np.zeros(lay.n)
    y[:m0.layout.n] = sol["y"]
    conv = net.converter
    cv = conv.idx
    on = model.op.dg_on[cv]
    st = conv.steady(y[lay.I_G][cv], model.u(y)[cv])
    bad = np.flatnonzero(on & ~st["feasible"])
    if bad.size:
        q = int(bad[0])
        i = int(cv[q])
        raise SolverError(
            f"no equilibrium: at the zero-order equilibrium (the only candidate: an averaged "
            f"converter's output equals its set-point at a steady state) DG {net.dgs[i]}'s "
            f"converter would need a duty cycle of {float(st['duty'][q]):.5g}, outside its limits "
            f"[{_limit(conv.d_min[i])}, {_limit(conv.d_max[i])}] (converter.d_min, "
            "converter.d_max)")
    y = model.converter_steady(y)
    free = ~model.held
    res = float(np.max(np.abs(model.rhs(0.0, y)[free]), initial=0.0))
    out = dict(sol, y=y, residual=res)
    if res > 10.0 * max(sol["residual"], 1e-12):
        p = solve_equilibrium(model, y0=y, tol=tol, check_unique=False)
        out.update(y=p["y"], residual=p["residual"], residual_scaled=p["residual_scaled"])
    return out


#: the loadability search stops at this many times the constant power
LOADABILITY_MAX = 100.0


def constant_power_loads(model: Model, y: np.ndarray) -> dict:
    """The connected loads of ``model`` with a constant-power part, at the state ``y``.

    Returns ``index`` (load indices), ``V`` (their bus voltages [V]), ``V_P`` (thresholds [V]),
    ``P`` (demand [W]), ``drawn`` (the power each draws [W], :func:`dcmg.loads.drawn_power`) and
    ``served``: whether each is in its constant-power regime, ``V >= V_P`` (below the threshold
    the load draws a conductance ``P / V_P^2`` instead of its demand).
    """
    net, op = model.net, model.op
    q = np.flatnonzero((op.P_on != 0) & op.bus_on[net.load_bus])
    V = np.asarray(y)[model.layout.V_N][net.load_bus[q]]
    VP, P = net.V_P_load[q], op.P_on[q]
    return {"index": q, "V": V, "V_P": VP, "P": P, "drawn": drawn_power(V, P, VP),
            "served": V >= VP}


def _leaves_regime(m: Model, y: np.ndarray) -> bool:
    return not bool(np.all(constant_power_loads(m, y)["served"]))


def _branch_solvers(tol: float):
    def solve(m, y):            # Newton from the previous point of the branch (a close guess)
        return _solve_network(m, y, tol)

    def robust(m, y):           # Powell hybrid / Levenberg-Marquardt from the same guess
        try:
            return solve_equilibrium(m, y0=y, tol=tol, check_unique=False, settle=False)["y"]
        except SolverError:
            return None

    return solve, robust


def _from_conductance(model: Model, tol: float):
    """The point continued along :func:`power_homotopy` from the loads' equivalent conductance at
    V_n to their constant power: ``(s, y, reached)``."""
    solve, robust = _branch_solvers(tol)
    try:
        y0 = solve_equilibrium(power_homotopy(model, 0.0), tol=tol, check_unique=False)["y"]
    except SolverError:         # the linear stand-in has no equilibrium: no branch to follow
        return 0.0, None, False
    return continue_power(model, y0, 1.0, solve, fallback=robust, model_at=power_homotopy)


def _constant_power_end(model: Model, y: np.ndarray, s0: float, s_end: float, tol: float,
                        leap: float = 0.0):
    """Continue the constant-power branch of ``model`` in the factor ``s`` on every load's
    constant power from ``(s0, y)`` (a point in the constant-power regime) towards ``s_end``,
    ending where a load leaves its regime. Returns ``(s, y, reached, info)``."""
    solve, robust = _branch_solvers(tol)
    info: dict = {}
    s, y1, reached = continue_power(model, y, s_end, solve, s0=s0, fallback=robust, leap=leap,
                                    info=info, stop=_leaves_regime)
    return s, y1, reached, info


def _light_start(model: Model, tol: float):
    """A point of the constant-power branch at a light load: the loads' constant power scaled by
    ``f`` (0.1, then smaller), reached from their equivalent conductance, and in the regime.
    Returns ``(f, y)`` or None."""
    f = 0.1
    for _ in range(8):
        s, y, done = _from_conductance(scaled_power(model, f), tol)
        if done and not _leaves_regime(model, y):
            return f, y
        f *= 0.25
    return None


def constant_power_capacity(model: Model, tol: float = 1e-9) -> dict | None:
    """How much of every load's constant power the grid can serve as constant power: the factor
    ``s`` at which the constant-power branch continued from a light load ends (a load's bus
    reaching its threshold ``V_P``, a fold, the current set-point range, or a solver stall), and
    the state there. None when no light-load point of the branch is found.

    Returns ``{"factor", "end", "reached", "y"}``; ``reached`` when the branch continues
    beyond the nominal power (``factor`` is then 1).
    """
    start = _light_start(model, tol)
    if start is None:
        return None
    f0, y0 = start
    s, y, reached, info = _constant_power_end(model, y0, f0, 1.0, tol)
    end = None if reached else _branch_end(model, s, y, info, tol, (f0, y0))
    drawn = float(np.sum(constant_power_loads(scaled_power(model, s), y)["drawn"]))
    return {"factor": float(s), "end": end, "reached": reached, "y": y, "drawn_W": drawn}


def _capacity_sentence(model: Model, cap: dict | None) -> str:
    """What the grid can serve as constant power (for a message)."""
    if cap is None:
        return "no point of the constant-power branch was found even at a light load"
    P = float(np.sum(model.op.P_on))
    bound = "at least" if (cap["end"] or "").startswith("solver stall") else "at most"
    return (f"as constant power the grid can serve {bound} {cap['factor']:.4g}x the demand "
            f"({cap['factor'] * P:.6g} W of {P:.6g} W, of which the loads draw "
            f"{cap['drawn_W']:.6g} W there; {cap['end']})")


def solve_equilibrium_cpl(model: Model, tol: float = 1e-9, margin: bool = True) -> dict:
    """:func:`solve_equilibrium` for a model with constant-power loads, on the branch continued from
    the linear network with each constant-power part replaced by its conductance at V_n
    (:func:`power_homotopy`; the high-voltage, operable equilibrium: the nose curve's lower
    branch, and any equilibrium off this branch, are not returned).

    Adds to the result ``constant_power``: whether every constant-power load is served as constant
    power there (its bus at or above its threshold ``V_P``; ``served``) and, when not, the loads
    below their threshold; and ``loadability``: the factor on every load's constant power at which
    the constant-power branch ends (a load's bus reaching its threshold ``V_P``, a fold of the
    network's nose curve, or the end of the controllers' set-point range, where lambda runs off to
    infinity; to a relative 1e-4; ``inf`` when it continues beyond :data:`LOADABILITY_MAX`; below
    1 when the demand cannot be served as constant power), or None with ``margin=False``;
    ``loadability_end`` what ends it; and ``branch``, a sentence saying which equilibrium was
    returned. Raises :class:`SolverError` when no equilibrium branch reaches the loads' nominal
    power (saying how much of it the grid can serve as constant power).
    """
    s, y, done = _from_conductance(model, tol)
    how = ("the high-voltage equilibrium, continued from the loads' equivalent conductance at V_n "
           "(with constant-power loads other equilibria generally exist too)")
    if not done:                # the linear stand-in, or its branch, fails: a direct solve
        try:
            y1 = solve_equilibrium(model, tol=tol, check_unique=False)["y"]
        except SolverError:
            y1 = None
        if y1 is not None and not _leaves_regime(model, y1):
            y, done = y1, True
            how = ("an equilibrium found by a direct solve from the network's steady state under "
                   "u = V* (the branch continued from the loads' equivalent conductance at V_n "
                   "does not reach it; with constant-power loads other equilibria generally exist "
                   "too)")
    cap = None
    if not done or _leaves_regime(model, y):
        cap = constant_power_capacity(model, tol) if (margin or not done) else None
        if cap is not None and cap["reached"]:
            y, done = cap["y"], True      # the constant-power branch reaches the demand itself
    if not done:
        where = (f"the equilibrium branch ends at s = {s:.4g} of the way" if y is not None else
                 "the grid has no equilibrium even then")
        raise SolverError(
            f"no equilibrium at the loads' nominal constant power: continued from their "
            f"equivalent conductance at V_n, {where}; {_capacity_sentence(model, cap)}")
    sol = solve_equilibrium(model, y0=y, tol=tol)
    cp = constant_power_loads(model, sol["y"])
    served = bool(np.all(cp["served"]))
    below = ~cp["served"]
    sol["constant_power"] = {
        "served": served, "demand_W": float(np.sum(cp["P"])), "drawn_W": float(np.sum(cp["drawn"])),
        "below_threshold": [{"load": model.net.loads[q], "V": float(v), "V_P": float(vp),
                             "P": float(pq), "drawn_W": float(d)}
                            for q, v, vp, pq, d in zip(cp["index"][below], cp["V"][below],
                                                       cp["V_P"][below], cp["P"][below],
                                                       cp["drawn"][below], strict=True)]}
    sol["loadability"] = sol["loadability_end"] = None
    if margin and served:
        s_star, y_star, reached, info = _constant_power_end(model, sol["y"], 1.0, LOADABILITY_MAX,
                                                            tol, leap=0.01)
        sol["loadability"] = float("inf") if reached else float(s_star)
        sol["loadability_end"] = None if reached else _branch_end(model, s_star, y_star, info, tol,
                                                                  (1.0, sol["y"]))
        sol["constant_power"]["limit_drawn_W"] = (None if reached else float(np.sum(
            constant_power_loads(scaled_power(model, s_star), y_star)["drawn"])))
    elif margin and cap is not None:
        sol["loadability"], sol["loadability_end"] = cap["factor"], cap["end"]
        sol["constant_power"]["limit_drawn_W"] = cap["drawn_W"]
    elif margin:
        sol["loadability_end"] = ("no light-load point of the constant-power branch was found: "
                                  "the limit is unknown")
    sol["branch"] = how
    return sol


def _voltage_elasticity(model: Model, s: float, y: np.ndarray) -> float:
    """``s max_k |dV_k / ds| / V_n`` at the point ``(s, y)`` of the constant-power branch: the
    continuation's tangent from the Jacobian (the residual is affine in ``s``); infinite at a
    fold."""
    sysm = ScaledSystem(scaled_power(model, s))
    z = sysm.z_of_state(y)
    F, J = sysm.fun_jac(z)
    dF = ScaledSystem(scaled_power(model, 2.0 * s)).fun(z) - F        # s dF/ds
    try:
        with np.errstate(all="ignore"):
            dz = spla.splu(J.tocsc()).solve(-dF)                  # s dz/ds
    except (RuntimeError, ValueError):
        return float("inf")
    vz = sysm.free.copy()
    vz[:] = False
    vz[model.layout.V_N] = True
    e = float(np.max(np.abs(dz[vz[sysm.free]]), initial=0.0))   # z holds V / V_n
    return e if np.isfinite(e) else float("inf")


def _branch_end(model: Model, s: float, y: np.ndarray, info: dict, tol: float,
                start: tuple[float, np.ndarray]) -> str:
    """What ends the constant-power branch at ``s``: ``threshold`` (a load's bus reaches its
    ``V_P``, below which the load is a conductance), ``set-point range`` (the nested DGs' current
    set-points at the top of their range: the factor rises to a limit as lambda grows without
    bound, the branch does not fold back), ``fold`` (the nose of the power-voltage curve: the
    bus voltages' sensitivity to the load grows like ``(s_fold - s)^(-1/2)``, so at the end it is
    more than 3 times its value 1 % earlier on the branch, or, where no point can be solved
    there, at the branch's ``start``) or ``solver stall`` (none of these: ``s`` is then a lower
    bound of the limit). The label comes first, before a colon."""
    if info.get("stopped"):
        cp = constant_power_loads(model, y)
        k = int(np.argmin(cp["V"] - cp["V_P"]))
        q = int(cp["index"][k])
        bus = model.net.buses[model.net.load_bus[q]]
        return (f"threshold: bus {bus} reaches {model.net.loads[q]}'s threshold V_P = "
                f"{cp['V_P'][k]:.4g} V, below which the load draws a conductance instead of its "
                "power")
    c, lay = model.ctrl, model.layout
    on = model.op.dg_on & c.nested_family & model.op.control_on
    sig = ctl.sigma(lay.state(y, "lambda"), c.K_I, c.D_I)
    if on.any() and np.any(sig[on] >= (c.K_I + 0.98 * c.D_I)[on]):
        return ("set-point range: the DGs' current set-points approach the top of their range "
                "(1 + phi p.u.); the factor rises to this limit as lambda grows without bound "
                "(the branch does not fold back)")
    e_end = _voltage_elasticity(model, s, y)
    solve, robust = _branch_solvers(tol)
    m_back = scaled_power(model, 0.99 * s)
    y_back = solve(m_back, y)
    if y_back is None:
        y_back = robust(m_back, y)
    s_ref, y_ref = (0.99 * s, y_back) if y_back is not None else start
    if e_end > 3.0 * _voltage_elasticity(model, s_ref, y_ref):
        return "fold: the nose of the power-voltage curve (the Jacobian becomes singular)"
    return ("solver stall: the continuation stopped with no fold, threshold or set-point limit "
            "in sight (Newton-type solves can stall there, e.g. next to a DG deep in saturation "
            "with a tiny alpha); the limit is above this value")


def _settled_state(model: Model, y0: np.ndarray) -> np.ndarray | None:
    """The closed loop integrated from ``y0`` over many of its slow time constants (a starting
    point for Newton where it stalls); None when the integration fails."""
    from .integrate import Options, integrate_window

    c, on = model.ctrl, model.op.dg_on
    T = 50.0 * max(float(np.max(CONTROLLERS[name].time_constant(c, idx[on[idx]]), initial=0.0))
                   for name, idx in c.groups.items())
    if not T > 0:
        return None
    if model.layout.n > DENSE_MAX:   # a fallback for small, hard cases: bounded work
        return None
    try:
        r = integrate_window(model, y0, 0.0, T, np.array([T]),
                             Options(rtol=1e-8, atol=1e-9, max_steps=20_000))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None
    return r.y if r.status == 0 and np.all(np.isfinite(r.y)) else None


def _feasibility_hint(model: Model) -> str:
    """Why no equilibrium may exist: the load the DGs must carry, with every output at a band
    edge or at V* (where B_v pins the integrators' common mode, v = 0 on average), set against
    the current set-point range [1 - phi, 1 + phi] of their ratings."""
    net, c, op = model.net, model.ctrl, model.op
    on = op.dg_on & op.control_on
    if not on.any() or c.uniform != "nested":
        return ""
    base = Model(net.zero_order(), c, op.replace(control_on=False))   # same steady states
    share = {}
    for edge in (c.V_min, c.V_star, c.V_max):
        y = network_steady_state(_ShiftedSources(base, edge))
        share[edge] = float(y[base.layout.I_G][on].sum() / net.I_rated[on].sum())
    lo, hi = min(share.values()), max(share.values())
    top, bottom = float(np.min((1 + c.phi)[on])), float(np.max((1 - c.phi)[on]))
    mid = share[c.V_star]
    if lo <= top and hi >= bottom and not (bottom <= mid <= top) and np.all(c.B_v[on] > 0) \
            and np.all(c.B_lambda[on] == 0):
        return (f"; no equilibrium may exist: with the integrators' common mode at zero (B_v pins "
                f"it there, so u is near V*) the load needs {mid:.3g} p.u. of the ratings, outside "
                f"the set-point range [1 - phi, 1 + phi] = [{bottom:.3g}, {top:.3g}]")
    if lo > top:
        return (f"; no equilibrium may exist: even with every DG at V_min the load needs {lo:.3g} "
                f"p.u. of the ratings, above the set-point range's top 1 + phi = {top:.3g}")
    if hi < bottom:
        return (f"; no equilibrium may exist: even with every DG at V_max the load takes only "
                f"{hi:.3g} p.u. of the ratings, below the set-point range's bottom 1 - phi = "
                f"{bottom:.3g}")
    return ""


def _certainly_infeasible(model: Model) -> str:
    """Why no equilibrium can exist, when that is certain without a solve ('' otherwise): a
    nested fleet without the virtual leakage (B_lambda = 0) and without constant-power loads.

    Summed over the connected DGs the lambda equations give ``sum_i Lambda_i I_G,i = sum_i
    sigma_i`` (the Laplacian terms cancel), and each ``sigma_i`` lies strictly inside
    ``(K_I - D_I, K_I + D_I)``. The network with Z and I loads is linear, so ``sum_i Lambda_i
    I_G,i`` is affine in the DG outputs ``u``, each confined to ``[V* - D1 - D2, V* + D1 + D2]``
    by the tanh containment; its exact extremes over that box (its coefficients from one adjoint
    solve with a sparse LU) decide: when the smallest is at least ``sum (K_I + D_I)``, or the largest at most
    ``sum (K_I - D_I)``, no equilibrium exists, and the solve need not be tried.
    """
    net, c, op = model.net, model.ctrl, model.op
    on = op.dg_on
    if not (op.control_on and on.any() and c.uniform == "nested") or has_constant_power(model) \
            or np.any(c.B_lambda[on] != 0):
        return ""
    base = Model(net.zero_order(), c, op.replace(control_on=False))
    lay, free = base.layout, ~base.held
    idx = np.flatnonzero(on)
    pos = np.full(lay.n, -1)
    pos[free] = np.arange(int(free.sum()))
    rows = pos[lay.I_G.start + idx]
    c0 = base.c.copy()
    c0[lay.I_G] = 0.0                               # u enters the I_G rows as u / L_G
    w = np.zeros(int(free.sum()))
    w[rows] = 1.0 / net.I_rated[idx]
    try:                        # the weighted sum w . I_G of y = -A^-1 (c0 + u / L_G): one adjoint
        with np.errstate(all="ignore"):                # solve, z = A^-T w
            z = spla.splu(base.A.tocsc()[free][:, free]).solve(w, trans="T")
    except (RuntimeError, ValueError):
        return ""
    b = -float(z @ c0[free])                        # sum_i Lambda_i I_G,i = b + g . u
    g = -z[rows] / net.L_dg[idx]
    lo, hi = c.V_star - c.D1[idx] - c.D2[idx], c.V_star + c.D1[idx] + c.D2[idx]
    s_min = b + float(np.sum(np.minimum(g * lo, g * hi)))
    s_max = b + float(np.sum(np.maximum(g * lo, g * hi)))
    top = float(np.sum((c.K_I + c.D_I)[idx]))
    bottom = float(np.sum((c.K_I - c.D_I)[idx]))
    if not (np.isfinite(s_min) and np.isfinite(s_max)):
        return ""
    n = idx.size
    if s_min >= top:
        return (f"the load needs the {n} connected DGs' per-unit currents to sum to at least "
                f"{s_min:.4g} with every DG output anywhere in its range V* +- (D1 + D2), above "
                "the most their "
                f"current set-points can sum to, sum(K_I + D_I) = {top:.4g} (with B_lambda = 0 "
                "the two sums are equal at an equilibrium)")
    if s_max <= bottom:
        return (f"the load takes the {n} connected DGs' per-unit currents to a sum of at most "
                f"{s_max:.4g} with every DG output anywhere in its range V* +- (D1 + D2), below "
                "the least their "
                f"current set-points can sum to, sum(K_I - D_I) = {bottom:.4g} (with B_lambda = "
                "0 the two sums are equal at an equilibrium)")
    return ""


class _ShiftedSources:
    """A controller-off model whose DGs all hold ``u = edge`` (for :func:`_feasibility_hint`)."""

    def __init__(self, m: Model, edge: float):
        self.held, self.A, self.layout = m.held, m.A, m.layout
        self.op, self.net = m.op, m.net
        self.c = m.c.copy()
        self.c[m.layout.I_G] = m.inv_L_dg * edge


def _structural_uniqueness(model: Model) -> None:
    """Without B_v the common mode of v is free and only alpha-sized terms pin it (docs/model.md).

    The local (Jacobian) test cannot see this when a solver drifts along the continuum of
    equilibria to its end, where one DG saturates and a tiny alpha pins its v at ~1e12; so with
    ``B_v = 0`` on every controlled DG and ``alpha <= ALPHA_WEAK`` the answer is "not unique"."""
    c = model.ctrl
    on = model.op.dg_on & model.op.control_on & c.nested_family
    if on.any() and np.all(c.B_v[on] == 0) and np.all(c.alpha[on] <= ALPHA_WEAK):
        names = [f"v[{model.net.dgs[i]}]" for i in np.flatnonzero(on)]
        raise NonUniqueEquilibrium(
            f"the equilibrium is not unique: B_v = 0 and alpha = {float(np.max(c.alpha[on])):.3g} "
            f"leave {', '.join(names)} pinned only by alpha-sized terms (the common mode of v is "
            "free, docs/model.md): set B_v > 0")


def _root_dense(sysm: ScaledSystem, z0: np.ndarray, tol: float):
    """scipy.optimize.root: Powell hybrid (MINPACK hybrj), then Levenberg-Marquardt."""
    best, nfev = None, 0
    for method in ("hybr", "lm"):
        # the fallback gets 20 (n + 1) evaluations (MINPACK's default is 100 (n + 1)): where Powell's
        # hybrid has failed, Levenberg-Marquardt either converges quickly or creeps for thousands
        opts = {"xtol": 1e-14} if method == "hybr" else {"xtol": 1e-15, "ftol": 1e-15,
                                                         "maxiter": 20 * (z0.size + 1)}
        sol = so.root(lambda z: _dense(sysm.fun_jac(z)), z0, jac=True, method=method,
                      options=opts)
        nfev += int(getattr(sol, "nfev", 0))
        F, _ = sysm.fun_jac(sol.x)
        r = float(np.max(np.abs(F))) if F.size else 0.0
        if best is None or r < best[1]:
            best = (sol.x, r, method)
        if r <= tol:
            break
        z0 = best[0]
    return best[0], best[1], nfev, best[2]


def _newton_sparse(sysm: ScaledSystem, z: np.ndarray, tol: float, max_iter: int = 100):
    """Newton with a sparse LU (SuperLU) and a backtracking line search on ||F||_2.

    scipy.optimize has no sparse direct Newton (its large-scale solvers are matrix-free Krylov
    methods, which need a preconditioner for this stiff, badly scaled system); this is the textbook
    damped Newton of Dennis & Schnabel (6.3) around ``scipy.sparse.linalg.splu``.
    """
    F, J = sysm.fun_jac(z)
    nfev = 1
    for _ in range(max_iter):
        r = float(np.max(np.abs(F)))
        if r <= tol:
            break
        dz = -spla.splu(J.tocsc()).solve(F)
        f0 = float(F @ F)
        step = 1.0
        while True:
            Fn, Jn = sysm.fun_jac(z + step * dz)
            nfev += 1
            if float(Fn @ Fn) <= (1 - 1e-4 * step) * f0 or step < 1e-6:
                break
            step *= 0.5
        z, F, J = z + step * dz, Fn, Jn
    return z, float(np.max(np.abs(F))), nfev, "newton-splu"


def _smallest_singular(J) -> tuple[float, np.ndarray]:
    """Smallest singular value relative to the largest, and its right singular vector.

    Dense SVD for small systems; for large ones inverse iteration on ``J^T J`` through one sparse
    LU (and power iteration for the largest)."""
    n = J.shape[0]
    if n <= DENSE_MAX:
        _, sv, Vt = sla.svd(J.toarray())
        return float(sv[-1] / sv[0]), Vt[-1]
    J = J.tocsc()
    try:
        lu = spla.splu(J)
    except RuntimeError:  # exactly singular
        return 0.0, np.ones(n)
    rng = np.random.default_rng(0)
    x = rng.normal(size=n)
    x /= np.linalg.norm(x)
    s_min = np.inf
    for _ in range(60):
        w = lu.solve(lu.solve(x, trans="T"))
        nw = np.linalg.norm(w)
        if not np.isfinite(nw) or nw == 0:
            return 0.0, x
        s_new = 1.0 / np.sqrt(nw)
        x = w / nw
        if abs(s_new - s_min) <= 1e-6 * s_new:
            s_min = s_new
            break
        s_min = s_new
    s_max = float(spla.svds(J, k=1, return_singular_vectors=False, random_state=0)[0])
    return float(s_min / s_max), x


def _dense(fj):
    F, J = fj
    return F, J.toarray()


def _hint(direction: list[str], model: Model) -> str | None:
    """Why the singular direction is free, or None when every pinning leakage is positive."""
    c = model.ctrl
    on = model.op.dg_on & model.op.control_on & c.nested_family
    if any(d.startswith("v[") for d in direction) and np.any(c.B_v[on] == 0):
        return "B_v = 0 leaves the common mode of v free (only alpha-sized terms pin it): set B_v > 0"
    if any(d.startswith("zeta[") for d in direction) and np.any(c.B_zeta[on] == 0):
        return "B_zeta = 0 leaves the common mode of zeta free: set B_zeta > 0"
    return None


def with_lambda_star(case: Case) -> Case:
    """The case with ``lambda*`` computed (docs/model.md): the consensus value of lambda at the
    normal-operation equilibrium of the same grid with ``B_lambda = 0``. No-op if B_lambda = 0."""
    c = case.controller
    nested = c.mask("nested")
    if not np.any(c.B_lambda[nested] > 0):
        return case
    c0 = c.replace(B_lambda=np.zeros_like(c.B_lambda), lambda_star=np.zeros_like(c.B_lambda))
    m = Model(case.network, c0, normal_operation(case))
    sol = equilibrium_of(m)
    lam = sol["y"][m.layout.lam]
    star = float(np.mean(lam[m.op.dg_on & nested]))
    return case.replace(controller=c.replace(lambda_star=np.where(nested, star, 0.0)))


