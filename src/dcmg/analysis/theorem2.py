"""Assumption 2's time scales and the bounds of Theorem 2, with the rule for showing a rate.

- :func:`fast_mask`, :func:`slowest_fast_time_constant`: the fast subsystem and its slowest time
  constant epsilon at quasi-steady states; :func:`paper_time_constants`: the paper's estimates;
- :func:`theorem2_bounds`, :func:`bounds`: nu, Phi and the boundary-layer rate at quasi-steady
  states;
- :func:`slowest_mode_rate`, :func:`honest_rate`: the rate is shown only where the certificate
  holds, as a lower bound, beside the slowest mode of the full linearization, and never where it
  exceeds that mode.
"""

from __future__ import annotations

import numpy as np

from ..controllers import nested_functions as ctl
from ..model import Model
from ..model.case import Case
from ..steady.quasi_steady import FastSolution, FastSubsystem
from .eigen import linear_model

__all__ = ["bounds", "fast_mask", "honest_rate", "paper_time_constants",
           "slowest_fast_time_constant", "slowest_mode_rate", "theorem2_bounds"]


def fast_mask(model: Model) -> np.ndarray:
    """The fast subsystem's states: every state but the nested family's consensus states lambda
    and zeta (the electrical states, v, and the converters' states)."""
    lay = model.layout
    fast = np.ones(lay.n, bool)
    for b in ("lambda", "zeta"):
        if lay.has(b):
            fast[lay.slice(b)] = False
    return fast & ~model.held


def slowest_fast_time_constant(fs: FastSubsystem, sol: FastSolution) -> np.ndarray:
    """Slowest time constant [s] of the fast subsystem linearized about each h(lambda_k)."""
    m = fs.model
    fast = fast_mask(m)
    out = np.full(sol.lam.shape[0], np.nan)
    for k in np.flatnonzero(sol.converged):
        J = m.jac(0.0, fs.full_state(sol, k)).toarray()[np.ix_(fast, fast)]
        re = np.linalg.eigvals(J).real
        out[k] = np.inf if np.max(re) >= 0 else 1.0 / np.min(-re)
    return out


def paper_time_constants(case: Case, model: Model) -> dict:
    """The paper's inertia/damping estimates of the fast time constants."""
    net, c, op = case.network, case.controller, model.op
    d, ln, b = op.dg_on, op.line_on, op.bus_on
    G = model.G_bus
    cg = np.where(G[b] > 0, net.C[b] / np.where(G[b] > 0, G[b], 1.0), np.inf)
    return {"L_G/R_G": float(np.max(net.L_dg[d] / net.R_dg[d])),
            "L_E/R_E": float(np.max(net.L_line[ln] / net.R_line[ln])) if ln.any() else 0.0,
            "C/G": float(np.max(cg)) if cg.size else 0.0,
            "tau": float(np.max(c.tau[d]))}


def theorem2_bounds(fs: FastSubsystem, sol: FastSolution) -> dict:
    """Local values of nu, Phi and the boundary-layer rate at each converged point."""
    c = fs.c
    ok = sol.converged
    nu = np.min(ctl.d_omega2_dI(sol.lam, sol.I_G, fs.Lam, fs.D2, fs.k_p), axis=1)
    dw1 = ctl.d_omega1(sol.v, fs.D1)
    dg = ctl.d_gamma(sol.v, fs.alpha, c.b, c.v_pos, c.v_neg) + fs.B_v
    Phi = np.min(dw1 * dg / (fs.K_v * fs.Lam), axis=1)
    m = fs.model
    net, op = m.net, m.op
    d, ln, b = op.dg_on, op.line_on, op.bus_on
    q_const = np.concatenate([net.L_dg[d], net.L_line[ln], net.C[b]])
    q_int = np.asarray(c.tau)[fs.dgs] / (fs.K_v * fs.Lam)   # Lipschitz(Omega1) = 1
    Qmax = max(float(q_const.max()), float(q_int.max()))
    p_const = np.concatenate([net.R_line[ln], m.G_bus[b]])
    Pmin = np.minimum(np.min(net.R_dg[d]) + nu, np.minimum(p_const.min() if p_const.size else
                                                            np.inf, Phi))
    rate = 2 * Pmin / Qmax
    nan = np.where(ok, 1.0, np.nan)
    return {"nu": nu * nan, "Phi": Phi * nan, "rate": rate * nan}


def slowest_mode_rate(model: Model, y: np.ndarray, max_states: int = 3000) -> float:
    """The slowest decay rate of the full linearization at ``y`` [1/s] (the conserved sums'
    zero modes left out); NaN above ``max_states`` states (not computed)."""
    A, _, _ = linear_model(model, y)
    if A.shape[0] > max_states:
        return float("nan")
    ev = np.linalg.eigvals(A)
    k = len(model.invariants)
    rest = np.delete(ev, np.argsort(np.abs(ev))[:k]) if k else ev
    return float(-rest.real.max())


def honest_rate(bounds: dict, model: Model, y: np.ndarray, passed: bool) -> None:
    """Theorem 2's rate is shown only where the certificate holds, as a lower bound, beside the
    slowest mode of the linearization; where it exceeds that mode it is not a valid bound."""
    slow = slowest_mode_rate(model, y)
    rate = bounds["at_equilibrium"]["rate"]
    bounds["slowest_mode_rate"] = slow
    applies = bounds.get("rate_applies", True)
    if not passed:
        why, shown = "not shown: the certificate does not hold", False
    elif not applies:
        why, shown = "not shown: the bound is not established with averaged converters", False
    elif not np.isfinite(rate) or rate <= 0:
        why, shown = "not shown: the bound is not positive", False
    elif np.isfinite(slow) and rate > slow * (1 + 1e-9):
        why, shown = (f"not valid here: the bound {rate:.3g} 1/s exceeds the slowest mode of "
                      f"the linearization ({slow:.3g} 1/s)"), False
    else:
        why, shown = "a lower bound of the decay rate (Theorem 2, at the equilibrium)", True
    bounds["rate_bound"] = {"shown": shown, "value": rate if shown else None, "note": why}


def bounds(fs: FastSubsystem, line_sol: FastSolution, min_eig: float, a2_bad: int) -> dict:
    """Theorem 2's constants (nu, Phi, gamma, the rate) at the line's quasi-steady states."""
    b = theorem2_bounds(fs, line_sol)
    nanmin = lambda x: float(np.nanmin(x)) if np.any(np.isfinite(x)) else float("nan")  # noqa: E731
    return {"nu": nanmin(b["nu"]), "Phi": nanmin(b["Phi"]),
            "gamma": min_eig, "rate": nanmin(b["rate"]),
            "positive": {"nu": nanmin(b["nu"]) > 0, "Phi": nanmin(b["Phi"]) > 0,
                         "gamma": bool(min_eig > 0)},
            "not_converged": a2_bad,
            "at_equilibrium": {"nu": float(b["nu"][-1]), "Phi": float(b["Phi"][-1]),
                               "rate": float(b["rate"][-1])},
            "note": ("local slopes at the quasi-steady states of the consensus line, the sweeps "
                     "and the equilibrium; 'passed' covers Assumptions 1, 2 and 4, the bounds are "
                     "reported beside it (globally the secant slopes of the bounded tanh tend to 0)")}
