"""The controller interface and the assembly context the model hands to each controller.

A controller acts on the DGs assigned to it. Each DG has three controller-state slots in the state
vector (``x1, x2, x3``, the blocks named ``v``, ``lambda``, ``zeta`` after the paper's controller); a
controller names the slots it uses and leaves the others held at zero. It contributes to the closed
loop in two parts:

- a constant (linear) part, returned by :meth:`ControllerType.assemble` as sparse triplets: the rows
  of its own states (``A`` entries and constants) and the linear part of the converter set-point
  ``u = U y + u0`` of its DGs. The model's analytic Jacobian holds these entries exactly.
- a nonlinear part, for controllers of the nested family only: their DG-local nonlinearities
  (omega1, omega2, sigma, the leakage rho) run in the compiled kernels of :mod:`dcmg.kernels`, with
  analytic derivatives, selected per DG.

A new linear controller is a subclass implementing :meth:`assemble` (and :meth:`initial_states` /
:meth:`invariants` when it has integrators with conserved sums); a nonlinear one also needs a kernel.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Assembly:
    """What a controller needs to write its terms: the state offsets, its DGs, masks and the
    communication links among its DGs (the ``lap_*`` triplets of the weighted Laplacian restricted
    to the links whose two ends run this controller and are connected)."""

    net: object
    ctrl: object
    op: object
    offsets: dict
    idx: np.ndarray              # the controller's DGs
    active: np.ndarray           # per DG (all DGs): connected and controller running
    Lam: np.ndarray              # 1 / I_rated per DG
    lap_i: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    lap_j: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    lap_w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: receiver copies (dcmg.links): the rx block's offset and, per Laplacian entry, the column
    #: offset of its directed link's copies (-1: read the sender's own state)
    rx_base: np.ndarray | None = None

    def recv(self, channel: str, cols: np.ndarray) -> np.ndarray:
        """The columns the receivers ``lap_i`` read for the senders' ``channel`` (one of
        :data:`dcmg.links.CHANNELS`), given the senders' own state columns ``cols`` (aligned with
        the Laplacian entries): the sender's state over an ideal link and on the diagonal, the
        receiver's copy over a sampled or delayed link."""
        from ..links import CHANNELS

        cols = np.asarray(cols)
        if self.rx_base is None:
            return cols
        return np.where(self.rx_base >= 0, self.rx_base + CHANNELS.index(channel), cols)

    @property
    def slots(self) -> tuple[int, int, int]:
        o = self.offsets
        return o["v"], o["lambda"], o["zeta"]


@dataclass
class Part:
    """A controller's constant contribution: ``A`` triplets and constants of its state rows, and
    the linear set-point map ``u[i] = sum U[i, k] y[k] + u0[i]`` of its DGs."""

    A: list = field(default_factory=list)        # [(rows, cols, vals)]
    c: list = field(default_factory=list)        # [(rows, vals)]
    U: list = field(default_factory=list)        # [(dg_rows, state_cols, vals)]
    u0: list = field(default_factory=list)       # [(dg_rows, vals)]


class ControllerType(ABC):
    """Base class of the controllers (see the module docstring).

    Class attributes
    ----------------
    name, title, source : str
        Registry name, one-line title and the publication its equations follow.
    slots : tuple of str
        Names of the state slots it uses (x1, x2, x3 in order); unused slots are held at zero.
    communicates : bool
        Whether it uses the communication graph (its own DGs' subgraph must be connected).
    nested_kernel : bool
        Whether its nonlinear terms run in the nested-family kernel.
    fixed : dict
        Parameters this controller fixes (value or band symbol), whatever the case file says.
    certificate : str
        Empty when the paper's certificate applies, else why it does not.
    """

    name = ""
    title = ""
    source = ""
    slots: tuple[str, ...] = ()
    communicates = False
    nested_kernel = False
    fixed: dict = {}
    certificate = "the paper's certificate is for its nested controller only"

    @abstractmethod
    def assemble(self, asm: Assembly) -> Part:
        """The constant part of this controller's equations for the DGs ``asm.idx``."""

    def row_scale(self, ctrl, idx: np.ndarray, net) -> tuple[np.ndarray, np.ndarray]:
        """Per-slot ``(row, column)`` scales of the steady-state solve, shape (3, len(idx)):
        rows turn a state derivative into a p.u. residual, columns are the states' p.u. bases."""
        ones = np.ones((3, idx.size))
        return ones, ones * net.V_n

    def initial_states(self, ctrl, idx: np.ndarray, share: float) -> np.ndarray:
        """Starting guess (3, len(idx)) of the slots for the steady-state solve, given the load's
        share of the ratings ``share`` [p.u.] under ``u = V*``."""
        return np.zeros((3, idx.size))

    def invariants(self, asm: Assembly) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Conserved linear sums of this controller's states over its connected DGs: a list of
        ``(row, columns, weights)``. The steady-state solve replaces equation ``row`` (redundant,
        since the sum of those rows vanishes identically) with ``sum weights * y[columns] = 0``,
        the value the sum has from a start at rest."""
        return []

    def time_constant(self, ctrl, idx: np.ndarray) -> np.ndarray:
        """The slowest time constant [s] of each of its DGs ``idx`` (how long to let it settle)."""
        return np.zeros(idx.size)
