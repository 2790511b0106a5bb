"""Case files (TOML): schema, validation, variants, ``--set`` overrides, and the build into core objects.

This is the input edge. Every mistake becomes one :class:`~dcmg.errors.InputError` line naming the
file, the field, the value and the rule it breaks. The full reference is ``docs/case-file.md``.
"""

from __future__ import annotations

import copy
import functools
import math
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from .arguments import AnyOf, FilePath, Integer, Table, Text, Unchecked, checked
from .case import Case
from .controllers import CONTROLLERS, Controller, make_controller
from .controllers.params import Band, resolve_symbolic
from .controllers.registry import PARAMS, TYPE_DEFAULT, TYPE_FIELD, VERSION
from .converter import MODELS as CONVERTER_MODELS
from .converter import PARAMS as CONVERTER_PARAMS
from .converter import Converter
from .converter import problems as converter_problems
from .errors import InputError, InputTypeError, ModelError
from .events import LOAD_FIELDS, Event, Scenario, operating_point, validate_event, windows
from .links import LINK_FIELDS, LinkModel
from .links import problems as link_problems
from .loads import V_P_DEFAULT
from .network import Network

Num = Annotated[float, Field(allow_inf_nan=False)]
Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Value = float | str  # a number or a symbolic expression such as "V_max" or "0.7 D"


def Range(lo: float, hi: float, unit: str, lo_open: bool = False):  # noqa: N802
    """A float within the plausibility bounds ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``) of a
    physical quantity in ``unit``: values outside are input mistakes (1e300 ohm, 1e-300 H), and
    they would overflow the solvers."""

    def check(v: float) -> float:
        if (v <= lo if lo_open else v < lo) or v > hi:
            raise ValueError(f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}] {unit} "
                             "(plausibility bound)")
        return v

    return Annotated[float, Field(allow_inf_nan=False), AfterValidator(check)]


# plausibility bounds of the physical inputs (SI), declared once here and used by the schema below
Volts = Range(1.0, 1e7, "V")
Ohms = Range(1e-9, 1e6, "ohm")
Henries = Range(1e-12, 1e3, "H")
Farads = Range(1e-12, 1e3, "F")
Amps = Range(1e-6, 1e7, "A")
AmpsOrZero = Range(0.0, 1e7, "A")
Siemens = Range(0.0, 1e6, "S")
WattsOrZero = Range(0.0, 1e12, "W")
Threshold = Range(0.01, 1e7, "V")
PerUnitValue = Range(1e-9, 1e9, "p.u.", lo_open=True)
Factor = Range(0.0, 1e6, "(a factor)")
PosFactor = Range(0.0, 1e6, "(a factor)", lo_open=True)
Seconds = Range(0.0, 1e7, "s")
RunLength = Range(0.0, 1e7, "s", lo_open=True)
Weight = Range(1e-9, 1e9, "(a link weight)")


def _name_rule(v: str) -> str:
    if not v or v != v.strip() or any(c in v for c in ". \t\n\r") or not v.isprintable():
        raise ValueError("a name must be non-empty, without spaces or '.', so that dotted paths "
                         "(--set, event targets) can name it")
    return v


def _dg_name_rule(v: str) -> str:
    _name_rule(v)
    if "-" in v:
        raise ValueError("a DG name cannot contain '-' (links are named <dg>-<dg>)")
    return v


Name = Annotated[str, AfterValidator(_name_rule)]
DGName = Annotated[str, AfterValidator(_dg_name_rule)]
PerDG = Value | list[Value]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True, strict=True)


class CaseMeta(_Strict):
    name: str
    description: str = ""
    V_n: Volts
    default_variant: str | None = None


class PerUnit(_Strict):
    R: Ohms | None = Field(None, description="resistance base [ohm]")
    L: Henries | None = Field(None, description="inductance base [H]")


class BusIn(_Strict):
    name: Name
    C: Farads = Field(description="shunt capacitance [F]")


class _RL(_Strict):
    R: Ohms | None = None
    L: Henries | None = None
    R_pu: PerUnitValue | None = None
    L_pu: PerUnitValue | None = None


class LineIn(_RL):
    name: Name
    from_: str = Field(alias="from")
    to: str


class DGIn(_RL):
    name: DGName
    bus: str
    I_rated: Amps = Field(description="rated current [A]")


class LoadIn(_Strict):
    name: Name
    bus: str
    G: Siemens = Field(0.0, description="constant conductance [S]")
    I_cte: AmpsOrZero = Field(0.0, description="constant current [A]")
    P: WattsOrZero = Field(0.0, description="constant power [W] (P / V above V_P, a conductance "
                                             "below it)")
    V_P: Threshold | None = Field(None, description="threshold of the constant-power part [V] "
                                                     "(default 0.7 V_n)")


LinkSeconds = Range(0.0, 1e4, "s")


class LinkIn(_Strict):
    """Overrides of the link model for one link (``[communication.link."DG1-DG2"]``)."""

    period: LinkSeconds | None = None
    jitter: LinkSeconds | None = None
    delay: LinkSeconds | None = None
    loss: Range(0.0, 1.0, "(a probability)") | None = None


class CommIn(_Strict):
    links: list[Annotated[list[str], Field(min_length=2, max_length=2)]] | None = None
    weights: list[Weight] | None = None
    adjacency: list[list[Range(0.0, 1e9, "(a link weight)")]] | None = None
    # the link model (dcmg.links): defaults for every link, overrides per link
    period: LinkSeconds = Field(0.0, description="sampling period [s] (0: continuous)")
    jitter: LinkSeconds = Field(0.0, description="largest sampling jitter [s]")
    delay: LinkSeconds = Field(0.0, description="transport delay [s]")
    loss: Range(0.0, 1.0, "(a probability)") = Field(0.0, description="packet-loss probability")
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    link: dict[str, LinkIn] = {}


def _controller_model():
    """The ``[controller]`` schema, generated from the parameter registry: each field's type
    (a number, a symbolic value where allowed, a per-DG list where allowed) and default."""
    from pydantic import create_model

    fields: dict[str, Any] = {TYPE_FIELD: (str | list[str], TYPE_DEFAULT)}
    for p in PARAMS.values():
        if p.per_dg:        # finiteness and bounds are checked after resolving (one message)
            one = Value if p.symbolic else float
            kind = one | list[one]
        else:
            kind = Value if p.symbolic else Num
        if p.default is None:
            kind = kind | None
        fields[p.name] = (kind, p.default)
    return create_model("ControllerIn", __base__=_Strict, **fields)


ControllerIn = _controller_model()


def _converter_model():
    """The ``[converter]`` schema, generated from :data:`dcmg.converter.PARAMS`: ``model`` (one
    name or one per DG) and each parameter as a number or a per-DG list (bounds checked after)."""
    from pydantic import create_model

    fields: dict[str, Any] = {"model": (str | list[str], CONVERTER_MODELS[0])}
    for p in CONVERTER_PARAMS.values():
        kind = float | list[float]
        fields[p.name] = ((kind | None), p.default)
    return create_model("ConverterIn", __base__=_Strict, **fields)


ConverterIn = _converter_model()


class ScaleIn(_Strict):
    I_rated: PosFactor = 1.0
    G: Factor = 1.0
    I_cte: Factor = 1.0
    P: Factor = 1.0


class ScenarioIn(_Strict):
    t_end: RunLength = 10.0
    lambda0: Literal["zero", "equilibrium"] = "zero"
    start: Literal["network", "equilibrium"] = "network"


class EventIn(_Strict):
    t: Seconds
    action: Literal["activate", "scale", "set", "disconnect", "connect"]
    target: str | None = None
    until: Seconds | None = None
    factor: Factor | None = None
    value: Range(0.0, 1e7, "S or A") | None = None


class OperatingPointIn(_Strict):
    description: str = ""
    disconnect: list[str] = []


class CaseIn(_Strict):
    case: CaseMeta
    per_unit: PerUnit = PerUnit()
    bus: list[BusIn]
    line: list[LineIn] = []
    dg: list[DGIn]
    load: list[LoadIn] = []
    communication: CommIn = CommIn()
    controller: ControllerIn = ControllerIn()
    converter: ConverterIn = ConverterIn()
    scale: ScaleIn = ScaleIn()
    scenario: ScenarioIn = ScenarioIn()
    event: list[EventIn] = []
    variants: dict[str, dict[str, Any]] = {}
    operating_points: dict[str, OperatingPointIn] = {}


#: keys of a [variants.<name>] table that describe it rather than set a parameter
VARIANT_META = ("description", "paper_assumption4", "paper_says")

#: sections that are lists of named tables (addressed by name in dotted paths)
_LISTS = {"bus": BusIn, "line": LineIn, "dg": DGIn, "load": LoadIn, "event": EventIn}
_TABLES = {"case": CaseMeta, "per_unit": PerUnit, "communication": CommIn,
           "controller": ControllerIn, "converter": ConverterIn, "scale": ScaleIn,
           "scenario": ScenarioIn}
_SCHEMA = {"version": VERSION[0], "case": CaseIn}


def _case_model() -> type[BaseModel]:
    """The case-file schema for the controllers registered now (rebuilt after a registration:
    a plug-in's parameters are fields of ``[controller]`` like the shipped ones)."""
    if _SCHEMA["version"] != VERSION[0]:
        from pydantic import create_model

        ctrl = _controller_model()
        _TABLES["controller"] = ctrl
        _SCHEMA["case"] = create_model("CaseIn", __base__=CaseIn, controller=(ctrl, ctrl()))
        _SCHEMA["version"] = VERSION[0]
    return _SCHEMA["case"]

# --- reading -------------------------------------------------------------------------------------


#: largest case file read (the 10,000-bus generated feeders are about 3 MB)
MAX_CASE_BYTES = 64 * 2 ** 20


def read_text(path: str | Path, what: str = "case file") -> str:
    """A TOML file's text: readable, at most :data:`MAX_CASE_BYTES`, UTF-8 (one-line
    :class:`InputError` naming the file otherwise)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read {what} ({e.strerror or e})") from None
    if len(data) > MAX_CASE_BYTES:
        raise InputError(f"{p}: {len(data)} bytes: a {what} may have at most {MAX_CASE_BYTES} "
                         "bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError(f"{p}: line {line}: not UTF-8 text (byte {data[e.start]:#04x}); TOML files "
                         "are UTF-8") from None


def read_toml(path: str | Path) -> dict:
    """Parse a TOML case file (one-line :class:`InputError` on failure)."""
    p = Path(path)
    text = read_text(p)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{p}: malformed TOML: {e}") from None
    except RecursionError:
        raise InputError(f"{p}: malformed TOML: nested too deeply") from None


def parse_cli_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (number, array, bool, quoted string) or a bare word."""
    try:
        return tomllib.loads(f"x = {text}")["x"]
    except tomllib.TOMLDecodeError:
        return text.strip()


# --- dotted paths ----------------------------------------------------------------------------


def flatten_paths(d: dict, where: str, prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted paths (``{"a": {"b": 1}}`` -> ``{"a.b": 1}``). A path given twice,
    as a quoted key (``"a.b" = 1``) and as a dotted one (``a.b = 2``), is an InputError naming
    ``where``: TOML allows both in one table, and one would silently win."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        items = flatten_paths(v, where, key + ".").items() if isinstance(v, dict) else [(key, v)]
        for path, val in items:
            if path in out:
                raise InputError(f"{where}.{path}: given twice (as a quoted and as a dotted key): "
                                 "give it once")
            out[path] = val
    return out


def _model_fields(model) -> dict[str, str]:
    """Map accepted keys (names and aliases) to field names."""
    keys = {}
    for name, f in model.model_fields.items():
        keys[f.alias or name] = name
        keys[name] = name
    return keys


def set_path(raw: dict, path: str, value: Any, source: str, origin: str = "--set") -> None:
    """Set ``value`` at dotted ``path`` in the raw case dictionary (validated against the schema).

    Paths: ``controller.<field>``, ``scale.<field>``, ``scenario.t_end``, ``case.V_n``,
    ``per_unit.<R|L>``, ``<bus|line|dg|load>.<name>.<field>``, ``communication.<field>``,
    ``event.<index>.<field>`` (events by their 0-based index in the file, as validation errors
    name them: ``event.1.factor`` is the second ``[[event]]``'s factor).
    """
    if not isinstance(path, str):
        raise InputTypeError(f"{source}: {origin} {path!r}: a parameter path is a dotted string")
    parts = path.split(".")
    bad = f"{source}: {origin} {path}"
    head = parts[0]
    _case_model()
    if head in _TABLES and len(parts) == 2:
        fields = _model_fields(_TABLES[head])
        if parts[1] not in fields:
            raise InputError(
                f"{bad}: unknown field '{parts[1]}' in [{head}] "
                f"(known: {', '.join(sorted(set(fields.values())))})"
            )
        raw.setdefault(head, {})[parts[1]] = value
        return
    if head in _LISTS and head != "event" and len(parts) == 3:
        items = raw.get(head, [])
        match = [it for it in items if str(it.get("name")) == parts[1]]
        if not match:
            names = ", ".join(str(it.get("name")) for it in items)
            raise InputError(f"{bad}: no {head} named '{parts[1]}' (known: {names})")
        fields = _model_fields(_LISTS[head])
        if parts[2] not in fields or parts[2] == "name":
            raise InputError(
                f"{bad}: unknown field '{parts[2]}' for a {head} "
                f"(known: {', '.join(sorted(set(fields.values()) - {'name'}))})"
            )
        match[0][parts[2]] = value
        return
    if head == "event" and len(parts) == 3:     # events have no names: their index in the file
        items = raw.get("event", [])
        if not (parts[1].isdigit() and int(parts[1]) < len(items)):
            raise InputError(f"{bad}: no event {parts[1]!r}: events are addressed by their index "
                             f"in the file, 0 to {len(items) - 1}" if items else
                             f"{bad}: the case has no [[event]]")
        fields = _model_fields(EventIn)
        if parts[2] not in fields:
            raise InputError(f"{bad}: unknown field '{parts[2]}' for an event "
                             f"(known: {', '.join(sorted(set(fields.values())))})")
        items[int(parts[1])][parts[2]] = value
        return
    known = ", ".join([f"{t}.<field>" for t in _TABLES] + [f"{t}.<name>.<field>" for t in _LISTS
                                                            if t != "event"] + ["event.<index>.<field>"])
    raise InputError(f"{bad}: unknown path (known forms: {known})")


# --- validation ------------------------------------------------------------------------------


def _loc_text(loc: tuple, raw: dict) -> str:
    out, node = [], raw
    for part in loc:
        if isinstance(part, int):
            name = node[part].get("name") if isinstance(node, list) and isinstance(
                node[part], dict) else None
            out[-1] = f"{out[-1]}[{name if name is not None else part}]" if out else str(part)
            node = node[part] if isinstance(node, list) else node
        else:
            out.append(str(part))
            node = node.get(part, {}) if isinstance(node, dict) else {}
    return ".".join(out)


def _loc_value(loc: tuple, raw: Any) -> Any:
    node = raw
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _first_error(e: ValidationError, raw: dict, source: str) -> InputError:
    err = e.errors()[0]
    # drop the union-branch tags pydantic appends to a location ('float', 'str', 'list[...]')
    loc = tuple(p for p in err["loc"]
                if not (isinstance(p, str) and ("[" in p or p in ("float", "str"))))
    path = _loc_text(loc, raw)
    msg = err["msg"]
    if err["type"] == "missing":
        return InputError(f"{source}: {path}: required field is missing")
    if err["type"] == "extra_forbidden":
        return InputError(f"{source}: {path}: unknown field")
    val = err.get("input", _loc_value(loc, raw))
    return InputError(f"{source}: {path} = {val!r}: {msg[0].lower() + msg[1:]}")


def _resolve(value, band: Band, source: str, path: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{source}: {path} = {value!r}: must be a number")
    if isinstance(value, int | float):
        return float(value)
    v = resolve_symbolic(str(value), band) if band is not None else None
    if v is None:
        raise InputError(
            f"{source}: {path} = {value!r}: must be a number or '<factor> <symbol>' with symbol "
            "one of V*, V_max, V_min, V_n, D"
        )
    return v


def _per_dg(value, n: int, symbols: Band | None, source: str, path: str) -> np.ndarray:
    if isinstance(value, list):
        if len(value) != n:
            raise InputError(
                f"{source}: {path} = {value!r}: a per-DG list needs {n} entries, got {len(value)}"
            )
        arr = np.array([_resolve(v, symbols, source, f"{path}[{i}]") for i, v in enumerate(value)])
    else:
        arr = np.full(n, _resolve(value, symbols, source, path))
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{source}: {path} = {value!r}: must be finite")
    return arr


def _require(ok, source, path, value, rule):
    if not np.all(ok):
        raise InputError(f"{source}: {path} = {value!r}: {rule}")


# --- building --------------------------------------------------------------------------------


def _rl(item: _RL, base: PerUnit, source: str, where: str) -> tuple[float, float]:
    out = []
    for q in ("R", "L"):
        si, pu = getattr(item, q), getattr(item, f"{q}_pu")
        if (si is None) == (pu is None):
            raise InputError(f"{source}: {where}: give exactly one of {q} (SI) or {q}_pu")
        if pu is not None:
            b = getattr(base, q)
            if b is None:
                raise InputError(
                    f"{source}: {where}.{q}_pu = {pu!r}: needs a base per_unit.{q} in [per_unit]"
                )
            out.append(pu * b)
        else:
            out.append(si)
    return out[0], out[1]


def build_case(raw: dict, source: str = "<case>", variant: str | None = None,
               overrides: dict[str, Any] | None = None, check_variants: bool = True) -> Case:
    """Validate a raw case dictionary, apply a variant and overrides, and build a :class:`Case`
    (see :func:`_build_case`); a structure nested too deeply is an input error."""
    try:
        return _build_case(raw, source, variant, overrides, check_variants)
    except RecursionError:
        raise InputError(f"{source}: nested too deeply to be a case file") from None


def _build_case(raw: dict, source: str = "<case>", variant: str | None = None,
                overrides: dict[str, Any] | None = None, check_variants: bool = True) -> Case:
    """Validate a raw case dictionary, apply a variant and overrides, and build a :class:`Case`.

    The case without a variant is validated first (so the variant and the overrides are applied to
    a well-formed case), and with ``check_variants`` every other variant is built too, so that a
    mistake in a variant is found when the file is loaded, not when the variant is first used.

    Parameters
    ----------
    raw : dict
        Parsed TOML.
    source : str
        Name used in error messages (file path or built-in case name).
    variant : str, optional
        Key of ``[variants]`` to apply (``case.default_variant`` when omitted).
    overrides : dict, optional
        Dotted path -> value, applied after the variant (``--set``).
    check_variants : bool
        Also build every other variant of the case (a rebuild for a sweep skips it).
    """
    if not isinstance(raw, dict):
        raise InputTypeError(f"{source}: a case is a table (dict) of sections, got "
                             f"{type(raw).__name__}")
    if not isinstance(source, str):
        raise InputTypeError(f"source = {source!r}: must be a string")
    if overrides is not None and not isinstance(overrides, dict):
        raise InputTypeError(f"{source}: overrides = {overrides!r}: must be a dict of dotted path "
                             "-> value")
    try:
        base = _case_model().model_validate(raw)
    except ValidationError as e:
        raise _first_error(e, raw, source) from None
    if check_variants:
        for name in base.variants:
            if name == variant or (variant is None and name == base.case.default_variant):
                continue
            try:
                _build_case(raw, source, name, None, check_variants=False)
            except InputError as e:
                msg = str(e).removeprefix(f"{source}: ")
                raise InputError(f"{source}: variants.{name}: {msg}") from None
    # the caller's dict is kept as the origin (never mutated here: the build works on a copy)
    origin = {"raw": raw, "source": source, "variant": variant, "overrides": dict(overrides or {})}
    raw = copy.deepcopy(raw)
    variants = raw.get("variants", {}) if isinstance(raw.get("variants", {}), dict) else {}
    if variant is None:
        variant = (raw.get("case") or {}).get("default_variant")
        variant = None if variant is None else str(variant)
    if variant is not None:
        if variant not in variants:
            known = ", ".join(variants) or "none"
            raise InputError(f"{source}: unknown scheme '{variant}' (known: {known})")
        for path, val in flatten_paths({k: v for k, v in variants[variant].items()
                                        if k not in VARIANT_META},
                                       f"{source}: variants.{variant}").items():
            set_path(raw, path, val, source, origin=f"variants.{variant}:")
    for path, val in (overrides or {}).items():
        set_path(raw, path, val, source)
    try:
        cin = _case_model().model_validate(raw)
    except ValidationError as e:
        raise _first_error(e, raw, source) from None

    net = _build_network(cin, source)
    ctrl = _build_controller(cin, net, source)
    scenario = _build_scenario(cin, net, source)
    if any(e.kind == "link" and e.field in LINK_FIELDS for e in scenario.events):
        net = replace(net, link_model=net.link_model.replace(copies=True))   # links change later
    # a communicating controller needs links only when it runs on two DGs or more: a lone DG has
    # nobody to talk to
    talk = sorted(t for t, idx in ctrl.groups.items()
                  if CONTROLLERS[t].communicates and len(idx) > 1)
    if talk and cin.communication.links is None and cin.communication.adjacency is None:
        raise InputError(f"{source}: communication: required (give links or adjacency): the "
                         f"controller(s) {', '.join(talk)} communicate between "
                         f"{', '.join(str(len(ctrl.groups[t])) for t in talk)} DGs")
    try:
        windows(net, scenario, ctrl.comm_groups())
    except ModelError as e:
        raise InputError(f"{source}: {e}") from None
    desc = cin.case.description
    if variant is not None and variants[variant].get("description"):
        desc = f"{desc} -- {variants[variant]['description']}"
    ops = {}
    for name, opi in cin.operating_points.items():
        units = []
        for k, t in enumerate(opi.disconnect):
            kind, idx, fld = _target(t, net, source, f"operating_points.{name}.disconnect[{k}]")
            if fld is not None:
                raise InputError(f"{source}: operating_points.{name}.disconnect[{k}] = {t!r}: "
                                 "needs a unit (dg.<name>, load.<name>, bus.<name>, line.<name>, link)")
            units.append((kind, idx))
        ops[name] = {"description": opi.description, "disconnect": units}
    meta = {k: v for k, v in variants.get(variant, {}).items() if k in VARIANT_META} \
        if variant is not None else {}
    case = Case(
        name=cin.case.name, network=net, controller=ctrl, scenario=scenario, description=desc,
        variant=variant, source=source, params={**cin.model_dump(by_alias=True), "variant_meta": meta},
        origin=origin, operating_points=ops, builder=functools.partial(_rebuild, origin),
    )
    for name, opi in ops.items():
        try:
            operating_point(case, opi["disconnect"])
        except ModelError as e:
            raise InputError(f"{source}: operating_points.{name}: {e}") from None
    return case


def rebuild(case: Case, overrides: dict[str, Any]) -> Case:
    """The case built again from its origin with extra dotted-path overrides (validated)."""
    return case.with_overrides(overrides)


def _rebuild(origin: dict, overrides: dict[str, Any]) -> Case:
    merged = {**origin["overrides"], **overrides}
    return build_case(origin["raw"], origin["source"], origin["variant"], merged,
                      check_variants=False)


def _names(items, kind, source):
    names = [it.name for it in items]
    seen = set()
    for n in names:
        if n in seen:
            raise InputError(f"{source}: {kind}[{n}].name = {n!r}: names must be unique")
        seen.add(n)
    return names


def _build_network(c: CaseIn, source: str) -> Network:
    buses = _names(c.bus, "bus", source)
    bidx = {n: i for i, n in enumerate(buses)}

    def bus_of(name, where):
        if name not in bidx:
            raise InputError(f"{source}: {where} = {name!r}: no such bus (known: "
                             f"{', '.join(buses)})")
        return bidx[name]

    lines = _names(c.line, "line", source)
    lf, lt, R_E, L_E = [], [], [], []
    for ln in c.line:
        a = bus_of(ln.from_, f"line[{ln.name}].from")
        b = bus_of(ln.to, f"line[{ln.name}].to")
        if a == b:
            raise InputError(f"{source}: line[{ln.name}].to = {ln.to!r}: a line needs two buses")
        r, l = _rl(ln, c.per_unit, source, f"line[{ln.name}]")
        lf.append(a), lt.append(b), R_E.append(r), L_E.append(l)
    dgs = _names(c.dg, "dg", source)
    if not dgs:
        raise InputError(f"{source}: dg: at least one DG is required")
    dbus, R_G, L_G, Ir = [], [], [], []
    for d in c.dg:
        dbus.append(bus_of(d.bus, f"dg[{d.name}].bus"))
        r, l = _rl(d, c.per_unit, source, f"dg[{d.name}]")
        R_G.append(r), L_G.append(l), Ir.append(d.I_rated * c.scale.I_rated)
    loads = _names(c.load, "load", source)
    lb = [bus_of(ld.bus, f"load[{ld.name}].bus") for ld in c.load]
    G = [ld.G * c.scale.G for ld in c.load]
    Ic = [ld.I_cte * c.scale.I_cte for ld in c.load]
    Pc = [ld.P * c.scale.P for ld in c.load]
    VP = [V_P_DEFAULT * c.case.V_n if ld.V_P is None else ld.V_P for ld in c.load]
    for ld, v in zip(c.load, VP, strict=True):
        if not v < c.case.V_n:
            raise InputError(f"{source}: load[{ld.name}].V_P = {v!r}: the constant-power threshold "
                             f"must be below case.V_n = {c.case.V_n:g} V")
    links, weights = _build_links(c.communication, dgs, source)
    f = np.array
    conv = _build_converter(c, dgs, source)
    lm = _build_link_model(c.communication, dgs, links, source)
    return Network(
        V_n=c.case.V_n, buses=tuple(buses), C=f([b.C for b in c.bus], float),
        lines=tuple(lines), line_from=f(lf, int), line_to=f(lt, int),
        R_line=f(R_E, float), L_line=f(L_E, float),
        dgs=tuple(dgs), dg_bus=f(dbus, int), R_dg=f(R_G, float), L_dg=f(L_G, float),
        I_rated=f(Ir, float), loads=tuple(loads), load_bus=f(lb, int),
        G_load=f(G, float), I_load=f(Ic, float), P_load=f(Pc, float), V_P_load=f(VP, float),
        links=f(links, int).reshape(-1, 2), link_weight=f(weights, float), converter=conv,
        link_model=lm,
    )


def _build_link_model(comm: CommIn, dgs: list[str], links: list, source: str) -> LinkModel:
    """``[communication]`` period, jitter, delay, loss, seed and the per-link overrides."""
    n = len(links)
    names = [f"{dgs[a]}-{dgs[b]}" for a, b in links]
    vals = {f: np.full(n, float(getattr(comm, f))) for f in LINK_FIELDS}
    given: dict[tuple[int, str], str] = {}        # (link, field) -> the key that set it
    for key, ov in comm.link.items():
        ab = key.split("-")
        k = next((q for q, (a, b) in enumerate(links) if len(ab) == 2
                  and {dgs[a], dgs[b]} == set(ab)), None)
        if k is None:
            raise InputError(f"{source}: communication.link.{key}: no such link (known: "
                             f"{', '.join(names) or 'none'})")
        for f in LINK_FIELDS:
            v = getattr(ov, f)
            if v is not None:
                if (k, f) in given:        # both orders of one link: which one counts is unsaid
                    raise InputError(f"{source}: communication.link.{key}.{f}: the link "
                                     f"{names[k]} is given twice (also as "
                                     f"communication.link.{given[k, f]}): give it once")
                given[k, f] = key
                vals[f][k] = float(v)
    for k in range(n):
        why = link_problems(*(vals[f][k] for f in LINK_FIELDS))
        if why:
            raise InputError(f"{source}: communication (link {names[k]}): {why}")
    lm = LinkModel(**vals, seed=int(comm.seed))
    return lm.replace(copies=bool(n and not lm.ideal_links.all()))


def _build_converter(c: CaseIn, dgs: list[str], source: str) -> Converter:
    """``[converter]``: the model per DG and its parameters (bounds and the loops' rules)."""
    ci, n = c.converter, len(dgs)
    models = _names_per_dg(ci.model, n, CONVERTER_MODELS, "converter.model", "converter model",
                           source)
    vals = {}
    for name, p in CONVERTER_PARAMS.items():
        raw, path = getattr(ci, name), f"converter.{name}"
        if raw is None:
            vals[name] = np.full(n, -np.inf if name == "d_min" else np.inf)
            continue
        arr = _per_dg(raw, n, None, source, path)
        ok = np.array([p.check(x) for x in arr])
        bad = raw if not isinstance(raw, list) else raw[int(np.argmin(ok))]
        _require(ok, source, path, bad, f"must be in {p.bounds_text} {p.unit}".rstrip())
        vals[name] = arr
    conv = Converter(averaged=np.array([m == "averaged" for m in models]), **vals)
    why = converter_problems(conv, dgs, c.case.V_n)
    if why:
        raise InputError(f"{source}: {why}")
    return conv


def _build_links(comm: CommIn, dgs: list[str], source: str):
    didx = {n: i for i, n in enumerate(dgs)}
    if comm.links is None and comm.adjacency is None:
        return [], []      # no communication (checked against the controllers by the caller)
    if (comm.links is None) == (comm.adjacency is None):
        raise InputError(f"{source}: communication: give exactly one of links or adjacency")
    pairs: dict[tuple[int, int], float] = {}
    if comm.adjacency is not None:
        A = np.array(comm.adjacency, float)
        if A.shape != (len(dgs), len(dgs)):
            raise InputError(f"{source}: communication.adjacency: must be {len(dgs)} x "
                             f"{len(dgs)} (one row per DG), got shape {A.shape}")
        if not np.allclose(A, A.T, rtol=1e-12, atol=0):
            i, j = np.argwhere(~np.isclose(A, A.T, rtol=1e-12, atol=0))[0]
            raise InputError(
                f"{source}: communication.adjacency[{i}][{j}] = {float(A[i, j])!r}: the "
                f"communication graph must be undirected (a_ij = a_ji, but a_ji = {float(A[j, i])!r};"
                " Assumption 1)")
        if np.any(np.diag(A) != 0):
            raise InputError(f"{source}: communication.adjacency: diagonal must be zero")
        for i, j in zip(*np.nonzero(np.triu(A)), strict=True):
            pairs[(int(i), int(j))] = float(A[i, j])
    else:
        w = comm.weights if comm.weights is not None else [1.0] * len(comm.links)
        if len(w) != len(comm.links):
            raise InputError(f"{source}: communication.weights: needs {len(comm.links)} entries "
                             f"(one per link), got {len(w)}")
        for k, ((a, b), wk) in enumerate(zip(comm.links, w, strict=True)):
            for n in (a, b):
                if n not in didx:
                    raise InputError(f"{source}: communication.links[{k}] = {[a, b]!r}: no DG "
                                     f"named {n!r} (known: {', '.join(dgs)})")
            i, j = didx[a], didx[b]
            if i == j:
                raise InputError(f"{source}: communication.links[{k}] = {[a, b]!r}: a link needs "
                                 "two distinct DGs")
            key = (min(i, j), max(i, j))
            if key in pairs:
                if pairs[key] != wk:
                    raise InputError(
                        f"{source}: communication.links[{k}] = {[a, b]!r}: weight {wk!r} differs "
                        f"from the reverse link's {pairs[key]!r}: the communication graph must be "
                        "undirected (Assumption 1)")
                raise InputError(f"{source}: communication.links[{k}] = {[a, b]!r}: duplicate "
                                 "link (links are undirected; list each pair once)")
            pairs[key] = float(wk)
    return [list(k) for k in pairs], list(pairs.values())


def _build_controller(c: CaseIn, net: Network, source: str) -> Controller:
    """Resolve every registry parameter (symbols, per-DG lists, derived defaults), check its bounds
    and each controller's rules between its parameters (:meth:`ControllerType.check`)."""
    ci = c.controller
    n = net.n_dg
    mu = ci.mu
    _require(0 < mu < 1, source, "controller.mu", mu, "must be in (0, 1)")
    band = Band(net.V_n, mu)
    types = _controller_types(getattr(ci, TYPE_FIELD), net, source)
    vals: dict[str, Any] = {"mu": mu}
    for name, p in PARAMS.items():
        if name == "mu":
            continue
        raw = getattr(ci, name)
        path = f"controller.{name}"
        if raw is None:
            raw = p.default_for(band)
        if p.per_dg:
            arr = _per_dg(raw, n, band, source, path)
            ok = np.array([p.check(x, band) for x in arr])
            bad = raw if not isinstance(raw, list) else raw[int(np.argmin(ok))]
            _require(ok, source, path, bad, f"must be in {p.bounds_for(band)}")
            vals[name] = arr
        else:
            v = _resolve(raw, band, source, path)
            _require(math.isfinite(v) and p.check(v, band), source, path, raw,
                     f"must be in {p.bounds_for(band)}")
            vals[name] = v
    for t, idx in _groups(types).items():
        why = CONTROLLERS[t].check(vals, idx, band, net.dgs)
        if why is not None:
            raise InputError(f"{source}: {why}")
    return make_controller(net.V_n, types, vals)


def _groups(types: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Controller name -> indices of its DGs."""
    return {t: np.flatnonzero([x == t for x in types]) for t in dict.fromkeys(types)}


def _controller_types(raw, net: Network, source: str) -> tuple[str, ...]:
    """``controller.type``: one controller name, or one per DG."""
    return _names_per_dg(raw, net.n_dg, tuple(CONTROLLERS), f"controller.{TYPE_FIELD}",
                         "controller", source)


def _names_per_dg(raw, n: int, known: tuple[str, ...], path: str, what: str, source: str
                  ) -> tuple[str, ...]:
    """One name for every DG, or a list of one per DG, each among ``known``."""
    names = raw if isinstance(raw, list) else [raw] * n
    if len(names) != n:
        raise InputError(f"{source}: {path} = {raw!r}: a per-DG list needs {n} entries, got "
                         f"{len(names)}")
    for t in names:
        if t not in known:
            raise InputError(f"{source}: {path} = {t!r}: unknown {what} (known: "
                             f"{', '.join(known)})")
    return tuple(names)


def _target(t: str | None, net: Network, source: str, where: str):
    if not t:
        raise InputError(f"{source}: {where}.target: required for this action")
    parts = t.split(".")
    kinds = {"dg": net.dgs, "load": net.loads, "bus": net.buses, "line": net.lines}
    if parts[0] == "link" and len(parts) in (2, 3):
        ab = parts[1].split("-")
        if len(ab) == 2 and all(x in net.dgs for x in ab):
            i, j = net.dgs.index(ab[0]), net.dgs.index(ab[1])
            for k, (a, b) in enumerate(net.links):
                if {a, b} == {i, j}:
                    return "link", k, (parts[2] if len(parts) == 3 else None)
        raise InputError(f"{source}: {where}.target = {t!r}: no such communication link "
                         f"(known: {', '.join(net.link_names)})")
    if parts[0] not in kinds or len(parts) not in (2, 3):
        raise InputError(f"{source}: {where}.target = {t!r}: must be dg.<name>, load.<name>, "
                         "bus.<name>, line.<name>, link.<dg>-<dg> or load.<name>.<G|I_cte|P>")
    names = kinds[parts[0]]
    if parts[1] not in names:
        raise InputError(f"{source}: {where}.target = {t!r}: unknown {parts[0]} '{parts[1]}' "
                         f"(known: {', '.join(names)})")
    return parts[0], names.index(parts[1]), (parts[2] if len(parts) == 3 else None)


def _build_scenario(c: CaseIn, net: Network, source: str) -> Scenario:
    t_end = c.scenario.t_end
    evs: list[Event] = []
    for k, e in enumerate(c.event):
        where = f"event[{k}]"
        for tt, nm in ((e.t, "t"), (e.until, "until")):
            if tt is not None and not (0 <= tt <= t_end):
                raise InputError(f"{source}: {where}.{nm} = {tt!r}: outside the run "
                                 f"[0, scenario.t_end = {t_end:g}] s")
        if e.until is not None and e.until <= e.t:
            raise InputError(f"{source}: {where}.until = {e.until!r}: must be after t = {e.t!r}")
        for key, users in (("factor", ("scale",)), ("value", ("set",))):
            if getattr(e, key) is not None and e.action not in users:
                raise InputError(f"{source}: {where}.{key} = {getattr(e, key)!r}: not used by action "
                                 f"'{e.action}' (only by {', '.join(users)})")
        if e.action == "activate":
            if e.target not in (None, "control"):
                raise InputError(f"{source}: {where}.target = {e.target!r}: activate takes no "
                                 "target (or 'control')")
            if e.until is not None:
                raise InputError(f"{source}: {where}.until = {e.until!r}: the controller cannot be "
                                 "deactivated (activate takes no until)")
            evs.append(Event(e.t, "activate", label="control activation"))
            continue
        kind, idx, fld = _target(e.target, net, source, where)
        if e.action == "set" and kind == "link":
            if fld not in LINK_FIELDS:
                raise InputError(f"{source}: {where}.target = {e.target!r}: set on a link needs "
                                 f"link.<a>-<b>.<{'|'.join(LINK_FIELDS)}>")
            if e.value is None:
                raise InputError(f"{source}: {where}.value: required (the link's new {fld})")
            name = net.link_names[idx]
            pair = k if e.until is not None else -1
            evs.append(Event(e.t, "set", kind, idx, fld, float(e.value),
                             f"link {name} {fld} = {e.value:g}", pair=pair))
            if e.until is not None:
                evs.append(Event(e.until, "set", kind, idx, fld, None,
                                 f"link {name} {fld} restored", pair=pair))
            continue
        if e.action in ("scale", "set"):
            if kind != "load" or fld not in LOAD_FIELDS:
                raise InputError(f"{source}: {where}.target = {e.target!r}: {e.action} needs "
                                 "load.<name>.G, load.<name>.I_cte or load.<name>.P")
            key = "factor" if e.action == "scale" else "value"
            val = getattr(e, key)
            if val is None or val < 0:
                raise InputError(f"{source}: {where}.{key} = {val!r}: {e.action} needs a "
                                 f"non-negative {key}")
            name = net.loads[idx]
            lab = f"{'x' if key == 'factor' else '= '}{val:g}"
            pair = k if (e.action == "set" and e.until is not None) else -1
            evs.append(Event(e.t, e.action, kind, idx, fld, val, f"load {name} {fld} {lab}",
                             pair=pair))
            if e.until is not None:
                if e.action == "scale" and val == 0:
                    raise InputError(f"{source}: {where}.factor = 0.0: cannot be undone at until")
                if e.action == "scale":
                    evs.append(Event(e.until, "scale", kind, idx, fld, 1.0 / val,
                                     f"load {name} {fld} restored"))
                else:  # the value that held just before t (resolved when the events are applied)
                    evs.append(Event(e.until, "set", kind, idx, fld, None,
                                     f"load {name} {fld} restored", pair=pair))
        else:
            if fld is not None:
                raise InputError(f"{source}: {where}.target = {e.target!r}: {e.action} takes "
                                 "a unit (dg.<name>, load.<name>, bus.<name>, line.<name>, link)")
            name = (net.link_names if kind == "link" else
                    {"dg": net.dgs, "load": net.loads, "bus": net.buses,
                     "line": net.lines}[kind])[idx]
            evs.append(Event(e.t, e.action, kind, idx, label=f"{e.action} {kind} {name}"))
            if e.until is not None:
                other = "connect" if e.action == "disconnect" else "disconnect"
                evs.append(Event(e.until, other, kind, idx, label=f"{other} {kind} {name}"))
    for ev in evs:
        try:
            validate_event(net, ev, t_end)
        except ModelError as err:
            raise InputError(f"{source}: {ev.describe()}: {err}") from None
    evs.sort(key=lambda e: e.t)
    if c.scenario.start == "equilibrium" and any(e.action == "activate" for e in evs):
        raise InputError(f"{source}: scenario.start = 'equilibrium': the run starts with the "
                         "controller running, so it takes no activate event (remove it)")
    return Scenario(t_end=t_end, events=tuple(evs), lambda0=c.scenario.lambda0,
                    start=c.scenario.start)


def variant_names(case: str | Path) -> list[str]:
    """Names of the variants a built-in case or case file defines."""
    from .cases import builtin_names, builtin_raw

    raw = builtin_raw(str(case)) if str(case) in builtin_names() else read_toml(case)
    return [str(k) for k in (raw.get("variants") or {})]


@checked(case=FilePath(), scheme=AnyOf(Text(max_len=200), Integer(0, 10**9), none=True),
         overrides=Table(Unchecked(), none=True))
def load_case(case: str | Path, scheme: str | None = None,
              overrides: dict[str, Any] | None = None) -> Case:
    """Load a built-in case by name or a TOML case file by path.

    Parameters
    ----------
    case : str or Path
        Built-in name (see :func:`dcmg.cases`) or path to a ``.toml`` file.
    scheme : str, optional
        Variant to apply (for ``paper4``: ``"1"``..``"5"``, ``"pi"``).
    overrides : dict, optional
        Dotted path -> value (the CLI's ``--set``); strings are parsed as TOML literals.

    Examples
    --------
    >>> c = load_case("paper4", scheme="5", overrides={"controller.tau_p": 20.0})
    """
    from .cases import builtin_names, builtin_raw

    p = Path(case)
    if str(case) in builtin_names() and not p.suffix:
        raw, source = builtin_raw(str(case)), str(case)
    elif p.suffix == ".toml" or p.exists():
        raw, source = read_toml(p), str(p)
    else:
        raw, source = builtin_raw(str(case)), str(case)  # raises the unknown-case error
    ov = {k: (parse_cli_value(v) if isinstance(v, str) else v)
          for k, v in (overrides or {}).items()}
    return build_case(raw, source, None if scheme is None else str(scheme), ov)
