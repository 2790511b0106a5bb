"""Droop with distributed secondary control: average-voltage regulation and proportional current
sharing, after Nasirian, Moayedi, Davoudi and Lewis, "Distributed cooperative control of DC
microgrids", IEEE Trans. Power Electronics 30(4), 2015.

Each DG keeps its droop and adds two corrections computed from its neighbours' data (the links of
the communication graph between the DGs on this controller, weights a_ij)::

    v_hat_i = V_i + eta_i,           tau_o deta_i/dt = sum_j a_ij (v_hat_j - v_hat_i)
    z_i     = sum_j a_ij (I_j / I_rated,j - I_i / I_rated,i)
    u_i     = V_ref + kp_v (V_ref - v_hat_i) + ki_v xi_v,i + kp_i z_i + ki_i xi_i,i - m_d I_i / I_rated,i
    dxi_v,i/dt = V_ref - v_hat_i,    dxi_i,i/dt = z_i

``V_i`` is the DG's measured output voltage, here the voltage of its bus. ``v_hat`` is a dynamic-
consensus estimate of the average DG voltage (``sum_i tau_o,i eta_i`` is conserved, zero from a
start at rest, so at steady state every ``v_hat_i`` equals the average of the ``V_i`` weighted by
``tau_o``); the voltage regulator (PI) drives that estimate to ``V_ref`` and the current regulator
(PI) drives the neighbours' differences of p.u. currents to zero. At steady state: the (tau_o-
weighted) average DG voltage equals ``V_ref`` and the currents are shared in proportion to the
ratings; the individual voltages are not bounded (the paper's argument against this scheme).

States: ``eta`` [V], ``xi_v`` [V s], ``xi_i`` [p.u. s]. All terms are
linear, so the whole controller is constant entries of the model's Jacobian.
"""

from __future__ import annotations

import numpy as np

from .base import Assembly, ControllerType, Part, State
from .droop import M_D, V_REF
from .params import Param

TAU_O = Param("tau_o", r"\tau_o", "s", 0.02, 1e-9, 1e7, True,
              "time constant of the average-voltage observer")
KP_V = Param("kp_v", r"k_{PV}", "", 0.0, 0.0, 1e9, True,
             "proportional gain of the voltage regulator (V per V of average-voltage error)")
KI_V = Param("ki_v", r"k_{IV}", "1/s", 2.0, 0.0, 1e9, True,
             "integral gain of the voltage regulator (V/s per V of average-voltage error)",
             lo_open=True)
KP_I = Param("kp_i", r"k_{PI}", "V", 0.0, 0.0, 1e9, True,
             "proportional gain of the current regulator (V per p.u. of sharing error)",
             symbolic=True)
KI_I = Param("ki_i", r"k_{II}", "V/s", "2 D", 0.0, 1e9, True,
             "integral gain of the current regulator (V/s per p.u. of sharing error)",
             symbolic=True, lo_open=True)


class Secondary(ControllerType):
    name = "secondary"
    title = "droop with distributed secondary control (average voltage, proportional sharing)"
    source = ("Nasirian, Moayedi, Davoudi, Lewis, 'Distributed cooperative control of DC "
              "microgrids', IEEE Trans. Power Electron. 30(4):2288-2303, 2015")
    params = (V_REF, M_D, TAU_O, KP_V, KI_V, KP_I, KI_I)
    states = (State("eta", "V", "the average-voltage observer's correction", scale="D", box="v"),
              State("xi_v", "V s", "the voltage regulator's integral", box="lambda"),
              State("xi_i", "p.u. s", "the current regulator's integral", box="zeta"))
    communicates = True
    certificate = ("the paper's certificate is for its nested controller: the secondary control "
                   "has no sigma saturation and no time-scale separation of its nested loops")

    def assemble(self, asm: Assembly) -> Part:
        c, idx, o, net = asm.ctrl, asm.idx, asm.offsets, asm.net
        oI, oV, o1, o2, o3 = o["I_G"], o["V_N"], o["eta"], o["xi_v"], o["xi_i"]
        on = asm.active[idx].astype(float)
        n = asm.active.size
        act = asm.active.astype(float)
        gb = net.dg_bus
        li, lj, lw = asm.lap_i, asm.lap_j, asm.lap_w
        ito = np.zeros(n)
        ito[idx] = on / c.tau_o[idx]
        kp_v, ki_v, kp_i, ki_i = c.kp_v, c.ki_v, c.kp_i, c.ki_i
        m = act[idx]
        part = Part()
        part.A = [
            (o1 + li, asm.recv("V_bus", oV + gb[lj]), -ito[li] * lw),  # tau_o deta = -Lap v_hat
            (o1 + li, asm.recv("eta", o1 + lj), -ito[li] * lw),        #   (V and eta parts)
            (o2 + idx, oV + gb[idx], -on),              # dxi_v = V_ref - V - eta
            (o2 + idx, o1 + idx, -on),
            (o3 + li, asm.recv("I_G", oI + lj), -act[li] * lw * asm.Lam[lj]),  # dxi_i = z
        ]
        part.c = [(o2 + idx, on * c.V_ref[idx])]
        kp_vi, kp_ii = kp_v[idx] * m, kp_i * act
        part.U = [
            (idx, oV + gb[idx], -kp_vi),                # kp_v (V_ref - v_hat)
            (idx, o1 + idx, -kp_vi),
            (idx, o2 + idx, ki_v[idx] * m),             # ki_v xi_v
            (li, asm.recv("I_G", oI + lj), -kp_ii[li] * lw * asm.Lam[lj]),  # kp_i z
            (idx, o3 + idx, ki_i[idx] * m),             # ki_i xi_i
            (idx, oI + idx, -m * c.m_d[idx] * asm.Lam[idx]),  # droop
        ]
        part.u0 = [(idx, m * c.V_ref[idx] * (1.0 + kp_v[idx]) + (1 - m) * c.V_star)]
        return part

    def check(self, values, idx, band, dgs):
        if np.ptp(values["V_ref"][idx]) > 1e-9 * band.V_n:
            return (f"controller.V_ref = {values['V_ref'][idx].tolist()!r}: the DGs on the "
                    "secondary control share one average-voltage set-point (with different "
                    "V_ref their voltage integrators drift apart for ever)")
        return None

    def row_scale(self, ctrl, idx, net):
        Vn = net.V_n
        rows = np.vstack([ctrl.tau_o[idx] / Vn, np.full(idx.size, 1.0 / Vn), np.ones(idx.size)])
        cols = np.vstack([np.full(idx.size, Vn), Vn / ctrl.ki_v[idx], Vn / ctrl.ki_i[idx]])
        return rows, cols

    def time_constant(self, ctrl, idx):
        # the regulators' integral gains act through the droop slope: about m_d / ki_i per p.u.
        return np.maximum.reduce([ctrl.tau_o[idx], 1.0 / ctrl.ki_v[idx],
                                  np.maximum(ctrl.m_d[idx], ctrl.D) / ctrl.ki_i[idx]])

    def invariants(self, asm: Assembly):
        """``Q_k = tau_o,k eta_k - (Lap xi_v)_k`` for every connected DG k (d/dt Q_k = -(Lap V_ref)_k
        = 0: the observer's state is a function of the voltage integrators) and ``sum_k xi_i,k``.
        They replace the eta rows (implied by the xi_v rows at rest) and one xi_i row."""
        c = asm.ctrl
        on = asm.idx[asm.active[asm.idx]]
        if on.size == 0:
            return []
        o1, o2, o3 = (asm.offsets[s] for s in ("eta", "xi_v", "xi_i"))
        li, lj, lw = asm.lap_i, asm.lap_j, asm.lap_w
        out = []
        for k in on:
            sel = li == k
            cols = np.concatenate([[o1 + k], o2 + lj[sel]])
            w = np.concatenate([[c.tau_o[k]], -lw[sel]])
            out.append((int(o1 + k), cols, w))
        out.append((int(o3 + on[0]), o3 + on, np.ones(on.size)))
        return out
