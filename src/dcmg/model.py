"""Closed-loop model (docs/model.md, Equations): state layout, right-hand side and analytic sparse Jacobian.

States, in this order: ``I_G`` (DG currents), ``I_E`` (line currents), ``V_N`` (bus voltages), then
three controller-state slots per DG (the blocks ``v``, ``lambda``, ``zeta``, named after the paper's
controller; each controller names the slots it uses, :mod:`dcmg.controllers`). ``I_P`` is the
current of the loads' constant-power parts (:mod:`dcmg.loads`)::

    L_G dI_G/dt = u - beta_G V_N - R_G I_G             u: the DG's controller
    L_E dI_E/dt = -beta_E V_N - R_E I_E
    C   dV_N/dt = beta_E^T I_E + beta_G^T I_G - G V_N - I_cte - I_P(V_N)    (ZIP loads)
    controller states: the DG's controller (the paper's, for example:
    tau   dv/dt = -rho(v) v + K_v (sigma(lambda) - Lambda I_G) - B_v v
    tau_p dlambda/dt = Lambda I_G - sigma(lambda) - Lap zeta - k Lap lambda - B_lambda (lambda - lambda*)
    tau_d dzeta/dt   = Lap lambda - B_zeta zeta)

The model composes the network with one controller per DG: each controller writes its constant terms
(its state rows and the linear part of its set-points, :meth:`ControllerType.assemble`) and the
DGs of the nested family add their DG-local nonlinearities in the compiled kernels. The right-hand
side is ``A y + c + N(y)``: ``A`` a constant sparse matrix (the whole network and every linear
controller term), ``N`` the nonlinearities of the nested-family DGs and of the constant-power
loads. The Jacobian is ``A + dN/dy``, where ``dN/dy`` has six diagonal blocks over those DGs and
the bus-voltage diagonal of the constant-power loads; it is assembled into a fixed CSC pattern,
so one Jacobian costs a few vector operations whatever the grid size.

States of units that are out (a disconnected DG's current and controller, an open line's current, an
isolated bus's voltage), the controller states before activation and the slots a controller does
not use are *held*: their derivative and their Jacobian rows are zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from . import control as ctl
from . import kernels as K
from .controllers import CONTROLLERS, Assembly, Controller
from .loads import W_P
from .network import Network
from .operating import Operating

BLOCKS = ("I_G", "I_E", "V_N", "v", "lambda", "zeta")


@dataclass(frozen=True)
class Layout:
    """Named slices of the state vector."""

    n_dg: int
    n_line: int
    n_bus: int

    @property
    def sizes(self) -> tuple[int, ...]:
        i, j, k = self.n_dg, self.n_line, self.n_bus
        return (i, j, k, i, i, i)

    @property
    def n(self) -> int:
        return sum(self.sizes)

    @cached_property
    def offsets(self) -> dict[str, int]:
        off = np.concatenate([[0], np.cumsum(self.sizes)])
        return {b: int(o) for b, o in zip(BLOCKS, off[:-1], strict=True)}

    def slice(self, block: str) -> slice:
        o = self.offsets[block]
        return slice(o, o + self.sizes[BLOCKS.index(block)])

    @property
    def I_G(self) -> slice:
        return self.slice("I_G")

    @property
    def I_E(self) -> slice:
        return self.slice("I_E")

    @property
    def V_N(self) -> slice:
        return self.slice("V_N")

    @property
    def v(self) -> slice:
        return self.slice("v")

    @property
    def lam(self) -> slice:
        return self.slice("lambda")

    @property
    def zeta(self) -> slice:
        return self.slice("zeta")

    def split(self, y: np.ndarray):
        """Views ``(I_G, I_E, V_N, v, lambda, zeta)`` of ``y`` (last axis)."""
        return tuple(y[..., self.slice(b)] for b in BLOCKS)

    def names(self, net: Network, ctrl: Controller | None = None) -> list[str]:
        """State names ``block[unit]``; with ``ctrl`` the controller slots carry the names their
        DG's controller gives them (``eta[DG1]`` for the secondary control, ``x1[DG2]`` for an
        unused slot)."""
        out = [f"{b}[{u}]" for b, units in (("I_G", net.dgs), ("I_E", net.lines),
                                             ("V_N", net.buses)) for u in units]
        for q, b in enumerate(BLOCKS[3:]):
            for i, d in enumerate(net.dgs):
                out.append(f"{slot_name(ctrl, i, q) if ctrl is not None else b}[{d}]")
        return out


def slot_name(ctrl: Controller, i: int, q: int) -> str:
    """Name of controller slot ``q`` (0, 1, 2) of DG ``i``: its controller's, or ``x<q+1>``."""
    slots = CONTROLLERS[ctrl.types[i]].slots
    return slots[q] if q < len(slots) else f"x{q + 1}"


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

    def __init__(self, net: Network, ctrl: Controller, op: Operating):
        self.net, self.ctrl, self.op = net, ctrl, op
        self.layout = lay = Layout(net.n_dg, net.n_line, net.n_bus)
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
                asm = Assembly(net, ctrl, op, o, idx, active, self.Lam)
                if ct.communicates:       # the links between two of its own DGs
                    mine = np.zeros(net.n_dg, bool)
                    mine[idx] = True
                    own = op.link_on.copy()
                    if net.n_link:
                        own &= mine[net.links[:, 0]] & mine[net.links[:, 1]]
                    asm.lap_i, asm.lap_j, asm.lap_w = net.laplacian_triplets(own)
                part = ct.assemble(asm)
                T += part.A
                U += part.U
                for r, v in part.c:
                    np.add.at(c, r, v)
                for r, v in part.u0:
                    np.add.at(u0, r, v)
                self.invariants += ct.invariants(asm)
        for r, col, v in U:                                         # L_G dI_G: +u (linear part)
            T.append((oI + r, col, self._iLG[r] * v))
        c[lay.I_G] += self._iLG * u0
        self._U = U
        self._u0 = u0
        rows = np.concatenate([t[0] for t in T])
        cols = np.concatenate([t[1] for t in T])
        vals = np.concatenate([np.broadcast_to(t[2], t[0].shape) for t in T])
        A = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
        A.eliminate_zeros()
        A.sort_indices()
        self.A = A
        self.c = c
        # nonlinear DG-diagonal Jacobian blocks of the nested family:
        # (I_G,v) (I_G,I_G) (I_G,lam) (v,v) (v,lam) (lam,lam)
        fam = np.flatnonzero(ctrl.nested_family)
        ov, ol = o["v"], o["lambda"]
        nl_r = np.concatenate([oI + fam, oI + fam, oI + fam, ov + fam, ov + fam, ol + fam])
        nl_c = np.concatenate([ov + fam, oI + fam, ol + fam, ov + fam, ol + fam, ol + fam])
        # constant-power loads: -I_P(V_N) / C on their bus rows (diagonal Jacobian entries)
        q = np.flatnonzero((op.P_on != 0) & bus_on[net.load_bus])
        qrow = oV + net.load_bus[q]
        Acoo = A.tocoo()
        key_A = Acoo.col.astype(np.int64) * n + Acoo.row
        key_nl = nl_c.astype(np.int64) * n + nl_r
        key_q = qrow.astype(np.int64) * (n + 1)
        keys = np.union1d(np.union1d(key_A, key_nl), key_q)          # sorted = CSC order
        self._jac_data0 = np.zeros(keys.size)
        self._jac_data0[np.searchsorted(keys, key_A)] = Acoo.data
        nl_pos = np.zeros((6, lay.n_dg), np.int64)
        nl_pos[:, fam] = np.searchsorted(keys, key_nl).reshape(6, -1)
        self._nl_pos = nl_pos
        V_P = net.V_P_load[q]
        self._Qi = np.ascontiguousarray(np.vstack([qrow, np.searchsorted(keys, key_q)]),
                                        dtype=np.int64).reshape(2, -1)
        self._Qf = np.ascontiguousarray(np.vstack([iC[net.load_bus[q]] * op.P_on[q], V_P,
                                                   W_P * V_P]), dtype=float).reshape(3, -1)
        self._jac_indices = (keys % n).astype(np.int64)
        self._jac_indptr = np.searchsorted(keys // n, np.arange(n + 1)).astype(np.int64)
        self._pack()

    # --- held states ---------------------------------------------------------------------------
    @cached_property
    def held(self) -> np.ndarray:
        """Boolean mask of the states whose derivative is identically zero in this window."""
        lay, op = self.layout, self.op
        h = np.zeros(lay.n, bool)
        h[lay.I_G] = ~op.dg_on
        h[lay.I_E] = ~op.line_on
        h[lay.V_N] = ~op.bus_on
        used = np.array([len(CONTROLLERS[t].slots) for t in self.ctrl.types])
        for q, s in enumerate((lay.v, lay.lam, lay.zeta)):
            h[s] = ~self.active | (used <= q)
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
        IG, _, _, v, lam, _ = self.layout.split(y)
        out = (self._U_matrix @ y.reshape(-1, y.shape[-1]).T).T.reshape(IG.shape) + self._u0
        if self.op.control_on:
            c, fam = self.ctrl, self.ctrl.nested_family
            nl = ctl.omega1(v, c.V_star, c.D1) - ctl.omega2(lam, IG, self.Lam, c.D2, c.k_p)
            out = np.where(fam, nl, out)
        return out

    def integration_error(self, y: np.ndarray) -> np.ndarray:
        """``Lambda I_G - sigma(lambda)`` per DG (NaN outside the nested family)."""
        from .controllers import integration_error

        IG, _, _, _, lam, _ = self.layout.split(y)
        return integration_error(self.ctrl, IG, self.net.I_rated, lam)

    # --- right-hand side -----------------------------------------------------------------------
    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Time derivative ``dy/dt`` (``t`` unused: the model is autonomous within a window)."""
        return K.rhs(np.asarray(y, float), *self.rhs_args)

    # --- Jacobian ------------------------------------------------------------------------------
    def jac(self, t: float, y: np.ndarray) -> sp.csc_matrix:
        """Analytic Jacobian ``d(rhs)/dy`` as a CSC matrix with a fixed sparsity pattern."""
        a = self.kernel_args
        data = K.jac_data(np.asarray(y, float), *self.jac_args)
        n = self.layout.n
        return sp.csc_matrix((data, a[10], a[11]), shape=(n, n))

    def _pack(self) -> None:
        """Flat arrays for :mod:`dcmg.kernels`: ``(Aptr, Aind, Adat, c, P, S, off, Qi, Qf, J0, Jind,
        Jptr, nlpos)``; :attr:`rhs_args` and :attr:`jac_args` are the kernels' argument lists."""
        c, lay = self.ctrl, self.layout
        fam = c.nested_family
        on = self.active & fam
        rows = {"iLG": self._iLG, "itau": on / c.tau, "itaup": on / c.tau_p, "Lam": self.Lam,
                "D1": c.D1, "D2": c.D2, "k_p": c.k_p, "K_I": c.K_I, "D_I": c.D_I, "K_v": c.K_v,
                "alpha": c.alpha, "fam": fam.astype(float), "sat": c.saturates.astype(float)}
        P = np.ascontiguousarray(np.vstack([np.broadcast_to(rows[r], (lay.n_dg,))
                                            for r in K.P_ROWS]), dtype=float)
        has2 = float(np.any((c.D2 * c.k_p != 0) & fam))
        S = np.array([c.V_star, c.b, c.v_pos, c.v_neg, float(self.op.control_on), has2])
        off = np.array([lay.I_G.start, lay.v.start, lay.lam.start, lay.n_dg], dtype=np.int64)
        A = self.A
        self.kernel_args = (
            A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data.astype(float),
            self.c.astype(float), P, S, off, self._Qi, self._Qf,
            self._jac_data0, self._jac_indices.astype(np.int64),
            self._jac_indptr.astype(np.int64), self._nl_pos,
        )
        a = self.kernel_args
        self.rhs_args = a[:9]
        self.jac_args = (a[9], a[12], P, S, off, self._Qi, self._Qf)

    @property
    def jac_sparsity(self) -> sp.csc_matrix:
        """Structural sparsity pattern of the Jacobian (ones)."""
        n = self.layout.n
        return sp.csc_matrix(
            (np.ones_like(self._jac_data0), self._jac_indices, self._jac_indptr), shape=(n, n)
        )
