"""Switching state of a grid during one event window: which units are connected, present load values,
and whether the controller is active.

Effective connection follows docs/model.md (Events and the start of a run): a disconnected bus takes
out its loads, the DGs on it and
every line touching it; a DG that is out also takes its communication links out.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .network import Network


@dataclass(frozen=True)
class Operating:
    """Explicit switch states (``*_off`` masks, True = opened by an event), present load values and
    the controller activation flag. The effective masks are derived properties."""

    net: Network
    dg_off: np.ndarray
    line_off: np.ndarray
    bus_off: np.ndarray
    load_off: np.ndarray
    link_off: np.ndarray
    G_load: np.ndarray
    I_load: np.ndarray
    control_on: bool
    P_load: np.ndarray | None = None
    #: the links' present parameters (dcmg.components.links; events may change them)
    link_period: np.ndarray | None = None
    link_jitter: np.ndarray | None = None
    link_delay: np.ndarray | None = None
    link_loss: np.ndarray | None = None

    def __post_init__(self):
        if self.P_load is None:
            object.__setattr__(self, "P_load", self.net.P_load.astype(float).copy())
        lm = self.net.link_model
        for f in ("period", "jitter", "delay", "loss"):
            if getattr(self, f"link_{f}") is None:
                object.__setattr__(self, f"link_{f}", getattr(lm, f).astype(float).copy())

    @classmethod
    def base(cls, net: Network, control_on: bool = True) -> Operating:
        """Everything connected, the network's own load values."""
        return cls(
            net=net,
            dg_off=np.zeros(net.n_dg, bool),
            line_off=np.zeros(net.n_line, bool),
            bus_off=np.zeros(net.n_bus, bool),
            load_off=np.zeros(net.n_load, bool),
            link_off=np.zeros(net.n_link, bool),
            G_load=net.G_load.astype(float).copy(),
            I_load=net.I_load.astype(float).copy(),
            control_on=control_on,
            P_load=net.P_load.astype(float).copy(),
        )

    def replace(self, **kw) -> Operating:
        return replace(self, **kw)

    @property
    def bus_on(self) -> np.ndarray:
        return ~self.bus_off

    @property
    def dg_on(self) -> np.ndarray:
        return ~self.dg_off & self.bus_on[self.net.dg_bus]

    @property
    def line_on(self) -> np.ndarray:
        n = self.net
        return ~self.line_off & self.bus_on[n.line_from] & self.bus_on[n.line_to]

    @property
    def load_on(self) -> np.ndarray:
        return ~self.load_off & self.bus_on[self.net.load_bus]

    @property
    def link_on(self) -> np.ndarray:
        d = self.dg_on
        L = self.net.links
        if L.size == 0:
            return np.zeros(0, bool)
        return ~self.link_off & d[L[:, 0]] & d[L[:, 1]]

    @property
    def G_bus(self) -> np.ndarray:
        """Constant conductance per bus [S] from the connected loads."""
        return np.bincount(self.net.load_bus, weights=self.G_load * self.load_on,
                           minlength=self.net.n_bus)

    @property
    def P_on(self) -> np.ndarray:
        """Constant power per load [W] (zero for disconnected loads)."""
        return self.P_load * self.load_on

    @property
    def I_bus(self) -> np.ndarray:
        """Constant current per bus [A] from the connected loads."""
        return np.bincount(self.net.load_bus, weights=self.I_load * self.load_on,
                           minlength=self.net.n_bus)
