"""The public equilibrium analysis: :func:`equilibrium` returns an :class:`~dcmg.results.Equilibrium`.

The solve itself is part of the numerical core (:mod:`dcmg.steady`).
"""

from __future__ import annotations

from ..case import Case, require_case, require_number
from ..errors import InputError, ModelError
from ..events import normal_operation, operating_at
from ..model import Model
from ..operating import Operating
from ..steady import solve_equilibrium, with_lambda_star


def equilibrium(case: Case, at: float | None = None, op: Operating | None = None,
                tol: float = 1e-9):
    """Equilibrium of ``case`` under normal operation (default), at the scenario's operating state
    at time ``at`` (control active), or under an explicit :class:`Operating` state.

    Raises :class:`~dcmg.errors.NonUniqueEquilibrium` when the equilibrium is not isolated and
    :class:`~dcmg.errors.SolverError` when the scaled residual stays above ``tol``.

    Returns
    -------
    Equilibrium
    """
    from ..results import Equilibrium

    require_case(case, "equilibrium")
    require_number(at, "at", "equilibrium", none_ok=True)
    if op is not None and not isinstance(op, Operating):
        from ..errors import InputTypeError

        raise InputTypeError(f"equilibrium: op = {op!r:.60}: must be an Operating state")
    require_number(tol, "tol", "equilibrium")
    case = with_lambda_star(case)
    if op is None:
        try:
            op = normal_operation(case) if at is None else operating_at(case, at)
        except ModelError as e:
            raise InputError(f"{case.source}: at = {at!r}: {e}") from None
    m = Model(case.network, case.controller, op)
    sol = solve_equilibrium(m, tol=tol)
    return Equilibrium(case=case, op=op, y=sol["y"], residual=sol["residual"],
                       residual_scaled=sol["residual_scaled"], method=sol["method"],
                       nfev=sol["nfev"], sigma_min=sol["sigma_min"],
                       conditioning=sol["conditioning"])
