"""Steady states of the closed loop: a Newton-type solve of the full model (not a long simulation),
continuation, constant-power branches and the quasi-steady map of the certificate.

Part of the numerical core (the simulation starts from these states); the public
:func:`dcmg.equilibrium` wraps it in a result object (:mod:`dcmg.analysis.equilibrium`). Modules:
:mod:`.variables` (the unknowns, the scaled system), :mod:`.network` (the network for held
controllers, continuation in the constant power), :mod:`.newton` (the full solve and its
uniqueness test), :mod:`.constant_power` (branches and the loadability limit),
:mod:`.equilibrium` (any model), :mod:`.quasi_steady` (the fast subsystem for given lambda).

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

from .constant_power import (
    LOADABILITY_MAX,
    constant_power_capacity,
    constant_power_loads,
    solve_equilibrium_cpl,
)
from .equilibrium import check_steady_state, equilibrium_of, with_lambda_star
from .network import continue_power, has_constant_power, network_steady_state, power_homotopy, scaled_power
from .newton import DENSE_MAX, initial_guess, solve_equilibrium
from .quasi_steady import FastSolution, FastSubsystem
from .variables import ScaledSystem, SubsetController, p_map, p_map_derivative, p_of_v, v_of_p

__all__ = [
    "DENSE_MAX", "LOADABILITY_MAX", "FastSolution", "FastSubsystem", "ScaledSystem",
    "SubsetController", "check_steady_state",
    "constant_power_capacity", "constant_power_loads", "continue_power", "equilibrium_of",
    "has_constant_power", "initial_guess", "network_steady_state", "p_map", "p_map_derivative",
    "p_of_v", "power_homotopy", "scaled_power", "solve_equilibrium", "solve_equilibrium_cpl",
    "v_of_p", "with_lambda_star",
]
