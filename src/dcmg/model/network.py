"""Physical and communication layers of a DC microgrid.

A :class:`Network` holds buses (shunt capacitors), RL lines, DGs behind RL filters, ZIP loads and the
communication graph between DGs, all in SI units. Incidence matrices follow docs/model.md, Equations: a line j
from bus a to bus b has ``beta_E[j, a] = -1`` and ``beta_E[j, b] = +1``; ``beta_G[i, k] = 1`` when DG i
feeds bus k.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np
import scipy.sparse as sp

from ..errors import ModelError

if TYPE_CHECKING:
    from ..components.converter import Converter
    from ..components.links import LinkModel


@dataclass(frozen=True)
class Network:
    """Static description of a DC microgrid (SI units).

    Parameters
    ----------
    V_n : float
        Nominal voltage [V].
    buses : tuple of str
        Bus names; ``C`` their shunt capacitances [F].
    lines : tuple of str
        Line names; ``line_from``/``line_to`` bus indices, ``R_line`` [ohm], ``L_line`` [H].
    dgs : tuple of str
        DG names; ``dg_bus`` bus index, ``R_dg`` [ohm], ``L_dg`` [H] (filter), ``I_rated`` [A].
    loads : tuple of str
        Load names; ``load_bus`` bus index, ``G_load`` [S], ``I_load`` [A] (constant current),
        ``P_load`` [W] (constant power, :mod:`dcmg.components.loads`) and ``V_P_load`` [V] (its threshold; by
        default ``0.7 V_n``).
    converter : Converter, optional
        The DGs' converter models (:mod:`dcmg.components.converter`; default: every DG zero-order).
    link_model : LinkModel, optional
        The communication links' sampling, delay and loss (:mod:`dcmg.components.links`; default: ideal).
    links : ndarray of shape (m, 2)
        Communication links as pairs of DG indices; ``link_weight`` the adjacency weights a_ij.
    """

    V_n: float
    buses: tuple[str, ...]
    C: np.ndarray
    lines: tuple[str, ...]
    line_from: np.ndarray
    line_to: np.ndarray
    R_line: np.ndarray
    L_line: np.ndarray
    dgs: tuple[str, ...]
    dg_bus: np.ndarray
    R_dg: np.ndarray
    L_dg: np.ndarray
    I_rated: np.ndarray
    loads: tuple[str, ...]
    load_bus: np.ndarray
    G_load: np.ndarray
    I_load: np.ndarray
    links: np.ndarray
    link_weight: np.ndarray
    _index: dict = field(default_factory=dict, repr=False, compare=False)
    P_load: np.ndarray | None = None
    V_P_load: np.ndarray | None = None
    converter: Converter | None = None
    link_model: LinkModel | None = None

    def __post_init__(self):
        from ..components.converter import Converter
        from ..components.links import LinkModel
        from ..components.loads import V_P_DEFAULT

        if self.link_model is None:
            object.__setattr__(self, "link_model", LinkModel.ideal(len(self.links)))
        if self.converter is None:
            object.__setattr__(self, "converter", Converter.zero_order(len(self.dgs)))

        if self.P_load is None:
            object.__setattr__(self, "P_load", np.zeros(len(self.loads)))
        if self.V_P_load is None:
            object.__setattr__(self, "V_P_load", np.full(len(self.loads), V_P_DEFAULT * self.V_n))

    @property
    def n_dg(self) -> int:
        return len(self.dgs)

    @property
    def n_line(self) -> int:
        return len(self.lines)

    @property
    def n_bus(self) -> int:
        return len(self.buses)

    def zero_order(self) -> Network:
        """This grid with every DG's converter zero-order (the same steady states: an averaged
        converter's inner loops make its output equal its set-point there)."""
        from dataclasses import replace

        from ..components.converter import Converter

        return replace(self, converter=Converter.zero_order(self.n_dg))

    @property
    def n_cv(self) -> int:
        """Number of DGs with the averaged converter model (each adds four states)."""
        return int(np.count_nonzero(self.converter.averaged))

    @property
    def n_load(self) -> int:
        return len(self.loads)

    @property
    def n_link(self) -> int:
        return len(self.links)

    def index(self, kind: str, name: str) -> int:
        """Position of unit ``name`` of ``kind`` ('bus', 'line', 'dg', 'load', 'link')."""
        names = {
            "bus": self.buses,
            "line": self.lines,
            "dg": self.dgs,
            "load": self.loads,
            "link": self.link_names,
        }[kind]
        try:
            return names.index(name)
        except ValueError:
            raise ModelError(f"unknown {kind} '{name}' (known: {', '.join(names)})") from None

    @property
    def link_names(self) -> tuple[str, ...]:
        return tuple(f"{self.dgs[a]}-{self.dgs[b]}" for a, b in self.links)

    # --- incidence and Laplacian -------------------------------------------------------------
    def beta_E(self, line_on: np.ndarray | None = None) -> sp.csr_matrix:
        """Line-bus incidence (n_line x n_bus); rows of switched-off lines are zero."""
        on = np.ones(self.n_line, bool) if line_on is None else np.asarray(line_on, bool)
        j = np.arange(self.n_line)
        rows = np.concatenate([j[on], j[on]])
        cols = np.concatenate([self.line_from[on], self.line_to[on]])
        vals = np.concatenate([-np.ones(on.sum()), np.ones(on.sum())])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.n_line, self.n_bus))

    def beta_G(self, dg_on: np.ndarray | None = None) -> sp.csr_matrix:
        """DG-bus incidence (n_dg x n_bus); rows of disconnected DGs are zero."""
        on = np.ones(self.n_dg, bool) if dg_on is None else np.asarray(dg_on, bool)
        i = np.arange(self.n_dg)[on]
        return sp.csr_matrix(
            (np.ones(i.size), (i, self.dg_bus[on])), shape=(self.n_dg, self.n_bus)
        )

    def load_incidence(self) -> sp.csr_matrix:
        """Load-bus incidence (n_load x n_bus)."""
        return sp.csr_matrix(
            (np.ones(self.n_load), (np.arange(self.n_load), self.load_bus)),
            shape=(self.n_load, self.n_bus),
        )

    def laplacian_triplets(self, link_on: np.ndarray | None = None):
        """``(rows, cols, values)`` of the weighted Laplacian over the active links."""
        on = np.ones(self.n_link, bool) if link_on is None else np.asarray(link_on, bool)
        a, b, w = self.links[on, 0], self.links[on, 1], self.link_weight[on]
        return (np.concatenate([a, b, a, b]), np.concatenate([b, a, a, b]),
                np.concatenate([-w, -w, w, w]))

    def laplacian(self, link_on: np.ndarray | None = None) -> sp.csr_matrix:
        """Weighted Laplacian of the communication graph (n_dg x n_dg) over the active links."""
        r, c, v = self.laplacian_triplets(link_on)
        return sp.csr_matrix((v, (r, c)), shape=(self.n_dg, self.n_dg))

    # --- graph checks ------------------------------------------------------------------------
    def comm_graph(self, dg_on=None, link_on=None) -> nx.Graph:
        """Communication graph over the connected DGs and active links."""
        dg_on = np.ones(self.n_dg, bool) if dg_on is None else np.asarray(dg_on, bool)
        link_on = np.ones(self.n_link, bool) if link_on is None else np.asarray(link_on, bool)
        g = nx.Graph()
        g.add_nodes_from(self.dgs[i] for i in np.flatnonzero(dg_on))
        for (a, b), on in zip(self.links, link_on, strict=True):
            if on and dg_on[a] and dg_on[b]:
                g.add_edge(self.dgs[a], self.dgs[b])
        return g

    def electrical_graph(self, bus_on=None, line_on=None) -> nx.Graph:
        """Electrical graph over the energized buses and closed lines."""
        bus_on = np.ones(self.n_bus, bool) if bus_on is None else np.asarray(bus_on, bool)
        line_on = np.ones(self.n_line, bool) if line_on is None else np.asarray(line_on, bool)
        g = nx.Graph()
        g.add_nodes_from(self.buses[k] for k in np.flatnonzero(bus_on))
        for j in np.flatnonzero(line_on):
            a, b = self.line_from[j], self.line_to[j]
            if bus_on[a] and bus_on[b]:
                g.add_edge(self.buses[a], self.buses[b])
        return g


def check_topology(net: Network, dg_on, line_on, bus_on, link_on, when: str = "",
                   groups: list[np.ndarray] | None = None) -> None:
    """Raise :class:`ModelError` if the communication graph of the connected DGs is not connected
    (the paper's Assumption 1) or an energized bus has no path to a connected DG.

    ``groups`` are the DG masks of the controllers that communicate (default: every DG, one
    controller); each uses only the links between its own DGs, and that subgraph must be connected
    over its connected DGs. A controller without communication needs no links."""
    where = f" {when}" if when else ""
    dg_on = np.asarray(dg_on, bool)
    if not dg_on.any():
        raise ModelError(f"no DG is connected{where}")
    masks = [np.ones(net.n_dg, bool)] if groups is None else groups
    for mask in masks:
        sel = dg_on & np.asarray(mask, bool)
        if not sel.any():
            continue
        lk = np.asarray(link_on, bool).copy()
        if net.n_link:
            lk &= mask[net.links[:, 0]] & mask[net.links[:, 1]]
        g = net.comm_graph(sel, lk)
        if not nx.is_connected(g):
            parts = sorted(sorted(c) for c in nx.connected_components(g))
            among = "" if groups is None or (len(masks) == 1 and mask.all()) else \
                " between the DGs on the same controller"
            raise ModelError(
                f"communication graph{among} is disconnected{where}: components "
                + " | ".join(",".join(p) for p in parts)
                + " (Assumption 1 requires a connected graph)"
            )
    eg = net.electrical_graph(bus_on, line_on)
    fed = {net.buses[net.dg_bus[i]] for i in np.flatnonzero(dg_on)}
    for comp in nx.connected_components(eg):
        if not comp & fed:
            raise ModelError(
                f"bus {sorted(comp)[0]} has no electrical path to a connected DG{where}"
            )
