"""The public equilibrium analysis: :func:`equilibrium` returns an :class:`~dcmg.results.Equilibrium`.

The solve itself is part of the numerical core (:mod:`dcmg.steady`).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from ..arguments import Flag, Instance, Real, checked
from ..case import Case, case_rule
from ..errors import InputError, ModelError
from ..events import normal_operation, operating_at
from ..model import Model
from ..operating import Operating
from ..steady import equilibrium_of, with_lambda_star
from ..threads import dense_threads
from .protocol import Options, StudyAnalysis, number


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


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class EquilibriumOptions(Options):
    at: float | None = Field(None, ge=0)


#: the scalar metrics of an equilibrium in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "sharing_spread": ("float", "sharing spread [p.u.]"),
    "lambda_spread": ("float", "consensus spread of lambda [p.u.]"),
    "voltage_ok": ("bool", "DG voltages within the band"),
    "bus_voltage_ok": ("bool", "bus voltages within the band"),
    "saturated": ("int", "DGs saturated"),
    "bus_min": ("float", "lowest bus voltage [V]"),
    "bus_max": ("float", "highest bus voltage [V]"),
    "u_min": ("float", "lowest DG output voltage [V]"),
    "u_max": ("float", "highest DG output voltage [V]"),
    "residual_scaled": ("float", "scaled residual of the solve"),
    "constant_power_served": ("bool", "every constant-power load served as constant power "
                              "(its bus at or above its threshold V_P; empty without)"),
    "loadability": ("float", "factor on the constant power where the constant-power branch "
                    "ends (below 1: the demand cannot be served as constant power; NaN "
                    "without)"),
    "loadability_end": ("str", "what ends the constant-power branch: threshold, fold, "
                        "set-point range or solver stall (empty without)"),
}


def study_point(case: Case, o: EquilibriumOptions) -> dict:
    """One study point: the equilibrium's figures as :data:`METRICS`."""
    eq = equilibrium(case, at=o.at)
    d = eq.to_dict()
    V = np.asarray(d["V_N"])[np.asarray(eq.op.bus_on, bool)]
    u = np.asarray(d["u"])
    return {"sharing_spread": number(d["sharing_spread"]),
            "lambda_spread": number(d["lambda_spread"]),
            "voltage_ok": bool(d["voltage_ok"]), "bus_voltage_ok": bool(d["bus_voltage_ok"]),
            "saturated": int(np.sum(d["saturated"])), "bus_min": float(V.min()),
            "bus_max": float(V.max()), "u_min": float(u.min()), "u_max": float(u.max()),
            "residual_scaled": number(d["residual_scaled"]),
            "constant_power_served": (None if d["constant_power"] is None
                                      else bool(d["constant_power"]["served"])),
            "loadability": number(d["loadability"]),
            "loadability_end": (d["loadability_end"] or "").split(":")[0]}


STUDY = StudyAnalysis("equilibrium", 1, equilibrium, "dcmg.equilibrium", EquilibriumOptions,
                      METRICS, study_point)
