"""The controller protocol: what one controller module declares, and the assembly context the
model hands to it.

A controller is one module with one :class:`ControllerType` subclass that declares, together:

- its parameters (:attr:`ControllerType.params`, :class:`~dcmg.controllers.params.Param` entries
  with symbol, unit, default, bounds, per DG or global, and doc) and the rules between them
  (:meth:`ControllerType.check`);
- its named states (:attr:`ControllerType.states`, :class:`State` entries with unit and tolerance
  group), which the model lays out for its DGs; the controller addresses them by name
  (``asm.offsets["xi"]``) and reads its neighbours' copies by name (:meth:`Assembly.recv`);
- its equations: the constant terms (below), the conserved sums of its states
  (:meth:`ControllerType.invariants`), the scales and the starting guess of the steady-state solve.

The controller contributes to the closed loop in two parts:

- a constant (linear) part, returned by :meth:`ControllerType.assemble` as sparse triplets: the rows
  of its own states (``A`` entries and constants) and the linear part of the converter set-point
  ``u = U y + u0`` of its DGs. The model's analytic Jacobian holds these entries exactly.
- a nonlinear part, for controllers of the nested family only: their DG-local nonlinearities
  (omega1, omega2, sigma, the leakage rho) run in the compiled kernels of :mod:`dcmg.model.kernels`, with
  analytic derivatives, selected per DG.

A new linear controller is a subclass implementing :meth:`assemble` (and :meth:`initial_states` /
:meth:`invariants` when it has integrators with conserved sums), registered with
:func:`dcmg.register_controller` (docs/controllers.md, Writing a controller).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from .params import Band, Param

#: the tolerance groups a state may join (``atol={"A": ..., "V": ..., "ctrl": ...}``)
STATE_GROUPS = ("A", "V", "ctrl")
#: the global-stability probe's box groups a state may join
STATE_BOXES = ("v", "lambda", "zeta")


@dataclass(frozen=True)
class State:
    """One named state of a controller, one entry per DG on that controller.

    Attributes
    ----------
    name : str
        Its name: the block of the state vector (``lambda``), the state names (``lambda[DG1]``),
        the key of per-group tolerances and of results.
    unit : str
        SI unit of the state (``"V"``, ``"V s"``; ``"p.u."`` for per-unit currents).
    doc : str
        What it is.
    group : str
        Its absolute-tolerance group (:data:`STATE_GROUPS`).
    scale : float or str
        Its natural size, a number [its unit] or a band symbol (``"D"``, ``"V_n"``): the
        global-stability probe draws and measures it on this scale.
    box : str
        The probe's box group that sets how far from the equilibrium it is drawn
        (:data:`dcmg.analysis.probe.DEFAULT_BOX`: ``v``, ``lambda`` or ``zeta``).
    equilibrium_start : bool
        With ``scenario.lambda0 = "equilibrium"`` the state starts, when the controller starts,
        at its value at the normal-operation equilibrium (a controller that has been running);
        else from zero. The nested family's ``lambda`` and ``zeta``.

    Examples
    --------
    >>> import dcmg
    >>> xi = dcmg.State("xi", "V", "the restoration integral added to the droop's set-point")
    >>> xi.group, xi.box, xi.equilibrium_start          # the defaults
    ('ctrl', 'lambda', False)
    >>> [s.name for s in dcmg.controllers.CONTROLLERS["nested"].states]   # the paper's controller
    ['v', 'lambda', 'zeta']
    >>> v = dcmg.controllers.CONTROLLERS["nested"].states[0]
    >>> band = dcmg.load_case("paper4").controller.band
    >>> v.scale == "D" and v.scale_for(band) == band.D    # v is measured on the band's half-width
    True
    """

    name: str
    unit: str
    doc: str
    group: str = "ctrl"
    scale: float | str = 1.0
    box: str = "lambda"
    equilibrium_start: bool = False

    def scale_for(self, band: Band) -> float:
        """:attr:`scale` in the state's unit for ``band``."""
        return band.symbols()[self.scale] if isinstance(self.scale, str) else float(self.scale)


@dataclass
class Assembly:
    """What a controller needs to write its terms: the state offsets, its DGs, masks and the
    communication links among its DGs (the ``lap_*`` triplets of the weighted Laplacian restricted
    to the links whose two ends run this controller and are connected).

    Examples
    --------
    A controller that keeps the context it is handed, on DG1-DG3 of paper4 (DG4 stays nested):

    >>> import dcmg
    >>> import numpy as np
    >>> from dcmg.controllers.droop import V_REF
    >>> seen = []
    >>> class Spy(dcmg.ControllerType):
    ...     name = "spy"
    ...     params = (V_REF,)
    ...     communicates = True
    ...     def assemble(self, asm):
    ...         seen.append(asm)
    ...         part = dcmg.Part()
    ...         part.u0 = [(asm.idx, asm.ctrl.V_ref[asm.idx])]
    ...         return part
    >>> _ = dcmg.register_controller(Spy())
    >>> case = dcmg.load_case("paper4", overrides={"controller.type": ["spy", "spy", "spy", "nested"]})
    >>> _ = dcmg.equilibrium(case)
    >>> asm = seen[-1]
    >>> asm.idx.tolist()                            # its DGs
    [0, 1, 2]
    >>> bool(np.allclose(asm.Lam, 1.0 / case.network.I_rated))
    True
    >>> L = np.zeros((4, 4))                        # the ring's links among its DGs: a path
    >>> np.add.at(L, (asm.lap_i, asm.lap_j), asm.lap_w)
    >>> L.astype(int).tolist()
    [[1, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 1, 0], [0, 0, 0, 0]]
    """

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
    #: receiver copies (dcmg.components.links): the rx block's offset and, per Laplacian entry, the column
    #: offset of its directed link's copies (-1: read the sender's own state)
    rx_base: np.ndarray | None = None
    #: what a directed link carries (:attr:`dcmg.model.Layout.channels`): the controller
    #: states present, ``I_G`` and ``V_bus``
    channels: tuple = ()

    def recv(self, channel: str, cols: np.ndarray) -> np.ndarray:
        """The columns the receivers ``lap_i`` read for the senders' ``channel`` (one of the
        controller's states, ``I_G`` or ``V_bus``), given the senders' own state columns ``cols``
        (aligned with the Laplacian entries): the sender's state over an ideal link and on the
        diagonal, the receiver's copy over a sampled or delayed link."""
        cols = np.asarray(cols)
        if self.rx_base is None:
            return cols
        return np.where(self.rx_base >= 0, self.rx_base + self.channels.index(channel), cols)


@dataclass
class Part:
    """A controller's constant contribution: ``A`` triplets and constants of its state rows, and
    the linear set-point map ``u[i] = sum U[i, k] y[k] + u0[i]`` of its DGs.

    Examples
    --------
    The I-V droop ``u = V_ref - m_d I_G / I_rated`` (``V*`` before the controller starts) as a
    set-point map:

    >>> import dcmg
    >>> from dcmg.controllers.droop import M_D, V_REF
    >>> class MyDroop(dcmg.ControllerType):
    ...     name = "my_droop"
    ...     params = (V_REF, M_D)
    ...     def assemble(self, asm):
    ...         c, idx, on = asm.ctrl, asm.idx, asm.active[asm.idx].astype(float)
    ...         part = dcmg.Part()
    ...         part.U = [(idx, asm.offsets["I_G"] + idx, -on * c.m_d[idx] * asm.Lam[idx])]
    ...         part.u0 = [(idx, on * c.V_ref[idx] + (1.0 - on) * c.V_star)]
    ...         return part
    >>> _ = dcmg.register_controller(MyDroop())
    >>> mine = dcmg.equilibrium(dcmg.load_case("paper4", overrides={"controller.type": "my_droop"}))
    >>> ref = dcmg.equilibrium(dcmg.load_case("paper4", overrides={"controller.type": "droop"}))
    >>> bool(abs(mine.u - ref.u).max() < 1e-9)      # the shipped droop's equations
    True
    """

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
    params : tuple of Param
        The parameters it reads, in the order of the docs. A parameter another controller declares
        too is the same :class:`Param` object (droop's ``V_ref`` in the secondary control).
    states : tuple of State
        Its named states, per DG.
    communicates : bool
        Whether it uses the communication graph (its own DGs' subgraph must be connected).
    nested_kernel : bool
        Whether its nonlinear terms run in the nested-family kernel (the paper's controller and
        its predecessor only).
    saturates : bool
        Nested family: lambda enters through sigma (the paper's controller) or directly.
    fixed : dict
        Parameters this controller fixes (value or band symbol), whatever the case file says.
    certificate : str
        Empty when the paper's certificate applies, else why it does not.

    Examples
    --------
    A controller without states that holds every DG at its reference ``V_ref`` (no feedback):

    >>> import dcmg
    >>> from dcmg.controllers.droop import V_REF
    >>> class Hold(dcmg.ControllerType):
    ...     name = "hold"
    ...     title = "every DG holds V_ref"
    ...     params = (V_REF,)
    ...     def assemble(self, asm):
    ...         part = dcmg.Part()
    ...         part.u0 = [(asm.idx, asm.ctrl.V_ref[asm.idx])]
    ...         return part
    >>> _ = dcmg.register_controller(Hold())
    >>> case = dcmg.load_case("paper4", overrides={"controller.type": "hold",
    ...                                            "controller.V_ref": 48.0})
    >>> dcmg.equilibrium(case).u.tolist()
    [48.0, 48.0, 48.0, 48.0]
    >>> type(dcmg.certify(case)).__name__             # the paper's certificate does not apply
    'NotApplicable'
    """

    name = ""
    title = ""
    source = ""
    params: tuple[Param, ...] = ()
    states: tuple[State, ...] = ()
    communicates = False
    nested_kernel = False
    saturates = False
    fixed: dict = {}
    certificate = "the paper's certificate is for its nested controller only"

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @abstractmethod
    def assemble(self, asm: Assembly) -> Part:
        """The constant part of this controller's equations for the DGs ``asm.idx``."""

    def check(self, values: dict, idx: np.ndarray, band: Band, dgs: list[str]) -> str | None:
        """Rules between parameters beyond their bounds, for the DGs ``idx`` on this controller
        (``values``: every parameter resolved, SI; ``dgs``: the DG names): None when they hold,
        else the message ``field = value: rule`` (the case file's name is put in front)."""
        return None

    def row_scale(self, ctrl, idx: np.ndarray, net) -> tuple[np.ndarray, np.ndarray]:
        """Per-state ``(row, column)`` scales of the steady-state solve, shape
        (len(states), len(idx)): rows turn a state derivative into a p.u. residual, columns are
        the states' p.u. bases."""
        ones = np.ones((len(self.states), idx.size))
        return ones, ones * net.V_n

    def initial_states(self, ctrl, idx: np.ndarray, share: float) -> np.ndarray:
        """Starting guess (len(states), len(idx)) of the states for the steady-state solve, given
        the load's share of the ratings ``share`` [p.u.] under ``u = V*``."""
        return np.zeros((len(self.states), idx.size))

    def invariants(self, asm: Assembly) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Conserved linear sums of this controller's states over its connected DGs: a list of
        ``(row, columns, weights)``. The steady-state solve replaces equation ``row`` (redundant,
        since the sum of those rows vanishes identically) with ``sum weights * y[columns] = 0``,
        the value the sum has from a start at rest."""
        return []

    def time_constant(self, ctrl, idx: np.ndarray) -> np.ndarray:
        """The slowest time constant [s] of each of its DGs ``idx`` (how long to let it settle)."""
        return np.zeros(idx.size)
