"""The closed loop's equilibrium by a Newton-type solve (``scipy.optimize.root``, or sparse Newton
above :data:`DENSE_MAX` unknowns), its uniqueness test (the smallest singular value of the
scaled Jacobian), and the hints given when no equilibrium is found."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.sparse.linalg as spla

from ..controllers import CONTROLLERS
from ..errors import NonUniqueEquilibrium, SolverError
from ..model import Model
from .network import has_constant_power, network_steady_state
from .variables import ScaledSystem

#: relative singular-value threshold below which the Jacobian counts as singular: the equilibrium is
#: declared non-unique when a leakage that pins a common mode is zero, ill-conditioned otherwise
SINGULAR_RTOL = 1e-11


#: below this the Jacobian is singular to working precision whatever the leakages
SINGULAR_EXACT = 1e-15


#: leakage coefficients up to this value pin v only by "alpha-sized terms" (docs/model.md)
ALPHA_WEAK = 1e-6


#: above this many unknowns the solve and the uniqueness test use sparse linear algebra
DENSE_MAX = 600


def initial_guess(model: Model) -> np.ndarray:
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
    y0 = initial_guess(model) if y0 is None else np.asarray(y0, float)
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


def _settled_state(model: Model, y0: np.ndarray) -> np.ndarray | None:
    """The closed loop integrated from ``y0`` over many of its slow time constants (a starting
    point for Newton where it stalls); None when the integration fails."""
    from ..model.integrate import Options, integrate_window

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
    """A controller-off model whose DGs all hold ``u = edge`` (for :func:`_feasibility_hint`;
    its network solve is the linear one: the loads' constant-power parts are left out)."""

    has_constant_power = False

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
