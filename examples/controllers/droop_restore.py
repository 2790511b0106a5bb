"""A user's own controller as a dcmg plug-in: I-V droop with integral voltage restoration.

Per DG, with ``V_i`` the voltage of its bus and no communication::

    u_i        = V_ref - m_d I_G,i / I_rated,i + xi_i
    dxi_i / dt = k_r (V_ref - V_i)

The integral term restores every DG's bus voltage to ``V_ref`` exactly at steady state, which the
plain droop cannot; the price is the droop's current sharing: with every DG bus pinned at
``V_ref`` the network, not the ratings, decides how the load divides (a known trade-off of
decentralized restoration; ``dcmg compare`` shows both errors).

Use it without editing dcmg::

    dcmg simulate paper4 --plugin examples/controllers/droop_restore.py --set controller.type=droop_restore
    dcmg compare paper4 --plugin examples/controllers/droop_restore.py --controllers nested,droop_restore

or from Python: ``dcmg.load_plugin("examples/controllers/droop_restore.py")``.
"""

import numpy as np

import dcmg
from dcmg.controllers.droop import M_D, V_REF

K_R = dcmg.Param("k_r", "k_r", "1/s", 5.0, 0.0, 1e6, True,
                 "integral gain of the voltage restoration (droop_restore)", lo_open=True)


class DroopRestore(dcmg.ControllerType):
    name = "droop_restore"
    title = "I-V droop with integral restoration of the DG's bus voltage (decentralized)"
    source = "examples/controllers/droop_restore.py (a dcmg plug-in)"
    params = (V_REF, M_D, K_R)
    states = (dcmg.State("xi", "V", "the restoration integral added to the droop's set-point"),)
    communicates = False
    certificate = ("the paper's certificate is for its nested controller: this droop has no "
                   "sigma saturation and no consensus")

    def assemble(self, asm: dcmg.Assembly) -> dcmg.Part:
        c, idx, o = asm.ctrl, asm.idx, asm.offsets
        on = asm.active[idx].astype(float)
        bus = o["V_N"] + asm.net.dg_bus[idx]
        xi = o["xi"] + idx
        part = dcmg.Part()
        part.A = [(xi, bus, -on * c.k_r[idx])]                       # dxi = k_r (V_ref - V)
        part.c = [(xi, on * c.k_r[idx] * c.V_ref[idx])]
        part.U = [(idx, o["I_G"] + idx, -on * c.m_d[idx] * asm.Lam[idx]),   # droop
                  (idx, xi, on)]                                           # + xi
        part.u0 = [(idx, on * c.V_ref[idx] + (1.0 - on) * c.V_star)]
        return part

    def row_scale(self, ctrl, idx, net):
        # the xi row is k_r times a voltage error: divided by k_r V_n it is in p.u.
        return (np.atleast_2d(1.0 / (ctrl.k_r[idx] * net.V_n)),
                np.full((1, idx.size), net.V_n))

    def time_constant(self, ctrl, idx):
        return 1.0 / ctrl.k_r[idx]
