"""The analyses a study runs per point, their options and the scalar metrics each one yields.

Each analysis declares its metrics with their types (``float``, ``int``, ``bool``, ``str``) so that
every part of a study's Parquet store has the same schema; :func:`run_analysis` returns exactly the
declared names (tests/test_study.py checks this for every analysis).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class _Opts(BaseModel):
    # strict: a string or a bool is not read as a number, nor a float as an integer
    model_config = ConfigDict(extra="forbid", strict=True)


class SimulateOpts(_Opts):
    t_end: float | None = Field(None, gt=0)
    rtol: float = 1e-6
    atol: float = 1e-6
    method: Literal["auto", "rodas4", "rodas3", "ros34pw2", "radau", "bdf"] = "auto"
    max_steps: int = Field(1_000_000, ge=1)


class EquilibriumOpts(_Opts):
    at: float | None = Field(None, ge=0)


class CertifyOpts(_Opts):
    lambda_min: float = -2.0
    lambda_max: float = 2.0
    points: int = Field(201, ge=2)
    samples: int = Field(2000, ge=0)
    search: bool = True
    seed: int = Field(0, ge=0)


class EigOpts(_Opts):
    operating_point: str = "normal"
    at: float | None = Field(None, ge=0)


class CompareOpts(_Opts):
    controllers: list[str] = Field(["nested", "droop", "secondary"], min_length=1)
    t_end: float | None = Field(None, gt=0)
    rtol: float = 1e-6
    atol: float = 1e-6


class ProbeOpts(_Opts):
    samples: int = Field(8, ge=1, le=100_000)
    box: dict[str, float] | None = None
    seed: int = Field(0, ge=0)
    t_end: float | None = Field(None, gt=0)
    reach_tol: float = Field(1e-3, gt=0, lt=1)
    rtol: float = 1e-8
    certificate: bool = True


_MODELS = {"simulate": SimulateOpts, "equilibrium": EquilibriumOpts, "certify": CertifyOpts,
           "eig": EigOpts, "compare": CompareOpts, "probe": ProbeOpts}
ANALYSES = tuple(_MODELS)

#: metric name -> (type, meaning), per analysis
METRICS: dict[str, dict[str, tuple[str, str]]] = {
    "simulate": {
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
    },
    "equilibrium": {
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
    },
    "certify": {
        "passed": ("bool", "Assumptions 1, 2 and 4 hold"),
        "assumption1": ("bool", "Assumption 1 (connected communication) holds"),
        "assumption2": ("bool", "Assumption 2 (time-scale separation) holds"),
        "assumption4": ("str", "Assumption 4 verdict"),
        "min_eig": ("float", "smallest eigenvalue of the symmetric part of dM/dlambda"),
        "dd_margin": ("float", "smallest diagonal-dominance margin"),
        "epsilon_s": ("float", "time-scale separation epsilon [s]"),
        "rate": ("float", "Theorem 2 rate over the box [1/s]"),
        "rate_at_equilibrium": ("float", "Theorem 2's fast-subsystem (boundary-layer) rate at the "
                                "equilibrium [1/s]; not a rate of the whole loop"),
    },
    "eig": {
        "max_real": ("float", "largest real part of the modes [1/s] (conserved sums left out)"),
        "stable": ("bool", "every mode decays"),
        "slowest_time_constant_s": ("float", "-1 / max_real [s]"),
        "min_damping": ("float", "smallest damping ratio of the oscillatory modes (1 if none) [-]"),
        "least_damped_freq_hz": ("float", "frequency of the least damped mode [Hz]"),
        "n_states": ("int", "states of the linearization"),
    },
    "probe": {
        "samples": ("int", "initial states"),
        "reached": ("int", "samples that reached the equilibrium"),
        "fraction_reached": ("float", "reached / samples [-]"),
        "failed": ("int", "samples whose run failed"),
        "rate_min": ("float", "smallest fitted rate [1/s]"),
        "rate_median": ("float", "median fitted rate [1/s]"),
        "rate_max": ("float", "largest fitted rate [1/s]"),
        "eig_rate": ("float", "linearization's slowest rate [1/s]"),
        "rate_over_eig": ("float", "median fitted rate / slowest rate [-]"),
        "overshoot_max": ("float", "largest peak / initial distance [-]"),
        "distance_end_max": ("float", "largest final scaled distance [-]"),
        "t_end": ("float", "length of each run [s]"),
        "certificate_passed": ("bool", "the certificate passed"),
        "assumption4": ("str", "Assumption 4 verdict"),
        "certificate_rate": ("float", "Theorem 2 rate over the box [1/s]"),
        "certificate_rate_at_equilibrium": ("float", "Theorem 2's fast-subsystem (boundary-layer) "
                                            "rate at the equilibrium [1/s]; not a rate of the "
                                            "whole loop"),
    },
}

#: per controller of a comparison (metric ``<controller>.<column>``)
COMPARE_COLUMNS: dict[str, tuple[str, str]] = {
    "completed": ("bool", "the run completed"),
    "u_min": ("float", "lowest DG output voltage [V]"),
    "u_max": ("float", "highest DG output voltage [V]"),
    "u_contained": ("bool", "DG voltages within the band"),
    "bus_min": ("float", "lowest bus voltage [V]"),
    "bus_max": ("float", "highest bus voltage [V]"),
    "bus_contained": ("bool", "bus voltages within the band"),
    "sharing_spread_max": ("float", "largest settled sharing spread [p.u.]"),
    "settling_max_s": ("float", "longest settling time [s]"),
    "current_peak_pu": ("float", "largest DG current [p.u.]"),
    "avg_voltage_error_max": ("float", "largest average-voltage error [V]"),
    "steps": ("int", "integrator steps"),
}


#: options a parameter may not vary (the metric columns depend on them)
FIXED_OPTIONS = ("controllers",)


def analysis_function(kind: str):
    """The public function that runs analysis ``kind``."""
    from .. import certify, compare, eig, equilibrium, probe, simulate

    return {"simulate": simulate, "equilibrium": equilibrium, "certify": certify, "eig": eig,
            "compare": compare, "probe": probe}[kind]


def check_options(kind: str, o: BaseModel, case) -> None:
    """The options by the rules of the analysis' own function (:mod:`dcmg.arguments`: a value it
    would refuse at every point is refused here, before any point runs), then what depends on the
    base case (InputError)."""
    from ..arguments import check_arguments
    from ..errors import InputError

    check_arguments(analysis_function(kind), o.model_dump(), where=kind)
    if kind == "eig":
        from ..analysis.eigen import operating_state

        operating_state(case, o.operating_point, o.at)
    if kind == "compare":
        from ..analysis.compare import fleet

        if len(set(o.controllers)) != len(o.controllers):
            raise InputError(f"controllers = {o.controllers}: each controller once")
        for spec in o.controllers:
            fleet(case, spec)
    if kind == "certify" and not o.lambda_min < o.lambda_max:
        raise InputError(f"lambda_min = {o.lambda_min!r}: must be below lambda_max = "
                         f"{o.lambda_max!r}")
    if kind == "probe":
        from ..analysis.probe import check_box

        check_box(o.box, "probe")


def option_model(kind: str) -> type[BaseModel]:
    return _MODELS[kind]


def metric_types(kind: str, options: dict) -> dict[str, str]:
    """Every metric of ``kind`` (with these options) and its type."""
    if kind == "compare":
        ctrls = options.get("controllers", CompareOpts().controllers)
        return {f"{c}.{k}": t for c in ctrls for k, (t, _) in COMPARE_COLUMNS.items()}
    return {k: t for k, (t, _) in METRICS[kind].items()}


def metric_names(kind: str, options: dict) -> list[str]:
    return list(metric_types(kind, options))


def coerce(value, kind: str):
    """A metric value as its declared type (None where missing; NaN for a missing float)."""
    if value is None or (isinstance(value, float | np.floating) and np.isnan(value)
                         and kind != "float"):
        return float("nan") if kind == "float" else None
    if kind == "float":
        return float(value)
    if kind == "int":
        return int(value)
    if kind == "bool":
        return bool(value)
    return str(value)


def _f(x) -> float:
    return float("nan") if x is None else float(x)


def as_declared(kind: str, options: dict) -> dict:
    """``options`` with a whole float given to an integer option made an int: a study's
    ``range`` makes floats (``range = [21, 41, 2]`` gives 21.0 and 41.0), and the options' schema
    is strict. A float with a fraction stays a float, and the schema refuses it."""
    import typing

    fields = option_model(kind).model_fields
    out = dict(options)
    for name, v in options.items():
        f = fields.get(name)
        if f is None or not isinstance(v, float) or not v.is_integer():
            continue
        if f.annotation is int or int in typing.get_args(f.annotation):
            out[name] = int(v)
    return out


def run_analysis(kind: str, case, options: dict) -> dict[str, Any]:
    """Run analysis ``kind`` on ``case`` with ``options`` and return all its metrics."""
    from .. import certify, compare, eig, equilibrium, probe, simulate

    o = option_model(kind).model_validate(as_declared(kind, options))
    if kind == "simulate":
        tr = simulate(case, t_end=o.t_end, rtol=o.rtol, atol=o.atol, method=o.method,
                      max_steps=o.max_steps)
        s = tr.summary()
        wins = s["windows"]
        last = wins[-1]
        bv = s["bus_voltages"]
        spreads = [w["sharing_spread_end"] for w in wins if w["sharing_spread_end"] is not None]
        return {"voltage_containment": bool(s["voltage_containment"]), "u_min": _f(s["u_min"]),
                "u_max": _f(s["u_max"]), "bus_min": _f(bv["min"]), "bus_max": _f(bv["max"]),
                "bus_within_band": bool(bv["within_band"]),
                "bus_time_outside_s": _f(bv["time_outside_s"]),
                "sharing_spread_end": _f(last["sharing_spread_end"]),
                "sharing_spread_max_end": float(max(spreads)) if spreads else float("nan"),
                "lambda_spread_end": _f(last["lambda_spread_end"]),
                "integration_error_end": _f(last["max_abs_integration_error_end"]),
                "saturated_end": len(last["saturated_end"]),
                "steps": int(tr.stats["steps"]), "rejected_steps": int(tr.stats["rejected_steps"]),
                "sim_wall_s": float(tr.stats["wall_s"])}
    if kind == "equilibrium":
        eq = equilibrium(case, at=o.at)
        d = eq.to_dict()
        V = np.asarray(d["V_N"])[np.asarray(eq.op.bus_on, bool)]
        u = np.asarray(d["u"])
        return {"sharing_spread": _f(d["sharing_spread"]), "lambda_spread": _f(d["lambda_spread"]),
                "voltage_ok": bool(d["voltage_ok"]), "bus_voltage_ok": bool(d["bus_voltage_ok"]),
                "saturated": int(np.sum(d["saturated"])), "bus_min": float(V.min()),
                "bus_max": float(V.max()), "u_min": float(u.min()), "u_max": float(u.max()),
                "residual_scaled": _f(d["residual_scaled"]),
                "constant_power_served": (None if d["constant_power"] is None
                                          else bool(d["constant_power"]["served"])),
                "loadability": _f(d["loadability"]),
                "loadability_end": (d["loadability_end"] or "").split(":")[0]}
    if kind == "certify":
        c = certify(case, lambda_min=o.lambda_min, lambda_max=o.lambda_max, points=o.points,
                    samples=o.samples, search=o.search, seed=o.seed)
        if not c.applicable:
            raise ValueError(f"certificate not applicable: {c.reason}")
        a4, b = c.assumption4, c.bounds
        return {"passed": c.passed, "assumption1": bool(c.assumption1["passed"]),
                "assumption2": bool(c.assumption2["passed"]), "assumption4": str(a4["verdict"]),
                "min_eig": _f(a4["min_eig"]), "dd_margin": _f(a4["diag_dominance_margin"]),
                "epsilon_s": _f(c.assumption2["epsilon_s"]), "rate": _f(b.get("rate")),
                "rate_at_equilibrium": _f((b.get("at_equilibrium") or {}).get("rate"))}
    if kind == "eig":
        e = eig(case, operating_point=o.operating_point, at=o.at)
        ld = e.least_damped
        mr = e.max_real
        return {"max_real": mr, "stable": e.stable,
                "slowest_time_constant_s": -1.0 / mr if mr < 0 else float("inf"),
                "min_damping": float(e.damping[ld]) if ld is not None else 1.0,
                "least_damped_freq_hz": float(e.freq_hz[ld]) if ld is not None else 0.0,
                "n_states": len(e.names)}
    if kind == "compare":
        cmp = compare(case, o.controllers, t_end=o.t_end, rtol=o.rtol, atol=o.atol)
        df = cmp.to_frame()
        out = {}
        for ctrl in o.controllers:
            row = df.loc[ctrl]
            for k in COMPARE_COLUMNS:
                out[f"{ctrl}.{k}"] = row[k]
        return out
    pr = probe(case, samples=o.samples, box=o.box, seed=o.seed, t_end=o.t_end,
               reach_tol=o.reach_tol, rtol=o.rtol, certificate=o.certificate)
    return pr.metrics()
