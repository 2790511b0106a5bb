"""The equilibrium of a model whatever its loads and converters (:func:`equilibrium_of`), checked
against the maximum principle, and a case with its normal-operation consensus ``lambda*``."""

from __future__ import annotations

import numpy as np

from ..errors import SolverError
from ..model import Model
from ..model.case import Case
from ..model.events import normal_operation
from .constant_power import solve_equilibrium_cpl
from .network import has_constant_power
from .newton import solve_equilibrium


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
    from ..errors import SolverError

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
