"""Scheduled events and their semantics (docs/model.md, Events and the start of a run).

Actions:

- ``activate``: the controller starts. Before it every converter holds ``u = V*`` and the controller
  states stay at zero.
- ``scale`` / ``set``: multiply / set a load's ``G``, ``I_cte`` or ``P`` (a scale multiplies the present
  value); ``set`` also changes a communication link's ``period``, ``jitter``, ``delay`` or ``loss``
  (:mod:`dcmg.components.links`: a link degrading).
- ``disconnect`` / ``connect``: open / close a DG, load, bus, line or communication link. A
  disconnected DG's current is forced to zero and held, its links leave the communication graph and
  its controller states are held until it reconnects, when they resume. A disconnected load has
  ``G = I_cte = P = 0`` (bus and capacitor stay). A disconnected bus removes its loads, the DGs on it and
  every line touching it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..components.links import LINK_ATTR, LINK_FIELDS
from ..components.links import problems as link_problems
from ..errors import ModelError
from .network import Network, check_topology
from .operating import Operating

ACTIONS = ("activate", "scale", "set", "disconnect", "connect")
SWITCHABLE = ("dg", "load", "bus", "line", "link")
LOAD_FIELDS = ("G", "I_cte", "P")
#: the operating-state array of each load field
LOAD_ATTR = {"G": "G_load", "I_cte": "I_load", "P": "P_load"}


def field_attr(ev) -> str:
    """The operating-state array a ``scale``/``set`` event changes (a load's G, I_cte, P or a
    link's period, jitter, delay, loss)."""
    return LINK_ATTR[ev.field] if ev.kind == "link" else LOAD_ATTR[ev.field]


@dataclass(frozen=True)
class Event:
    """One scheduled change at time ``t`` [s].

    ``kind``/``index`` name the unit (``None`` for ``activate``), ``field`` the load quantity for
    ``scale``/``set``, ``value`` the factor or the new value [S or A].
    """

    t: float
    action: str
    kind: str | None = None
    index: int = -1
    field: str | None = None
    value: float | None = None
    label: str = ""
    #: pairs a ``set`` with its ``until`` restore: the restore (``value=None``) puts back the value
    #: that held just before the paired ``set``
    pair: int = -1

    def describe(self) -> str:
        return self.label or f"{self.action} {self.kind or ''}".strip()


@dataclass(frozen=True)
class Scenario:
    """Run length and the time-ordered events. ``control_start`` is the activation time, or
    ``None`` when the controller is active from t = 0. ``lambda0`` is where lambda and zeta start
    when the controller starts: ``"zero"`` (default) or ``"equilibrium"`` (their values at the
    normal-operation equilibrium; v starts from zero either way). ``start`` is the initial state:
    ``"network"`` (default: the network's steady state under u = V*, controller states zero) or
    ``"equilibrium"`` (the closed loop's normal-operation equilibrium, every state, with the
    controller running from t = 0)."""

    t_end: float
    events: tuple[Event, ...] = ()
    lambda0: str = "zero"
    start: str = "network"

    @property
    def control_start(self) -> float | None:
        for e in self.events:
            if e.action == "activate":
                return e.t
        return None


def apply_event(op: Operating, ev: Event) -> Operating:
    """Operating state after ``ev`` (pure)."""
    if ev.action == "activate":
        return op.replace(control_on=True)
    if ev.action in ("scale", "set"):
        attr = field_attr(ev)
        arr = getattr(op, attr).copy()
        arr[ev.index] = arr[ev.index] * ev.value if ev.action == "scale" else ev.value
        return op.replace(**{attr: arr})
    off = ev.action == "disconnect"
    attr = f"{ev.kind}_off"
    arr = getattr(op, attr).copy()
    arr[ev.index] = off
    return op.replace(**{attr: arr})


@dataclass(frozen=True)
class Window:
    """A time interval with a constant operating state; ``events`` happened at ``start``."""

    start: float
    end: float
    op: Operating
    events: tuple[Event, ...]


def windows(net: Network, scenario: Scenario, groups: list[np.ndarray] | None = None
            ) -> list[Window]:
    """Split ``[0, t_end]`` at the event times and give the operating state of each piece.

    Raises :class:`ModelError` if an event leaves the communication graph disconnected or a bus
    without an electrical path to a connected DG. ``groups``: the DG masks of the controllers that
    communicate (:meth:`dcmg.controllers.Controller.comm_groups`; default: all DGs, one controller).
    """
    op = Operating.base(net, control_on=scenario.control_start is None)
    check_topology(net, op.dg_on, op.line_on, op.bus_on, op.link_on, "in the base topology",
                   groups)
    times = sorted({0.0, scenario.t_end, *(e.t for e in scenario.events)})
    times = [t for t in times if t <= scenario.t_end]
    out: list[Window] = []
    saved: dict[int, float] = {}
    for a, b in zip(times[:-1], times[1:], strict=True):
        evs = tuple(e for e in scenario.events if e.t == a)
        for e in evs:
            if e.action == "set" and e.pair >= 0:
                arr = getattr(op, field_attr(e))
                if e.value is None:
                    e = Event(e.t, "set", e.kind, e.index, e.field, saved.pop(e.pair), e.label)
                else:
                    saved[e.pair] = float(arr[e.index])
            op = apply_event(op, e)
        if any(e.kind == "link" and e.action == "set" for e in evs):
            for k in {e.index for e in evs if e.kind == "link"}:
                why = link_problems(*(float(getattr(op, LINK_ATTR[f])[k]) for f in LINK_FIELDS))
                if why:
                    raise ModelError(f"link {net.link_names[k]} after the event(s) at t = {a:g} "
                                     f"s: {why}")
        if any(e.action in ("disconnect", "connect") for e in evs):
            check_topology(
                net, op.dg_on, op.line_on, op.bus_on, op.link_on,
                f"after the event(s) at t = {a:g} s ({'; '.join(e.describe() for e in evs)})",
                groups,
            )
        out.append(Window(a, b, op, evs))
    return out


def validate_event(net: Network, ev: Event, t_end: float) -> None:
    """Check one event against the network and the run length (raises :class:`ModelError`)."""
    if ev.action not in ACTIONS:
        raise ModelError(f"unknown action '{ev.action}' (known: {', '.join(ACTIONS)})")
    if not (np.isfinite(ev.t) and 0.0 <= ev.t <= t_end):
        raise ModelError(f"event time {ev.t!r} is outside the run [0, {t_end:g}] s")
    if ev.action == "set" and ev.kind == "link":
        if ev.field not in LINK_FIELDS:
            raise ModelError(f"set on a link applies to its {', '.join(LINK_FIELDS)}")
    elif ev.action in ("scale", "set"):
        if ev.kind != "load" or ev.field not in LOAD_FIELDS:
            raise ModelError(f"{ev.action} applies to load.<name>.G, load.<name>.I_cte or "
                             "load.<name>.P (set also to link.<a>-<b>.<period|jitter|delay|loss>)")
        restore = ev.action == "set" and ev.value is None and ev.pair >= 0
        if not restore and (ev.value is None or not np.isfinite(ev.value) or ev.value < 0):
            raise ModelError(f"{ev.action} needs a finite non-negative value, got {ev.value!r}")


# --- the operating state of a case (the one home of "the operating state at time t") ----------


def case_windows(case) -> list[Window]:
    """The event windows of a case's scenario (its controllers' communication groups checked)."""
    return windows(case.network, case.scenario, case.controller.comm_groups())


def normal_operation(case) -> Operating:
    """Operating state of normal operation: everything connected, base loads, control active."""
    return Operating.base(case.network, control_on=True)


def window_at(case, t: float) -> Window:
    """The event window of the scenario in force at time ``t`` (events at ``t`` applied)."""
    if not 0 <= t <= case.scenario.t_end:
        raise ModelError(f"time {t!r} is outside the run [0, {case.scenario.t_end:g}] s")
    return next(w for w in reversed(case_windows(case)) if w.start <= t)


def operating_at(case, t: float) -> Operating:
    """Operating state of the scenario at time ``t`` (events at ``t`` applied), control active."""
    return window_at(case, t).op.replace(control_on=True)


def operating_point(case, units: list[tuple[str, int]]) -> Operating:
    """Base operating state (control active) with ``units`` (kind, index) disconnected; the
    topology is checked."""
    net = case.network
    op = Operating.base(net, control_on=True)
    for kind, idx in units:
        arr = getattr(op, f"{kind}_off").copy()
        arr[idx] = True
        op = op.replace(**{f"{kind}_off": arr})
    check_topology(net, op.dg_on, op.line_on, op.bus_on, op.link_on,
                   groups=case.controller.comm_groups())
    return op
