"""The controller registry: the controllers available and the parameters they declare.

:data:`CONTROLLERS` maps each name of ``controller.type`` to its :class:`ControllerType`, the shipped
ones first and then those a user registers (:func:`register_controller`, ``--plugin FILE.py``).
:data:`PARAMS` gathers the parameters the controllers declare (each module declares its own,
:attr:`ControllerType.params`), with the band's ``mu`` first. The case-file schema and its
validation (:mod:`dcmg.casefile`), the tables of ``docs/case-file.md`` (:func:`markdown_table`),
the ``--set`` help, the fast paths of parameter sweeps and the axis labels of figures are all
derived from them, so a registered controller is validated, documented and sweepable like a
shipped one. :data:`VERSION` counts the registrations (the case-file schema is rebuilt when it
changes).
"""

from __future__ import annotations

import keyword
import re

from ..arguments import Flag, Instance, checked
from ..components import converter
from ..errors import InputError
from .base import STATE_BOXES, STATE_GROUPS, ControllerType
from .droop import Droop
from .nested import Nested, Predecessor
from .params import SYMBOLS, Band, Param
from .secondary import Secondary
from .tucci import TucciConsensus

__all__ = ["CONTROLLERS", "MU", "PARAMS", "SYMBOLS", "Band", "Param", "register_controller"]

#: the band's half-width: common to every controller (the band the metrics judge against)
MU = Param("mu", r"\mu", "", 0.05, 0.0, 1.0, False, "voltage band half-width, V_max = (1 + mu) V_n, "
           "V_min = (1 - mu) V_n (every controller is judged against this band)", lo_open=True,
           hi_open=True)

#: the shipped controllers, in the order of the docs
SHIPPED: tuple[ControllerType, ...] = (Nested(), Predecessor(), Droop(), Secondary(),
                                       TucciConsensus())

CONTROLLERS: dict[str, ControllerType] = {}
PARAMS: dict[str, Param] = {"mu": MU}
#: the registrations so far (a schema built from the registry is stale when it differs)
VERSION = [0]

#: the per-DG controller selector (``controller.type``): a name or one name per DG
TYPE_FIELD = "type"
TYPE_DEFAULT = "nested"
#: the blocks of the state vector outside the controllers (a controller state may not take them)
RESERVED_STATES = ("I_G", "I_E", "V_N", "V_bus", *converter.STATES, "rx", "u")
#: how many states one controller may have (a bound on the work, not of the layout)
MAX_STATES = 64
_NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")


def _problem(ct: ControllerType, replace: bool) -> str | None:
    """Why ``ct`` cannot be registered (None: it can)."""
    if not isinstance(ct, ControllerType):
        return f"a controller is an instance of dcmg.ControllerType, got {type(ct).__name__}"
    if not isinstance(ct.name, str) or not _NAME.match(ct.name) or keyword.iskeyword(ct.name):
        return (f"name = {ct.name!r}: a controller's name is 1 to 40 lower-case letters, digits "
                "and underscores, starting with a letter")
    if ct.name in [c.name for c in SHIPPED]:
        return f"name = {ct.name!r}: the name of a shipped controller"
    if ct.name in CONTROLLERS and not replace:
        return f"name = {ct.name!r}: a controller of that name is registered already"
    if ct.nested_kernel and not isinstance(ct, Nested):
        return "nested_kernel = True: only the nested family's controllers run in that kernel"
    for p in ct.params:
        if not isinstance(p, Param):
            return f"params: {p!r} is not a dcmg.Param"
        if p.name == TYPE_FIELD or not p.name.isidentifier():
            return f"params: {p.name!r} cannot be a parameter's name"
        have = PARAMS.get(p.name)
        if have is not None and have != p and not (replace and _owner(p.name) == ct.name):
            return (f"params: {p.name!r} is declared already, differently (by "
                    f"{_owner(p.name) or 'the band'}); use that Param object to read it")
        if p.default is None and p.derive is None:
            return f"params: {p.name!r} has neither a default nor a derive rule"
        if p.hi_symbol and p.hi_symbol not in SYMBOLS:
            return f"params: {p.name!r}: hi_symbol {p.hi_symbol!r} is not one of {SYMBOLS}"
    names = [s.name for s in ct.states]
    if len(names) > MAX_STATES:
        return f"states: {len(names)} states; a controller has at most {MAX_STATES}"
    for s in ct.states:
        if not isinstance(s.name, str) or not s.name.isidentifier() or s.name in RESERVED_STATES:
            return f"states: {s.name!r} cannot be a state's name"
        if s.group not in STATE_GROUPS:
            return f"states: {s.name!r}: group {s.group!r} is not one of {STATE_GROUPS}"
        if s.box not in STATE_BOXES:
            return f"states: {s.name!r}: box {s.box!r} is not one of {STATE_BOXES}"
        if not isinstance(s.equilibrium_start, bool):
            return (f"states: {s.name!r}: equilibrium_start {s.equilibrium_start!r} is not "
                    "True or False")
        if isinstance(s.scale, str) and s.scale not in SYMBOLS or not isinstance(
                s.scale, str | int | float) or (not isinstance(s.scale, str) and not s.scale > 0):
            return f"states: {s.name!r}: scale {s.scale!r} is neither > 0 nor one of {SYMBOLS}"
    if len(set(names)) != len(names):
        return f"states: {names}: a name twice"
    for k in ct.fixed:
        if k not in PARAMS and k not in [p.name for p in ct.params]:
            return f"fixed: {k!r} is not a parameter"
    return None


def _owner(name: str) -> str | None:
    """The first registered controller that declares parameter ``name``."""
    return next((c.name for c in CONTROLLERS.values() if name in [p.name for p in c.params]),
                None)


def _add(ct: ControllerType) -> None:
    CONTROLLERS[ct.name] = ct
    for p in ct.params:
        PARAMS.setdefault(p.name, p)
    VERSION[0] += 1


@checked(controller=Instance(ControllerType, "a dcmg.ControllerType instance"), replace=Flag())
def register_controller(controller: ControllerType, replace: bool = False) -> ControllerType:
    """Make a controller available to every analysis, the case files and the CLI.

    Parameters
    ----------
    controller : ControllerType
        An instance of a :class:`~dcmg.controllers.base.ControllerType` subclass (its module
        declares its parameters, states and equations: docs/controllers.md, Writing a controller).
    replace : bool
        Replace a registered controller of the same name (a plug-in file read again).

    Returns
    -------
    ControllerType
        ``controller``.

    Raises
    ------
    InputError
        One line naming the field and the rule it breaks.

    Examples
    --------
    >>> import dcmg
    >>> from dcmg.controllers.droop import V_REF
    >>> class Hold(dcmg.ControllerType):
    ...     name = "hold"
    ...     params = (V_REF,)
    ...     def assemble(self, asm):
    ...         part = dcmg.Part()
    ...         part.u0 = [(asm.idx, asm.ctrl.V_ref[asm.idx])]   # u = V_ref
    ...         return part
    >>> dcmg.register_controller(Hold()).name
    'hold'
    >>> case = dcmg.load_case("paper4", overrides={"controller.type": "hold"})
    >>> case.controller.types
    ('hold', 'hold', 'hold', 'hold')
    >>> try:
    ...     dcmg.register_controller(Hold())              # again, without replace=True
    ... except dcmg.InputError as e:
    ...     print("registered already" in str(e))
    True
    """
    why = _problem(controller, replace)
    if why is not None:
        name = getattr(controller, "name", "?")
        raise InputError(f"controller {name!r}: {why}")
    if replace and controller.name in CONTROLLERS:
        old = CONTROLLERS.pop(controller.name)
        for p in old.params:
            if _owner(p.name) is None and p.name != "mu":
                PARAMS.pop(p.name, None)
    _add(controller)
    return controller


for _c in SHIPPED:
    _add(_c)


def used_by(name: str) -> tuple[str, ...]:
    """The controllers that read parameter ``name`` (every controller for ``mu``)."""
    if name == "mu":
        return tuple(CONTROLLERS)
    return tuple(c.name for c in CONTROLLERS.values() if name in [p.name for p in c.params])


def params_of(controller: str) -> list[Param]:
    """The parameters one controller reads, in declaration order."""
    return [MU, *CONTROLLERS[controller].params]


def sweepable() -> list[str]:
    """Dotted paths a parameter sweep may set directly on a built controller (numeric values)."""
    return [p.path for p in PARAMS.values() if p.name != "mu" and p.derive is None]


def label(path: str) -> str | None:
    """Axis label of a dotted path, or None when it is not a controller parameter."""
    name = path.removeprefix("controller.")
    return PARAMS[name].label if path.startswith("controller.") and name in PARAMS else None


def set_help() -> str:
    """The ``--set`` help's list of controller fields (name [unit])."""
    return ", ".join(f"{p.name}" + (f" [{p.unit}]" if p.unit else "") for p in PARAMS.values())


def controllers_table(shipped: bool = False) -> str:
    """One row per controller (``shipped``: the shipped ones only, as docs/controllers.md shows):
    name, states, communication, certificate, source."""
    rows = ["| `type` | what | states | communicates | certificate | equations after |",
            "|---|---|---|---|---|---|"]
    for c in SHIPPED if shipped else CONTROLLERS.values():
        states = ", ".join(f"`{s.name}` [{s.unit}]" for s in c.states) or "none"
        cert = "applies" if not c.certificate else "not applicable"
        rows.append(f"| `{c.name}` | {c.title} | {states} | {'yes' if c.communicates else 'no'} | "
                    f"{cert} | {c.source} |")
    return "\n".join(rows)


def markdown_table(shipped: bool = False) -> str:
    """The ``[controller]`` table of docs/case-file.md (generated; a test keeps it current;
    ``shipped``: the shipped controllers' parameters only)."""
    ctrls = SHIPPED if shipped else tuple(CONTROLLERS.values())
    names = [c.name for c in ctrls]
    params = {"mu": MU, **{p.name: p for c in ctrls for p in c.params}}
    rows = ["| field | symbol | unit | default | per DG | bounds | used by | meaning |",
            "|---|---|---|---|---|---|---|---|",
            f"| `{TYPE_FIELD}` | | | `\"{TYPE_DEFAULT}\"` | yes | one of "
            + ", ".join(f"`{c}`" for c in names)
            + " | | the controller of each DG (a name, or a list of one name per DG) |"]
    for p in params.values():
        d = ("see rule" if p.default is None else f'`"{p.default}"`' if isinstance(p.default, str)
             else f"{p.default:g}")
        rule = f"; {p.rule}" if p.rule else ""
        sym = " (symbolic)" if p.symbolic else ""
        users = [u for u in used_by(p.name) if u in names]
        used = ", ".join(users) if set(users) != set(names) else "all"
        rows.append(f"| `{p.name}` | ${p.symbol}$ | {p.unit or '-'} | {d}{sym} | "
                    f"{'yes' if p.per_dg else 'no'} | {p.bounds_text.replace('|', '/')} | {used} | "
                    f"{p.doc}{rule} |")
    return "\n".join(rows)
