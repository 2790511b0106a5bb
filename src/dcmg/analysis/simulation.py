"""Simulation as a study runs it: its options, its scalar metrics and one point
(:mod:`dcmg.analysis.protocol`). The simulation itself is :func:`dcmg.simulate` (the core, which
knows nothing of studies)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..model.case import Case
from ..simulate import simulate
from .protocol import Options, StudyAnalysis, number


class SimulateOptions(Options):
    t_end: float | None = Field(None, gt=0)
    rtol: float = 1e-6
    atol: float = 1e-6
    method: Literal["auto", "rodas4", "rodas3", "ros34pw2", "radau", "bdf"] = "auto"
    max_steps: int = Field(1_000_000, ge=1)


#: the scalar metrics of a simulation in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "voltage_containment": ("bool", "every DG output voltage u within [V_min, V_max]"),
    "u_min": ("float", "lowest DG output voltage [V]"),
    "u_max": ("float", "highest DG output voltage [V]"),
    "bus_min": ("float", "lowest bus voltage [V]"),
    "bus_max": ("float", "highest bus voltage [V]"),
    "bus_within_band": ("bool", "every bus voltage within the band"),
    "bus_time_outside_s": ("float", "longest time a bus spends outside the band [s]"),
    "sharing_spread_end": ("float", "sharing spread at the end of the run [p.u.]"),
    "sharing_spread_max_end": ("float", "largest sharing spread at the end of a window [p.u.]"),
    "lambda_spread_end": ("float", "consensus spread of lambda at the end [p.u.]"),
    "integration_error_end": ("float", "largest |Lambda I_G - sigma(lambda)| at the end [p.u.]"),
    "saturated_end": ("int", "DGs saturated at the end"),
    "steps": ("int", "integrator steps"),
    "rejected_steps": ("int", "rejected steps"),
    "sim_wall_s": ("float", "integration wall time [s]"),
}


def study_point(case: Case, o: SimulateOptions) -> dict:
    """One study point: the run's summary as :data:`METRICS`."""
    tr = simulate(case, t_end=o.t_end, rtol=o.rtol, atol=o.atol, method=o.method,
                  max_steps=o.max_steps)
    s = tr.summary()
    wins = s["windows"]
    last = wins[-1]
    bv = s["bus_voltages"]
    spreads = [w["sharing_spread_end"] for w in wins if w["sharing_spread_end"] is not None]
    return {"voltage_containment": bool(s["voltage_containment"]), "u_min": number(s["u_min"]),
            "u_max": number(s["u_max"]), "bus_min": number(bv["min"]),
            "bus_max": number(bv["max"]), "bus_within_band": bool(bv["within_band"]),
            "bus_time_outside_s": number(bv["time_outside_s"]),
            "sharing_spread_end": number(last["sharing_spread_end"]),
            "sharing_spread_max_end": float(max(spreads)) if spreads else float("nan"),
            "lambda_spread_end": number(last["lambda_spread_end"]),
            "integration_error_end": number(last["max_abs_integration_error_end"]),
            "saturated_end": len(last["saturated_end"]),
            "steps": int(tr.stats["steps"]), "rejected_steps": int(tr.stats["rejected_steps"]),
            "sim_wall_s": float(tr.stats["wall_s"])}


STUDY = StudyAnalysis("simulate", 0, simulate, "dcmg.simulate", SimulateOptions, METRICS,
                      study_point)
