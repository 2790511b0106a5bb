"""Closed-loop model (docs/model.md, Equations): state layout, right-hand side and analytic sparse Jacobian.

States, in this order (:class:`Layout`): ``I_G`` (DG currents), ``I_E`` (line currents), ``V_N``
(bus voltages), then one block per named state of the controllers present (one entry per DG;
the paper's controller declares ``v``, ``lambda``, ``zeta``, :mod:`dcmg.controllers`), the
averaged converters' blocks (:mod:`dcmg.components.converter`) and the receivers' copies of
sampled or delayed links (:mod:`dcmg.components.links`). ``I_P`` is the current of the loads'
constant-power parts (:mod:`dcmg.components.loads`)::

    L_G dI_G/dt = u - beta_G V_N - R_G I_G             u: the DG's controller
    L_E dI_E/dt = -beta_E V_N - R_E I_E
    C   dV_N/dt = beta_E^T I_E + beta_G^T I_G - G V_N - I_cte - I_P(V_N)    (ZIP loads)
    controller states: the DG's controller (the paper's, for example:
    tau   dv/dt = -rho(v) v + K_v (sigma(lambda) - Lambda I_G) - B_v v
    tau_p dlambda/dt = Lambda I_G - sigma(lambda) - Lap zeta - k Lap lambda - B_lambda (lambda - lambda*)
    tau_d dzeta/dt   = Lap lambda - B_zeta zeta)

The model composes the network with one controller per DG: each controller writes its constant terms
(its state rows and the linear part of its set-points, :meth:`ControllerType.assemble`), the
converter and load modules write theirs (:func:`dcmg.components.converter.terms`,
:func:`dcmg.components.loads.terms`), and the compiled kernels add the components' nonlinear
terms. The right-hand side is ``A y + c + N(y)``: ``A`` a constant sparse matrix (the whole
network and every linear term), ``N`` the nonlinearities of the nested-family DGs, of the
constant-power loads and of the averaged converters' loops (the nested set-point they track,
their duty-cycle limits). The Jacobian is ``A + dN/dy``, where ``dN/dy`` has six diagonal blocks
over the nested-family DGs, the bus-voltage diagonal of the constant-power loads and the
converters' entries; it is assembled into a fixed CSC pattern, so one Jacobian costs a few vector
operations whatever the grid size.

States of units that are out (a disconnected DG's current, controller and converter, an open
line's current, an isolated bus's voltage), the controller states before activation and the
blocks a DG's controller does not have are *held*: their derivative and their Jacobian rows are
zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..components import converter, loads
from ..controllers import CONTROLLERS, Assembly, Controller, nested
from ..controllers.nested import kernel_parameters
from ..controllers.registry import SHIPPED
from ..errors import ModelError
from . import kernels as K
from .network import Network
from .operating import Operating

#: the blocks of the network's states, ahead of the controllers' (:meth:`Layout.of`)
NETWORK_BLOCKS = ("I_G", "I_E", "V_N")
#: the blocks of the averaged converters' states (:mod:`dcmg.components.converter`)
CONVERTER_BLOCKS = converter.STATES
#: what a directed link carries besides the sender's controller states: its current and its
#: bus voltage (:attr:`Layout.channels`)
NETWORK_CHANNELS = ("I_G", "V_bus")


@dataclass(frozen=True)
class Layout:
    """Named slices of the state vector: the network's blocks ``I_G, I_E, V_N``, then one block per
    named controller state of the controllers present (:attr:`states`, one entry per DG; a DG
    whose controller lacks that state holds it at zero), then, with ``n_cv`` DGs on the averaged
    converter model, the blocks ``i_L, v_C, x_v, x_c`` (:data:`CONVERTER_BLOCKS`, one entry per
    such DG), then the receivers' copies ``rx`` of sampled or delayed links."""

    n_dg: int
    n_line: int
    n_bus: int
    n_cv: int = 0
    n_rx: int = 0
    #: the controller states' blocks, in the registry's order of the controllers present
    states: tuple[str, ...] = ()

    @classmethod
    def of(cls, net: Network, ctrl: Controller) -> Layout:
        """The layout of the state vector of ``net`` under the controllers ``ctrl``."""
        states = controller_states(ctrl)
        n_ch = len(states) + len(NETWORK_CHANNELS)
        n_rx = 2 * net.n_link * n_ch if net.link_model.copies else 0
        return cls(net.n_dg, net.n_line, net.n_bus, net.n_cv, n_rx, states)

    @property
    def channels(self) -> tuple[str, ...]:
        """What a directed link carries: the sender's controller states, ``I_G`` and ``V_bus``."""
        return self.states + NETWORK_CHANNELS

    @property
    def blocks(self) -> tuple[str, ...]:
        return (NETWORK_BLOCKS + self.states + (CONVERTER_BLOCKS if self.n_cv else ())
                + (("rx",) if self.n_rx else ()))

    @property
    def sizes(self) -> tuple[int, ...]:
        i, j, k = self.n_dg, self.n_line, self.n_bus
        return ((i, j, k) + (i,) * len(self.states) + ((self.n_cv,) * 4 if self.n_cv else ())
                + ((self.n_rx,) if self.n_rx else ()))

    @property
    def n(self) -> int:
        return sum(self.sizes)

    @cached_property
    def offsets(self) -> dict[str, int]:
        off = np.concatenate([[0], np.cumsum(self.sizes)])
        return {b: int(o) for b, o in zip(self.blocks, off[:-1], strict=True)}

    def slice(self, block: str) -> slice:
        o = self.offsets[block]
        return slice(o, o + self.sizes[self.blocks.index(block)])

    def has(self, block: str) -> bool:
        return block in self.offsets

    def state(self, y: np.ndarray, name: str) -> np.ndarray:
        """Controller state ``name`` of every DG (last axis of ``y``), zeros when no controller
        present has it (its DGs hold it at zero, as every DG does before the activation)."""
        y = np.asarray(y)
        if name in self.offsets:
            return y[..., self.slice(name)]
        return np.zeros(y.shape[:-1] + (self.n_dg,))

    @property
    def I_G(self) -> slice:
        return self.slice("I_G")

    @property
    def I_E(self) -> slice:
        return self.slice("I_E")

    @property
    def V_N(self) -> slice:
        return self.slice("V_N")

    # the nested family's blocks (dcmg.controllers.nested), for the analyses of that family
    @property
    def v(self) -> slice:
        return self.slice("v")

    @property
    def lam(self) -> slice:
        return self.slice("lambda")

    @property
    def zeta(self) -> slice:
        return self.slice("zeta")

    def names(self, net: Network, ctrl: Controller | None = None) -> list[str]:
        """State names ``block[unit]`` (``eta[DG1]``, ``rx.lambda[DG1>DG2]``)."""
        out = [f"{b}[{u}]" for b, units in (("I_G", net.dgs), ("I_E", net.lines),
                                             ("V_N", net.buses)) for u in units]
        for b in self.states:
            out += [f"{b}[{d}]" for d in net.dgs]
        if self.n_cv:
            cv = net.converter.idx
            out += [f"{b}[{net.dgs[i]}]" for b in CONVERTER_BLOCKS for i in cv]
        if self.n_rx:                   # receiver copies: rx.<channel>[sender>receiver]
            from ..components.links import directed

            snd, rcv = directed(net.links)
            out += [f"rx.{ch}[{net.dgs[a]}>{net.dgs[b]}]" for a, b in zip(snd, rcv, strict=True)
                    for ch in self.channels]
        return out


def controller_states(ctrl: Controller) -> tuple[str, ...]:
    """The named states of the controllers ``ctrl`` runs, in the registry's order (a name two
    controllers declare, the nested family's ``v``, ``lambda``, ``zeta``, is one block)."""
    present = set(ctrl.types)
    out: list[str] = []
    for name, ct in CONTROLLERS.items():
        if name in present:
            out += [s for s in ct.state_names if s not in out]
    return tuple(out)


def uses_state(ctrl: Controller, name: str) -> np.ndarray:
    """Per DG: whether its controller has state ``name``."""
    return np.array([name in CONTROLLERS[t].state_names for t in ctrl.types], bool)


def assembled(ct, asm: Assembly, n: int):
    """``ct.assemble(asm)``; for a registered (plug-in) controller, its terms are checked: index
    arrays within the state vector and the DGs, values finite, one line naming the controller
    (:class:`~dcmg.errors.ModelError`) when not. The shipped controllers are trusted (their
    tests check them) and pay nothing."""
    if any(ct is c for c in SHIPPED):
        return ct.assemble(asm)
    where = f"controller {ct.name!r}"
    try:
        part = ct.assemble(asm)
    except Exception as e:
        raise ModelError(f"{where}: assemble raised {type(e).__name__}: {e}") from None
    n_dg = asm.active.size
    for what, terms, lims in (("A", part.A, (n, n)), ("U", part.U, (n_dg, n)),
                              ("c", part.c, (n,)), ("u0", part.u0, (n_dg,))):
        for k, t in enumerate(terms):
            try:
                idx = [np.asarray(a) for a in t[:-1]]
                val = np.broadcast_to(np.asarray(t[-1], float), idx[0].shape)
                ok = (len(idx) == len(lims) and all(
                    a.shape == idx[0].shape and a.dtype.kind in "iu"
                    and ((a >= 0) & (a < m)).all() for a, m in zip(idx, lims, strict=True))
                    and np.isfinite(val).all())
            except (TypeError, ValueError, IndexError) as e:
                raise ModelError(f"{where}: Part.{what}[{k}]: {e}") from None
            if not ok:
                raise ModelError(f"{where}: Part.{what}[{k}]: index arrays of one shape within "
                                 f"{lims} and finite values are required")
    return part


class Model:
    """The closed loop of one grid, its controllers and an operating state (a frozen object).

    Parameters
    ----------
    net : Network
    ctrl : Controller
        The controller settings of every DG (:mod:`dcmg.controllers`).
    op : Operating
        Switching state; build a new :class:`Model` after an event (cheap: vectorized assembly).
    """

    def __init__(self, net: Network, ctrl: Controller, op: Operating, links: bool = False):
        self.net, self.ctrl, self.op = net, ctrl, op
        #: read sampled or delayed links through the receivers' copies (a simulation); without,
        #: every link is ideal (equilibria, eigenvalues, certificates: at a steady state every
        #: copy equals its source)
        self.layout = lay = Layout.of(net, ctrl)
        self.links = bool(links and lay.n_rx)
        self.Lam = 1.0 / net.I_rated
        dg_on, line_on, bus_on = op.dg_on, op.line_on, op.bus_on
        self.active = active = dg_on & op.control_on
        self._iLG = dg_on / net.L_dg
        iLE = line_on / net.L_line
        iC = bus_on / net.C
        self.G_bus, self.I_bus = op.G_bus, op.I_bus
        li, lj, lw = net.laplacian_triplets(op.link_on)
        self.Lap = sp.csr_matrix((lw, (li, lj)), shape=(lay.n_dg, lay.n_dg))

        o = lay.offsets
        oI, oE, oV = o["I_G"], o["I_E"], o["V_N"]
        i = np.arange(lay.n_dg)
        j = np.arange(lay.n_line)
        k = np.arange(lay.n_bus)
        fb, tb, gb = net.line_from, net.line_to, net.dg_bus
        # (row, col, value) triplets of the network, one line per term of the equations above
        T = [
            (oI + i, oI + i, -self._iLG * net.R_dg),                # L_G dI_G: -R_G I_G
            (oI + i, oV + gb, -self._iLG * dg_on),                  #           -beta_G V_N
            (oE + j, oE + j, -iLE * net.R_line),                    # L_E dI_E: -R_E I_E
            (oE + j, oV + fb, iLE),                                 #   -beta_E V_N (beta = -1 at from)
            (oE + j, oV + tb, -iLE),                                #               (beta = +1 at to)
            (oV + gb, oI + i, iC[gb] * dg_on),                      # C dV_N: +beta_G^T I_G
            (oV + fb, oE + j, -iC[fb] * line_on),                   #         +beta_E^T I_E
            (oV + tb, oE + j, iC[tb] * line_on),
            (oV + k, oV + k, -iC * self.G_bus),                     #         -G V_N
        ]
        n = lay.n
        c = np.zeros(n)
        c[lay.V_N] = -iC * self.I_bus                               # C dV_N: -I_cte
        u0 = np.full(lay.n_dg, ctrl.V_star)                         # u = V* before activation
        self.invariants: list = []
        U: list = []
        if op.control_on:
            u0[:] = 0.0
            for name, idx in ctrl.groups.items():
                ct = CONTROLLERS[name]
                asm = Assembly(net, ctrl, op, o, idx, active, self.Lam, channels=lay.channels)
                if ct.communicates:       # the links between two of its own DGs
                    mine = np.zeros(net.n_dg, bool)
                    mine[idx] = True
                    own = op.link_on.copy()
                    if net.n_link:
                        own &= mine[net.links[:, 0]] & mine[net.links[:, 1]]
                    asm.lap_i, asm.lap_j, asm.lap_w = net.laplacian_triplets(own)
                    if self.links:
                        asm.rx_base = self._rx_base(asm.lap_i, asm.lap_j)
                part = assembled(ct, asm, lay.n)
                T += part.A
                U += part.U
                for r, v in part.c:
                    np.add.at(c, r, v)
                for r, v in part.u0:
                    np.add.at(u0, r, v)
                self.invariants += ct.invariants(asm)
        # u drives the RL filter of a zero-order DG directly; an averaged converter's inner loops
        # track it instead (and its capacitor voltage drives the filter, dcmg.components.converter.terms)
        uI = self._iLG.copy()
        uI[net.converter.idx] = 0.0
        self._uI = uI
        for r, col, v in U:                                         # L_G dI_G: +u (linear part)
            T.append((oI + r, col, uI[r] * v))
        c[lay.I_G] += uI * u0
        self._U = U
        self._u0 = u0
        cvt = converter.terms(net.converter, o, lay.n, dg_on, self._iLG,
                              ctrl.nested_family & bool(op.control_on), U, u0,
                              tuple(o.get(b, 0) for b in nested.SET_POINT_BLOCKS))
        T += cvt.A
        for r, v in cvt.c:
            np.add.at(c, r, v)
        self._cvt = cvt
        rows = np.concatenate([t[0] for t in T])
        cols = np.concatenate([t[1] for t in T])
        vals = np.concatenate([np.broadcast_to(t[2], t[0].shape) for t in T])
        A = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
        A.eliminate_zeros()
        A.sort_indices()
        self.A = A
        self.c = c
        # the nested family's nonlinear DG-diagonal Jacobian blocks (dcmg.controllers.nested)
        nl_r, nl_c = nested.jacobian_pattern(np.flatnonzero(ctrl.nested_family), o)
        # constant-power loads: -I_P(V_N) / C on their bus rows (diagonal Jacobian entries)
        qrow, self._Qf = loads.terms(net.load_bus, op.P_on, net.V_P_load, bus_on, iC, oV)
        Acoo = A.tocoo()
        key_A = Acoo.col.astype(np.int64) * n + Acoo.row
        key_nl = nl_c.astype(np.int64) * n + nl_r
        key_q = qrow.astype(np.int64) * (n + 1)
        keys = np.union1d(np.union1d(np.union1d(key_A, key_nl), key_q),
                          cvt.keys.ravel())                        # = CSC order
        self._jac_data0 = np.zeros(keys.size)
        self._jac_data0[np.searchsorted(keys, key_A)] = Acoo.data
        nl_pos = np.zeros((len(nested.JACOBIAN_BLOCKS), lay.n_dg), np.int64)
        fam = np.flatnonzero(ctrl.nested_family)
        nl_pos[:, fam] = np.searchsorted(keys, key_nl).reshape(len(nested.JACOBIAN_BLOCKS), -1)
        self._nl_pos = nl_pos
        self._Qi = np.ascontiguousarray(np.vstack([qrow, np.searchsorted(keys, key_q)]),
                                        dtype=np.int64).reshape(2, -1)
        cvt.place(keys)
        self._jac_indices = (keys % n).astype(np.int64)
        self._jac_indptr = np.searchsorted(keys // n, np.arange(n + 1)).astype(np.int64)
        self._pack()

    def _rx_base(self, li: np.ndarray, lj: np.ndarray) -> np.ndarray:
        """Per Laplacian entry (receiver ``li``, sender ``lj``): the column of its directed link's
        first copy when the link is sampled or delayed now, else -1 (dcmg.components.links)."""
        from ..components.links import directed_index

        net, op = self.net, self.op
        d = directed_index(net.links, net.n_dg, lj, li)
        ideal = (op.link_period == 0) & (op.link_delay == 0)
        use = (d >= 0) & ~ideal[np.maximum(d, 0) // 2]
        return np.where(use, self.layout.offsets["rx"] + d * len(self.layout.channels), -1)

    # --- averaged converters ---------------------------------------------------------------
    def converter_steady(self, y: np.ndarray) -> np.ndarray:
        """``y`` with the averaged converters' states at their steady state for its DG currents
        and set-points (:meth:`dcmg.components.converter.Converter.steady`; disconnected DGs' untouched)."""
        y = np.array(y, float, copy=True)
        lay, conv = self.layout, self.net.converter
        cv = conv.idx
        if not cv.size:
            return y
        st = conv.steady(y[lay.I_G][cv], self.u(y)[cv])
        on = self.op.dg_on[cv]
        for b in CONVERTER_BLOCKS:
            s = lay.slice(b)
            y[s] = np.where(on, st[b], y[s])
        return y

    def output_voltage(self, y: np.ndarray) -> np.ndarray:
        """Each DG's converter output voltage (any leading axes): ``u`` for a zero-order DG, the
        filter capacitor's ``v_C`` for an averaged converter."""
        out = self.u(y)
        cv = self.net.converter.idx
        if cv.size:
            out = np.array(out, copy=True)
            y = np.asarray(y, float)
            out[..., cv] = converter.output_voltage(
                {b: y[..., self.layout.slice(b)] for b in CONVERTER_BLOCKS})
        return out

    def duty(self, y: np.ndarray) -> np.ndarray:
        """Duty cycles of the averaged converters (any leading axes; columns in DG order of
        ``net.converter.idx``)."""
        y = np.asarray(y, float)
        conv = self.net.converter
        cv = conv.idx
        if not cv.size:
            return np.zeros(y.shape[:-1] + (0,))
        lay = self.layout
        blocks = {b: y[..., lay.slice(b)] for b in CONVERTER_BLOCKS}
        return converter.duty_cycle(conv, blocks, y[..., lay.I_G][..., cv], self.u(y)[..., cv])

    # --- held states ---------------------------------------------------------------------------
    @cached_property
    def held(self) -> np.ndarray:
        """Boolean mask of the states whose derivative is identically zero in this window."""
        lay, op = self.layout, self.op
        h = np.zeros(lay.n, bool)
        h[lay.I_G] = ~op.dg_on
        h[lay.I_E] = ~op.line_on
        h[lay.V_N] = ~op.bus_on
        for b in lay.states:
            h[lay.slice(b)] = ~self.active | ~uses_state(self.ctrl, b)
        if lay.n_cv:                    # a disconnected DG's converter is off
            off = ~op.dg_on[self.net.converter.idx]
            for b in CONVERTER_BLOCKS:
                h[lay.slice(b)] = off
        if lay.n_rx:                    # receiver copies change only when a packet arrives
            h[lay.slice("rx")] = True
        return h

    # --- outputs -------------------------------------------------------------------------------
    @cached_property
    def _U_matrix(self) -> sp.csr_matrix:
        lay = self.layout
        if not self._U:
            return sp.csr_matrix((lay.n_dg, lay.n))
        r = np.concatenate([t[0] for t in self._U])
        col = np.concatenate([t[1] for t in self._U])
        v = np.concatenate([np.broadcast_to(t[2], t[0].shape) for t in self._U])
        return sp.csr_matrix((v, (r, col)), shape=(lay.n_dg, lay.n))

    def u(self, y: np.ndarray) -> np.ndarray:
        """DG output voltage set-points ``u`` (any leading axes): each DG's controller's."""
        y = np.asarray(y, float)
        lay = self.layout
        IG = y[..., lay.I_G]
        out = (self._U_matrix @ y.reshape(-1, y.shape[-1]).T).T.reshape(IG.shape) + self._u0
        if self.op.control_on and self.ctrl.nested_family.any():
            nl = nested.set_point(self.ctrl, lay.state(y, "v"), lay.state(y, "lambda"), IG,
                                  self.Lam)
            out = np.where(self.ctrl.nested_family, nl, out)
        return out

    def integration_error(self, y: np.ndarray) -> np.ndarray:
        """``Lambda I_G - sigma(lambda)`` per DG (NaN outside the nested family)."""
        from ..controllers import integration_error

        lay = self.layout
        return integration_error(self.ctrl, np.asarray(y)[..., lay.I_G], self.net.I_rated,
                                 lay.state(y, "lambda"))

    # --- right-hand side -----------------------------------------------------------------------
    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Time derivative ``dy/dt`` (``t`` unused: the model is autonomous within a window)."""
        return K.rhs(np.asarray(y, float), self.rhs_args)

    # --- Jacobian ------------------------------------------------------------------------------
    def jac(self, t: float, y: np.ndarray) -> sp.csc_matrix:
        """Analytic Jacobian ``d(rhs)/dy`` as a CSC matrix with a fixed sparsity pattern."""
        data = K.jac_data(np.asarray(y, float), self.jac_args)
        n = self.layout.n
        return sp.csc_matrix((data, self._jac_indices, self._jac_indptr), shape=(n, n))

    def _pack(self) -> None:
        """Flat arrays for :mod:`dcmg.model.kernels`: :attr:`rhs_args` ``(Arow, Aind, Adat, c, P, S, off,
        Qi, Qf, Ci, Cf, Dptr, Di, Dc)`` and :attr:`jac_args` ``(J0, nlpos, P, S, off, Qi, Qf, Ci,
        Cf, Dptr, Di, Dc)``, the kernels' argument tuples after the state."""
        lay = self.layout
        P, S = kernel_parameters(self.ctrl, self.active, self.Lam, self._uI,
                                 bool(self.op.control_on))
        o = lay.offsets
        off = nested.kernel_offsets(o, lay.n_dg)
        A = self.A
        cvx = self._cvt.packed
        self._jac_indices = self._jac_indices.astype(np.int64)
        self._jac_indptr = self._jac_indptr.astype(np.int64)
        #: the arguments of :func:`dcmg.model.kernels.rhs` and :func:`dcmg.model.kernels.jac_data` after ``y``
        #: (what the integrator passes on without reading them)
        self.rhs_args = (np.repeat(np.arange(lay.n, dtype=np.int64), np.diff(A.indptr)),
                         A.indices.astype(np.int64), A.data.astype(float), self.c.astype(float),
                         P, S, off, self._Qi, self._Qf, *cvx)
        self.jac_args = (self._jac_data0, self._nl_pos, P, S, off, self._Qi, self._Qf, *cvx)

    @property
    def jac_indices(self) -> np.ndarray:
        """Row indices of the Jacobian's compressed-column pattern (int64)."""
        return self._jac_indices

    @property
    def jac_indptr(self) -> np.ndarray:
        """Column pointers of the Jacobian's compressed-column pattern."""
        return self._jac_indptr

    @property
    def has_constant_power(self) -> bool:
        """Whether a connected load has a constant-power part (nonlinear terms in the kernels)."""
        return self._Qi.shape[1] > 0

    @property
    def inv_L_dg(self) -> np.ndarray:
        """1 / L_G of each DG's filter, zero for a DG that is out [1/H]."""
        return self._iLG

    @property
    def jac_sparsity(self) -> sp.csc_matrix:
        """Structural sparsity pattern of the Jacobian (ones)."""
        n = self.layout.n
        return sp.csc_matrix(
            (np.ones_like(self._jac_data0), self._jac_indices, self._jac_indptr), shape=(n, n)
        )
