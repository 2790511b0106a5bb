"""The network's steady state for given DG voltages (the controllers held), by a linear solve, or
by continuation in the constant power from the constant-conductance network."""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import ModelError, SolverError
from ..model import Model
from .variables import ScaledSystem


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
        y1 = solve_network(model, y)    # the linear solve took the duty-cycle clip as identity
        if y1 is None:
            raise SolverError("no steady state of the network with the controller inactive "
                              "(u = V*): a converter's duty cycle would have to leave its limits "
                              "(converter.d_min, converter.d_max)")
        return y1
    s, y1, done = continue_power(model, y, 1.0, solve_network, h0=1.0, model_at=power_homotopy)
    if not done:
        raise SolverError(
            "no steady state of the network with the controller inactive (u = V*): continued "
            "from the loads' equivalent conductance at V_n towards their constant power, the "
            f"solution branch ends at s = {s:.4g} (the loads exceed the loadability limit with "
            "u = V*)")
    return y1


def has_constant_power(model: Model) -> bool:
    """Whether ``model`` has a connected load with a constant-power part."""
    return model.has_constant_power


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


def solve_network(model: Model, y0: np.ndarray, tol: float = 1e-10) -> np.ndarray | None:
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
