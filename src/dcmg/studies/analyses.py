"""The analyses a study runs per point, their options and the scalar metrics each one yields.

Every analysis module declares these itself (``STUDY``, :class:`dcmg.analysis.protocol.
StudyAnalysis`); this module reads them from the registry (:mod:`dcmg.analysis.registry`). Each
analysis declares its metrics with their types (``float``, ``int``, ``bool``, ``str``) so that
every part of a study's Parquet store has the same schema; :func:`run_analysis` returns exactly the
declared names (tests/test_study.py checks this for every analysis).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from ..analysis.registry import study_analyses
from ..errors import InputError

#: the kinds of ``[analysis]``, in the docs' order
ANALYSES = tuple(study_analyses())
#: metric name -> (type, meaning), per analysis (``compare``: per compared controller, see
#: :data:`COMPARE_COLUMNS`)
METRICS: dict[str, dict[str, tuple[str, str]]] = {
    k: dict(a.metrics) for k, a in study_analyses().items() if not a.per_controller}
#: per controller of a comparison (metric ``<controller>.<column>``)
COMPARE_COLUMNS: dict[str, tuple[str, str]] = dict(study_analyses()["compare"].metrics)
#: options a parameter may not vary (the metric columns depend on them)
FIXED_OPTIONS = tuple(o for a in study_analyses().values() for o in a.fixed)


def analysis_function(kind: str):
    """The public function that runs analysis ``kind``."""
    return study_analyses()[kind].function


def check_options(kind: str, o: BaseModel, case) -> None:
    """The options by the rules of the analysis' own function (:mod:`dcmg.arguments`: a value it
    would refuse at every point is refused here, before any point runs), then what depends on the
    base case (InputError)."""
    from ..arguments import check_arguments

    a = study_analyses()[kind]
    check_arguments(a.function, o.model_dump(), where=kind)
    if a.check is not None:
        a.check(o, case)


def option_model(kind: str) -> type[BaseModel]:
    return study_analyses()[kind].options


def metric_types(kind: str, options: dict) -> dict[str, str]:
    """Every metric of ``kind`` (with these options) and its type."""
    return study_analyses()[kind].metric_types(options)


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


def validation_error(e: ValidationError, source: str, prefix: str = "") -> InputError:
    """The first error of a pydantic validation as one line: ``source: field = value: rule``
    (``prefix`` before the field's name)."""
    err = e.errors()[0]
    loc = prefix + ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in err["loc"]
                   if not (isinstance(p, str) and ("[" in p or p in ("float", "str", "int"))))
    loc = loc.replace(".[", "[")
    msg = err["msg"]
    msg = msg[0].lower() + msg[1:]
    if err["type"] == "missing":
        return InputError(f"{source}: {loc}: required field is missing")
    if err["type"] == "extra_forbidden":
        return InputError(f"{source}: {loc}: unknown field")
    val = err.get("input")
    shown = "" if isinstance(val, dict) else f" = {val!r:.80}"
    return InputError(f"{source}: {loc}{shown}: {msg.removeprefix('value error, ')}")


def validated_options(kind: str, options: dict, source: str) -> BaseModel:
    """``options`` of analysis ``kind`` validated by its options' schema (one-line
    :class:`~dcmg.errors.InputError` naming ``source`` and the option when not)."""
    try:
        return option_model(kind).model_validate(as_declared(kind, options))
    except ValidationError as e:
        raise validation_error(e, source) from None


def run_analysis(kind: str, case, options: dict | None = None) -> dict[str, Any]:
    """Run analysis ``kind`` on ``case`` with ``options`` (its ``[analysis]`` options, defaults
    for the rest) and return all its metrics: one point of a study (``dcmg metrics``)."""
    a = study_analyses()[kind]
    return a.run(case, validated_options(kind, options or {}, f"analysis {kind!r}"))
