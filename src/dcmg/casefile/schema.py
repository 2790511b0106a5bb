"""The case file's schema: one strict pydantic model per table, with units and ranges, and the
controller table built from the controller registry (rebuilt when a plug-in registers one)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from ..components.converter import MODELS as CONVERTER_MODELS
from ..components.converter import PARAMS as CONVERTER_PARAMS
from ..controllers.registry import PARAMS, TYPE_DEFAULT, TYPE_FIELD, VERSION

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


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True, strict=True)


class CaseMeta(Strict):
    name: str
    description: str = ""
    V_n: Volts
    default_variant: str | None = None


class PerUnit(Strict):
    R: Ohms | None = Field(None, description="resistance base [ohm]")
    L: Henries | None = Field(None, description="inductance base [H]")


class BusIn(Strict):
    name: Name
    C: Farads = Field(description="shunt capacitance [F]")


class RLIn(Strict):
    R: Ohms | None = None
    L: Henries | None = None
    R_pu: PerUnitValue | None = None
    L_pu: PerUnitValue | None = None


class LineIn(RLIn):
    name: Name
    from_: str = Field(alias="from")
    to: str


class DGIn(RLIn):
    name: DGName
    bus: str
    I_rated: Amps = Field(description="rated current [A]")


class LoadIn(Strict):
    name: Name
    bus: str
    G: Siemens = Field(0.0, description="constant conductance [S]")
    I_cte: AmpsOrZero = Field(0.0, description="constant current [A]")
    P: WattsOrZero = Field(0.0, description="constant power [W] (P / V above V_P, a conductance "
                                             "below it)")
    V_P: Threshold | None = Field(None, description="threshold of the constant-power part [V] "
                                                     "(default 0.7 V_n)")


LinkSeconds = Range(0.0, 1e4, "s")


class LinkIn(Strict):
    """Overrides of the link model for one link (``[communication.link."DG1-DG2"]``)."""

    period: LinkSeconds | None = None
    jitter: LinkSeconds | None = None
    delay: LinkSeconds | None = None
    loss: Range(0.0, 1.0, "(a probability)") | None = None


class CommIn(Strict):
    links: list[Annotated[list[str], Field(min_length=2, max_length=2)]] | None = None
    weights: list[Weight] | None = None
    adjacency: list[list[Range(0.0, 1e9, "(a link weight)")]] | None = None
    # the link model (dcmg.components.links): defaults for every link, overrides per link
    period: LinkSeconds = Field(0.0, description="sampling period [s] (0: continuous)")
    jitter: LinkSeconds = Field(0.0, description="largest sampling jitter [s]")
    delay: LinkSeconds = Field(0.0, description="transport delay [s]")
    loss: Range(0.0, 1.0, "(a probability)") = Field(0.0, description="packet-loss probability")
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    link: dict[str, LinkIn] = {}


def controller_model():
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
    return create_model("ControllerIn", __base__=Strict, **fields)


ControllerIn = controller_model()


def _converter_model():
    """The ``[converter]`` schema, generated from :data:`dcmg.components.converter.PARAMS`: ``model`` (one
    name or one per DG) and each parameter as a number or a per-DG list (bounds checked after)."""
    from pydantic import create_model

    fields: dict[str, Any] = {"model": (str | list[str], CONVERTER_MODELS[0])}
    for p in CONVERTER_PARAMS.values():
        kind = float | list[float]
        fields[p.name] = ((kind | None), p.default)
    return create_model("ConverterIn", __base__=Strict, **fields)


ConverterIn = _converter_model()


class ScaleIn(Strict):
    I_rated: PosFactor = 1.0
    G: Factor = 1.0
    I_cte: Factor = 1.0
    P: Factor = 1.0


class ScenarioIn(Strict):
    t_end: RunLength = 10.0
    lambda0: Literal["zero", "equilibrium"] = "zero"
    start: Literal["network", "equilibrium"] = "network"


class EventIn(Strict):
    t: Seconds
    action: Literal["activate", "scale", "set", "disconnect", "connect"]
    target: str | None = None
    until: Seconds | None = None
    factor: Factor | None = None
    value: Range(0.0, 1e7, "S or A") | None = None


class OperatingPointIn(Strict):
    description: str = ""
    disconnect: list[str] = []


class CaseIn(Strict):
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
LISTS = {"bus": BusIn, "line": LineIn, "dg": DGIn, "load": LoadIn, "event": EventIn}


TABLES = {"case": CaseMeta, "per_unit": PerUnit, "communication": CommIn,
           "controller": ControllerIn, "converter": ConverterIn, "scale": ScaleIn,
           "scenario": ScenarioIn}


SCHEMA = {"version": VERSION[0], "case": CaseIn}


def case_model() -> type[BaseModel]:
    """The case-file schema for the controllers registered now (rebuilt after a registration:
    a plug-in's parameters are fields of ``[controller]`` like the shipped ones)."""
    if SCHEMA["version"] != VERSION[0]:
        from pydantic import create_model

        ctrl = controller_model()
        TABLES["controller"] = ctrl
        SCHEMA["case"] = create_model("CaseIn", __base__=CaseIn, controller=(ctrl, ctrl()))
        SCHEMA["version"] = VERSION[0]
    return SCHEMA["case"]
