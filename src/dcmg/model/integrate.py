"""A grid's model integrated: the model as the integrator's :class:`~dcmg.numerics.system.System`
(its compiled kernels' arguments, Jacobian pattern, held states, per-state tolerances, the inter-DG
couplings the refined solver may leave out, the copies fed by delayed links), and one event
window of it. The methods themselves know no model: :mod:`dcmg.numerics` (the Rosenbrock loop,
its tableaus and linear solvers; docs/model.md, Integrator).
"""

from __future__ import annotations

import numpy as np

from ..components import converter
from ..numerics import plan as numerics_plan
from ..numerics import window
from ..numerics.history import History
from ..numerics.options import Options
from ..numerics.plan import Plan
from ..numerics.rosenbrock import STAT_NAMES, STATUS, Status
from ..numerics.system import System
from ..numerics.tableaus import METHOD_NAMES, METHODS
from ..numerics.window import NO_PACKETS, WindowResult

__all__ = ["ATOL_GROUPS", "METHODS", "METHOD_NAMES", "NO_PACKETS", "STATUS", "STAT_NAMES",
           "History", "Options", "Plan", "Status", "System", "WindowResult", "atol_keys",
           "atol_vector", "delayed_copies", "integrate_window", "inter_dg_couplings", "plan",
           "system_of", "warmup"]


def system_of(model, atol=1e-8, delayed: bool = False) -> System:
    """``model`` as the integrator's system: ``atol`` a number, one per state or per state
    group (:func:`atol_vector`); ``delayed``: with the copies that continuous delayed links
    feed (:func:`delayed_copies`)."""
    kw = {"delayed": delayed_copies(model)} if delayed else {}
    return System(n=model.layout.n, rhs_args=model.rhs_args, jac_args=model.jac_args,
                  jac_indices=model.jac_indices, jac_indptr=model.jac_indptr, fun=model.rhs,
                  jac=model.jac, held=model.held, atol=atol_vector(model.layout, atol),
                  couplings=lambda: inter_dg_couplings(model), **kw)


def integrate_window(model, y0: np.ndarray, t0: float, t1: float, t_out: np.ndarray,
                     opts: Options, packets: tuple | None = None,
                     history: History | None = None) -> WindowResult:
    """Integrate ``model`` from ``(t0, y0)`` to ``t1``; states at the sorted times ``t_out``.
    ``packets``: ``(ev_t, ev_op, buf)`` of the window (:mod:`dcmg.components.links`; ``buf`` is updated in
    place), default none; ``history``: the past of the states links carry, for a run with
    continuous delayed links (it grows with the run)."""
    system = system_of(model, opts.atol, delayed=history is not None)
    return window.integrate_window(system, y0, t0, t1, t_out, opts, packets, history)


def plan(model, opts: Options) -> Plan:
    """The tableau and linear solver of ``model``'s windows (:func:`dcmg.numerics.plan.plan`)."""
    return numerics_plan.plan(system_of(model, opts.atol), opts)


def warmup(model, opts: Options) -> float:
    """Compile (or load from numba's on-disk cache) the loop ``model`` will use; seconds spent."""
    return window.warmup(system_of(model, opts.atol), opts)


#: state groups for per-group absolute tolerances, by unit (``atol={"A": 1e-6, "V": 1e-5}``); a
#: block name (``"lambda"``, ``"V_N"``) overrides its group; a controller's states join the group
#: they declare (:class:`dcmg.controllers.State`, ``"ctrl"`` for the shipped ones); receiver
#: copies follow their channel
ATOL_GROUPS = {g: base + tuple(b for b, h in converter.TOLERANCE_GROUPS.items() if h == g)
               for g, base in (("A", ("I_G", "I_E")), ("V", ("V_N",)), ("ctrl", ()))}


def _state_groups() -> dict[str, str]:
    """The tolerance group of every registered controller state, by name."""
    from ..controllers import CONTROLLERS

    return {st.name: st.group for ct in CONTROLLERS.values() for st in ct.states}


def atol_keys() -> tuple[str, ...]:
    """The keys a per-group ``atol`` mapping accepts."""
    from .assembly import CONVERTER_BLOCKS, NETWORK_BLOCKS

    return tuple(ATOL_GROUPS) + NETWORK_BLOCKS + tuple(_state_groups()) + CONVERTER_BLOCKS


def atol_vector(layout, atol, default: float = 1e-6) -> np.ndarray:
    """Absolute tolerance per state: ``atol`` a number, an array of one per state, or a mapping
    of :func:`atol_keys` to numbers (states not named get ``default``)."""
    n = layout.n
    if not isinstance(atol, dict):
        return np.broadcast_to(np.asarray(atol, float), (n,)).copy()
    bad = sorted(set(atol) - set(atol_keys()))
    if bad:
        raise ValueError(f"atol: unknown state group {bad[0]!r} (known: {', '.join(atol_keys())})")
    out = np.full(n, float(default))
    groups = _state_groups()

    def value(block):
        if block in atol:
            return float(atol[block])
        for g, blocks in ATOL_GROUPS.items():
            if (block in blocks or groups.get(block) == g) and g in atol:
                return float(atol[g])
        return float(default)

    for b in layout.blocks:
        if b != "rx":
            out[layout.slice(b)] = value(b)
    if layout.n_rx:
        chans = layout.channels
        ch = np.tile(np.array([value("V_N" if c == "V_bus" else c) for c in chans]),
                     layout.n_rx // len(chans))
        out[layout.slice("rx")] = ch
    return out


def inter_dg_couplings(model) -> np.ndarray:
    """Mask of the Jacobian entries (data order) that couple controller or converter states of
    two different DGs: the consensus terms of ideal communication links."""
    from .assembly import CONVERTER_BLOCKS

    lay = model.layout
    owner = np.full(lay.n, -1, np.int64)
    for b in lay.states:
        owner[lay.slice(b)] = np.arange(lay.n_dg)
    if lay.n_cv:
        for b in CONVERTER_BLOCKS:
            owner[lay.slice(b)] = model.net.converter.idx
    ind, ptr = model.jac_indices, model.jac_indptr
    col = np.repeat(np.arange(lay.n), np.diff(ptr))
    ro, co = owner[ind], owner[col]
    return (ro >= 0) & (co >= 0) & (ro != co)


def delayed_copies(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The receivers' copies that a continuous delayed link feeds in this window: copy index,
    source state and delay (:mod:`dcmg.components.links`)."""
    from ..components.links import sources

    lay, net, op = model.layout, model.net, model.op
    if not (model.links and lay.n_rx):
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0)
    link = np.repeat(np.arange(2 * net.n_link) // 2, len(lay.channels))
    sel = (op.link_period[link] == 0) & (op.link_delay[link] > 0)
    rx = np.arange(lay.slice("rx").start, lay.slice("rx").stop)[sel]
    return rx, sources(lay, net).ravel()[sel], op.link_delay[link][sel]
