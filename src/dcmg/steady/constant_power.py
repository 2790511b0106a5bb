"""Equilibria with constant-power loads: the branch continued from the constant-conductance grid,
where it ends (a load's threshold, a fold, the set-point range), and the loadability limit."""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from ..components.loads import drawn_power
from ..controllers import nested_functions as ctl
from ..errors import SolverError
from ..model import Model
from .network import continue_power, power_homotopy, scaled_power, solve_network
from .newton import solve_equilibrium
from .variables import ScaledSystem

#: the loadability search stops at this many times the constant power
LOADABILITY_MAX = 100.0


def constant_power_loads(model: Model, y: np.ndarray) -> dict:
    """The connected loads of ``model`` with a constant-power part, at the state ``y``.

    Returns ``index`` (load indices), ``V`` (their bus voltages [V]), ``V_P`` (thresholds [V]),
    ``P`` (demand [W]), ``drawn`` (the power each draws [W], :func:`dcmg.components.loads.drawn_power`) and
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
        return solve_network(m, y, tol)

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
