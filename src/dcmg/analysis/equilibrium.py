"""The public equilibrium analysis: :func:`equilibrium` returns an :class:`~dcmg.results.Equilibrium`.

The solve itself is part of the numerical core (:mod:`dcmg.steady`).
"""

from __future__ import annotations

from ..arguments import Flag, Instance, Real, checked
from ..case import Case, case_rule
from ..errors import InputError, ModelError
from ..events import normal_operation, operating_at
from ..model import Model
from ..operating import Operating
from ..steady import equilibrium_of, with_lambda_star
from ..threads import dense_threads


@checked(case=case_rule(), at=Real(0.0, 1e7, none=True, unit="s"),
         op=Instance(Operating, "an Operating state", none=True), tol=Real(0.0, 1e-2, lo_open=True),
         loadability=Flag())
@dense_threads
def equilibrium(case: Case, at: float | None = None, op: Operating | None = None,
                tol: float = 1e-9, loadability: bool = True):
    """Equilibrium of ``case`` under normal operation (default), at the scenario's operating state
    at time ``at`` (control active), or under an explicit :class:`Operating` state.

    With constant-power loads the equilibrium is the one continued from the loads' equivalent
    conductance at V_n (the high-voltage branch; other equilibria generally exist too), and with
    ``loadability`` the result carries the loadability limit: the factor on every load's constant
    power at which that branch ends (:func:`dcmg.steady.solve_equilibrium_cpl`).

    Raises :class:`~dcmg.errors.NonUniqueEquilibrium` when the equilibrium is not isolated and
    :class:`~dcmg.errors.SolverError` when the scaled residual stays above ``tol`` (or, with
    constant-power loads, when no equilibrium branch reaches the loads' nominal power).

    Returns
    -------
    Equilibrium
    """
    from ..results import Equilibrium

    case = with_lambda_star(case)
    if op is None:
        try:
            op = normal_operation(case) if at is None else operating_at(case, at)
        except ModelError as e:
            raise InputError(f"{case.source}: at = {at!r}: {e}") from None
    m = Model(case.network, case.controller, op)
    sol = equilibrium_of(m, tol=tol, margin=loadability)
    return Equilibrium(case=case, op=op, y=sol["y"], residual=sol["residual"],
                       residual_scaled=sol["residual_scaled"], method=sol["method"],
                       nfev=sol["nfev"], sigma_min=sol["sigma_min"],
                       conditioning=sol["conditioning"], loadability=sol.get("loadability"),
                       loadability_end=sol.get("loadability_end"), branch=sol.get("branch"),
                       constant_power=sol.get("constant_power"))

