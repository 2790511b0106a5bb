"""A case built from its raw tables: variants and overrides applied, validated, and made into the
network, the controller settings and the scenario."""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import replace
from typing import Any

import numpy as np
from pydantic import ValidationError

from ..components.links import LINK_FIELDS
from ..controllers import CONTROLLERS, Controller, make_controller
from ..controllers.params import Band
from ..controllers.registry import PARAMS, TYPE_FIELD
from ..errors import InputError, InputTypeError, ModelError
from ..model.case import Case
from ..model.events import LOAD_FIELDS, Event, Scenario, operating_point, validate_event, windows
from ..model.network import Network
from .network import build_network, names_per_dg, per_dg, require, resolve
from .reading import first_error, flatten_paths, set_path
from .schema import VARIANT_META, CaseIn, case_model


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
        base = case_model().model_validate(raw)
    except ValidationError as e:
        raise first_error(e, raw, source) from None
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
        cin = case_model().model_validate(raw)
    except ValidationError as e:
        raise first_error(e, raw, source) from None

    net = build_network(cin, source)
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


def _build_controller(c: CaseIn, net: Network, source: str) -> Controller:
    """Resolve every registry parameter (symbols, per-DG lists, derived defaults), check its bounds
    and each controller's rules between its parameters (:meth:`ControllerType.check`)."""
    ci = c.controller
    n = net.n_dg
    mu = ci.mu
    require(0 < mu < 1, source, "controller.mu", mu, "must be in (0, 1)")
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
            arr = per_dg(raw, n, band, source, path)
            ok = np.array([p.check(x, band) for x in arr])
            bad = raw if not isinstance(raw, list) else raw[int(np.argmin(ok))]
            require(ok, source, path, bad, f"must be in {p.bounds_for(band)}")
            vals[name] = arr
        else:
            v = resolve(raw, band, source, path)
            require(math.isfinite(v) and p.check(v, band), source, path, raw,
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
    return names_per_dg(raw, net.n_dg, tuple(CONTROLLERS), f"controller.{TYPE_FIELD}",
                         "controller", source)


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
