"""Study files (TOML): schema, validation and the table of points (pure: no I/O but reading the file).

A study is a base case, fixed overrides, the parameters to vary, one analysis per point and the
metrics to keep (docs/studies.md)::

    [study]
    name = "tau-p"
    case = "paper4"            # a built-in case or a case file (relative to the study file)
    scheme = "4"
    seed = 0                   # of the random draws
    samples = 100              # random draws (with random parameters)

    [set]                      # overrides for every point
    "scenario.t_end" = 60.0

    [[parameter]]
    path = "controller.tau_p"  # any dotted path, "scheme", or "analysis.<option>"
    range = [1.0, 100.0, 20]   # or values = [...], or a distribution: uniform, normal, ...
    log = true

    [analysis]
    kind = "eig"               # simulate | equilibrium | certify | eig | compare | probe
    metrics = ["max_real"]     # default: all of the analysis's metrics

The points are the Cartesian product of the deterministic parameters (``values`` and ``range``, in
file order, the last varying fastest) times ``samples`` random draws; every grid point gets the same
draws (common random numbers), so that differences between grid points are not sampling noise.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, model_validator

from ..arguments import FilePath, checked
from ..errors import InputError
from .analyses import (
    ANALYSES,
    FIXED_OPTIONS,
    check_options,
    metric_names,
    option_model,
    validation_error,
)

#: the largest study (points; the table of points is held in memory)
MAX_POINTS = 1_000_000
#: parameter keys that give random draws
RANDOM = ("uniform", "normal", "lognormal", "choice", "integers")
#: parameter keys that give a list of values
LISTS = ("values", "range")

#: numbers as TOML writes them: a string, a bool or (for an integer) a float is refused, not read
Num = Annotated[float, Strict()]
Int = Annotated[int, Strict()]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class StudyMeta(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", max_length=100)
    description: str = ""
    case: str = Field(min_length=1)
    scheme: str | None = None
    seed: Int = Field(0, ge=0, lt=2 ** 63)
    samples: Int | None = Field(None, ge=1, le=MAX_POINTS)
    #: points per task ("auto": about 20 tasks per worker, at most 50 points each)
    chunk: Int | Literal["auto"] = "auto"


class ParameterIn(_Strict):
    path: str = Field(min_length=1)
    values: list[Any] | None = Field(None, min_length=1)
    range: tuple[Num, Num, Int] | None = None
    log: Annotated[bool, Strict()] = False
    uniform: tuple[Num, Num] | None = None
    normal: tuple[Num, Num] | None = None
    lognormal: tuple[Num, Num] | None = None
    choice: list[Any] | None = Field(None, min_length=1)
    integers: tuple[Int, Int] | None = None

    @model_validator(mode="after")
    def _one_kind(self):
        given = [k for k in (*LISTS, *RANDOM) if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of {', '.join((*LISTS, *RANDOM))} (got "
                             f"{', '.join(given) or 'none'})")
        if self.log and self.range is None:
            raise ValueError("log = true goes with range")
        if self.range is not None:
            a, b, n = self.range
            if n < 1 or not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError("range = [start, stop, n] needs finite start and stop, n >= 1")
            if self.log and (a <= 0 or b <= 0):
                raise ValueError("a log range needs start > 0 and stop > 0")
        for k in ("uniform", "normal", "lognormal"):
            v = getattr(self, k)
            if v is not None:
                if not all(math.isfinite(x) for x in v):
                    raise ValueError(f"{k} needs finite numbers")
                if k == "uniform" and not v[0] < v[1]:
                    raise ValueError("uniform = [low, high] needs low < high")
                if k != "uniform" and not v[1] >= 0:
                    raise ValueError(f"{k} = [center, spread] needs spread >= 0")
                if k == "lognormal" and not v[0] > 0:
                    raise ValueError("lognormal = [median, sigma] needs median > 0")
        if self.integers is not None and not self.integers[0] <= self.integers[1]:
            raise ValueError("integers = [low, high] needs low <= high (both included)")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in (*LISTS, *RANDOM) if getattr(self, k) is not None)

    @property
    def random(self) -> bool:
        return self.kind in RANDOM

    @property
    def count(self) -> int:
        """How many values a deterministic parameter has (without making them)."""
        return len(self.values) if self.values is not None else int(self.range[2])

    def grid(self) -> list:
        """The values of a deterministic parameter."""
        if self.values is not None:
            return list(self.values)
        a, b, n = self.range
        xs = np.geomspace(a, b, n) if self.log else np.linspace(a, b, n)
        return [float(x) for x in xs]

    def draw(self, rng: np.random.Generator, n: int) -> list:
        """``n`` random draws of a random parameter."""
        k = self.kind
        if k == "uniform":
            return [float(x) for x in rng.uniform(*self.uniform, size=n)]
        if k == "normal":
            return [float(x) for x in rng.normal(*self.normal, size=n)]
        if k == "lognormal":     # [median, sigma of the log]
            med, s = self.lognormal
            return [float(x) for x in med * np.exp(s * rng.standard_normal(n))]
        if k == "integers":
            return [int(x) for x in rng.integers(self.integers[0], self.integers[1] + 1, size=n)]
        idx = rng.integers(0, len(self.choice), size=n)
        return [self.choice[i] for i in idx]


class AnalysisIn(BaseModel):
    model_config = ConfigDict(extra="allow")
    kind: Literal[tuple(ANALYSES)]  # type: ignore[valid-type]
    metrics: list[str] | None = Field(None, min_length=1)


class StudyIn(_Strict):
    study: StudyMeta
    set: dict[str, Any] = {}
    parameter: list[ParameterIn] = []
    analysis: AnalysisIn


class Study:
    """A validated study: its spec, the base case's raw TOML and the table of points."""

    def __init__(self, spec: StudyIn, raw_case: dict, case_source: str, source: str,
                 text: str):
        self.spec = spec
        self.raw_case = raw_case
        self.case_source = case_source
        self.source = source
        self.text = text
        self.options = {k: v for k, v in (spec.analysis.model_extra or {}).items()}
        self.kind = spec.analysis.kind
        self.metrics = list(spec.analysis.metrics or metric_names(self.kind, self.options))
        #: (origin, text) of every controller plug-in read in this process when the study was
        #: parsed (``--plugin``, :func:`dcmg.load_plugin`): the workers register them before a
        #: point
        from ..plugins import SOURCES

        self.plugins = sorted(SOURCES.items())

    @property
    def name(self) -> str:
        return self.spec.study.name

    @property
    def params(self) -> list[str]:
        return [p.path for p in self.spec.parameter]

    @property
    def digest(self) -> str:
        """SHA-256 of what determines the points and their results: the study without its
        description and chunk size, and the case."""
        spec = self.spec.model_dump(mode="json")
        spec["study"] = {k: v for k, v in spec["study"].items() if k not in ("description", "chunk")}
        what = {"study": spec, "case": self.raw_case}
        if self.plugins:
            what["plugins"] = [text for _, text in self.plugins]
        blob = json.dumps(what, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()

    def n_points(self) -> int:
        grid = [p.count for p in self.spec.parameter if not p.random]
        return math.prod(grid) * (self.spec.study.samples or 1)

    def points(self) -> list[dict]:
        """Every point's parameter values, in point order (the point id is the list index)."""
        det = [p for p in self.spec.parameter if not p.random]
        rnd = [p for p in self.spec.parameter if p.random]
        n_s = self.spec.study.samples or 1
        rng = np.random.default_rng(self.spec.study.seed)
        draws = {p.path: p.draw(rng, n_s) for p in rnd}
        out = []
        for combo in itertools.product(*[p.grid() for p in det]):
            base = dict(zip([p.path for p in det], combo, strict=True))
            for s in range(n_s):
                pt = dict(base)
                for p in rnd:
                    pt[p.path] = draws[p.path][s]
                out.append({path: (str(pt[path]) if path == "scheme" else pt[path])
                            for path in self.params})
        return out

    def point_inputs(self, values: dict) -> tuple[str | None, dict, dict]:
        """A point's scheme, case overrides and analysis options."""
        return split_point(values, self.spec.study.scheme, self.spec.set, self.options)


def split_point(values: dict, scheme: str | None, fixed: dict, options: dict
                ) -> tuple[str | None, dict, dict]:
    """A point's parameter values split into its scheme, its case overrides (``fixed`` updated)
    and its analysis options (``options`` updated)."""
    over, opts = dict(fixed), dict(options)
    for path, v in values.items():
        if path == "scheme":
            scheme = None if v is None else str(v)
        elif path.startswith("analysis."):
            opts[path.removeprefix("analysis.")] = v
        else:
            over[path] = v
    return scheme, over, opts


def parse_study(text: str, source: str, base_dir: Path | None = None) -> Study:
    """Validate a study (TOML text): its schema, its base case, every parameter path, the
    analysis options and metric names. One-line :class:`InputError` naming the file and field."""
    import tomllib

    from ..casefile import build_case, read_toml, set_path
    from ..cases import builtin_names, builtin_raw

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source}: malformed TOML: {e}") from None
    except RecursionError:
        raise InputError(f"{source}: malformed TOML: nested too deeply") from None
    try:
        spec = StudyIn.model_validate(raw)
    except ValidationError as e:
        raise validation_error(e, source) from None
    from ..casefile import flatten_paths

    spec.set = flatten_paths(spec.set, f"{source}: set")   # a dotted key is a nested table

    meta = spec.study
    if meta.chunk != "auto" and not 1 <= meta.chunk <= 10_000:
        raise InputError(f"{source}: study.chunk = {meta.chunk}: must be 'auto' or in [1, 10000]")
    if meta.case in builtin_names():
        raw_case, case_source = builtin_raw(meta.case), meta.case
    else:
        p = Path(meta.case)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise InputError(f"{source}: study.case = {meta.case!r}: neither a built-in case "
                             f"({', '.join(builtin_names())}) nor a case file")
        raw_case, case_source = read_toml(p), str(p.resolve())
    rnd = [p for p in spec.parameter if p.random]
    if rnd and meta.samples is None:
        raise InputError(f"{source}: study.samples: required with random parameters "
                         f"({', '.join(p.path for p in rnd)})")
    if meta.samples is not None and not rnd:
        raise InputError(f"{source}: study.samples = {meta.samples}: needs a random parameter "
                         "(uniform, normal, lognormal, choice or integers)")
    seen = set()
    for k, p in enumerate(spec.parameter):
        if p.path in seen:
            raise InputError(f"{source}: parameter[{k}].path = {p.path!r}: given twice")
        seen.add(p.path)
        if p.path in spec.set:
            raise InputError(f"{source}: parameter[{k}].path = {p.path!r}: also fixed in [set]")
    try:
        study = Study(spec, raw_case, case_source, source, text)
    except ValueError as e:
        raise InputError(f"{source}: {e}") from None
    # the analysis: option names and types, metric names
    opt_model = option_model(study.kind)
    for k, p in enumerate(spec.parameter):
        if p.path.startswith("analysis."):
            name = p.path.removeprefix("analysis.")
            if name not in opt_model.model_fields:
                raise InputError(f"{source}: parameter[{k}].path = {p.path!r}: {study.kind} has no "
                                 f"option {name!r} (known: {', '.join(opt_model.model_fields)})")
            if name in FIXED_OPTIONS:
                raise InputError(f"{source}: parameter[{k}].path = {p.path!r}: cannot vary (the "
                                 "metric columns depend on it): run one study per value")
    for path in spec.set:
        if path == "scheme" or path.startswith("analysis."):
            raise InputError(f"{source}: set.{path}: [set] takes case paths; give the scheme in "
                             "[study] and the analysis options in [analysis]")
    try:
        opt_model.model_validate(study.options)
    except ValidationError as e:
        raise validation_error(e, source, prefix="analysis.") from None
    known = metric_names(study.kind, study.options)
    for name in study.metrics:
        if name not in known:
            raise InputError(f"{source}: analysis.metrics: unknown metric {name!r} for "
                             f"{study.kind} (known: {', '.join(known)})")
    n = study.n_points()
    if n > MAX_POINTS:
        raise InputError(f"{source}: {n} points: a study may have at most {MAX_POINTS}")
    # the base case and every path (checked with the parameter's first value on a copy)
    probe_raw = copy.deepcopy(raw_case)
    for path, v in spec.set.items():
        try:
            set_path(probe_raw, path, v, case_source, origin="[set]")
        except InputError as e:
            raise InputError(f"{source}: {str(e).removeprefix(case_source + ': ')}") from None
    try:
        base = build_case(copy.deepcopy(raw_case), case_source, meta.scheme, dict(spec.set))
    except InputError as e:
        raise InputError(f"{source}: the base case: {e}") from None
    try:
        check_options(study.kind, opt_model.model_validate(study.options), base)
    except InputError as e:
        raise InputError(f"{source}: analysis: {str(e).removeprefix(case_source + ': ')}") from None
    variants = list((raw_case.get("variants") or {}).keys())
    for k, p in enumerate(spec.parameter):
        if p.path == "scheme":
            if p.kind not in ("values", "choice"):
                raise InputError(f"{source}: parameter[{k}]: the scheme takes values or choice, "
                                 f"not {p.kind}")
            bad = [v for v in (p.values or p.choice) if str(v) not in variants]
            if bad:
                raise InputError(f"{source}: parameter[{k}].values: scheme {bad[0]!r}: unknown "
                                 f"(known: {', '.join(variants) or 'none'})")
            continue
        if p.path.startswith("analysis."):
            continue
        try:
            set_path(probe_raw, p.path, 0.0, case_source, origin=f"parameter[{k}].path")
        except InputError as e:
            raise InputError(f"{source}: {str(e).removeprefix(case_source + ': ')}") from None
    return study


@checked(path=FilePath())
def load_study(path: str | Path) -> Study:
    """Read and validate a study file."""
    from ..casefile import read_text

    p = Path(path)
    return parse_study(read_text(p, "study file"), str(p), p.parent)
