"""Static load characteristics: the constant-power part of a ZIP load (docs/model.md, Loads).

A load draws ``I(V) = G V + I_cte + I_P(V)`` from its bus. The constant-power part draws ``P / V``
in the normal voltage range and turns into a constant conductance ``P / V_P^2`` below the threshold
``V_P``, as power-system simulators do (the "PQ break point" of PSS/E-style load models), so that a
deep voltage dip or a start from zero voltage has a well-defined current. The transition is smooth
(C-infinity): with the smooth maximum ``m(V) = V_P + w softplus((V - V_P) / w)`` of ``V`` and
``V_P``,

    I_P(V) = P V / m(V)^2,      w = W_P V_P,

which is ``P / V`` to within a relative ``2 (w / V) exp(-(V - V_P) / w)`` above the threshold
(below 1e-7 from ``0.9 V_n`` up with the defaults ``V_P = 0.7 V_n``, ``W_P = 0.02``) and
``P V / V_P^2`` well below it.
Its incremental conductance ``dI_P/dV`` is ``-P / V^2`` in the normal range: the negative
resistance that destabilizes DC grids.

The functions take numbers or arrays and compile inside the kernels (``register_jitable``), like
:mod:`dcmg.controllers.nested_functions`.

In the closed-loop model (:mod:`dcmg.model`) the linear parts ``G V + I_cte`` are entries of the
network's constant matrix; this module declares the nonlinear part: :func:`terms` packs the loads
whose constant-power part is on (their bus-voltage rows and constants), :func:`add_current` adds
``-I_P(V) / C`` to the right-hand side and :func:`add_conductance` its derivative to the
Jacobian's bus-voltage diagonal, inside the compiled kernels.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from .. import numba_cache  # noqa: F401  (numba's cache directory is set before anything is compiled)

#: default threshold of the constant-power part, as a fraction of the nominal voltage
V_P_DEFAULT = 0.7
#: width of the smooth transition, as a fraction of the threshold
W_P = 0.02


@register_jitable
def _smooth_max(V, V_P, w):
    x = (V - V_P) / w
    return V_P + w * (np.maximum(x, 0.0) + np.log1p(np.exp(-np.abs(x))))


@register_jitable
def cpl_current(V, P, V_P, w):
    """Current [A] of constant power ``P`` [W] at bus voltage ``V`` [V] (threshold ``V_P``, width
    ``w``, both [V])."""
    m = _smooth_max(V, V_P, w)
    return P * V / (m * m)


@register_jitable
def d_cpl_current(V, P, V_P, w):
    """``d cpl_current / dV`` [S]."""
    m = _smooth_max(V, V_P, w)
    s = 0.5 * (1.0 + np.tanh(0.5 * (V - V_P) / w))       # dm/dV, the logistic function
    return P * (1.0 / (m * m) - 2.0 * V * s / (m * m * m))


def terms(load_bus: np.ndarray, P_on: np.ndarray, V_P: np.ndarray, bus_on: np.ndarray,
          inv_C: np.ndarray, offset: int) -> tuple[np.ndarray, np.ndarray]:
    """The constant-power parts' terms in a model: for each load with ``P_on != 0`` on a connected
    bus, the row of its bus-voltage state (``offset`` is the ``V_N`` block's) and the columns of
    ``Qf`` (3 x n_q): ``P / C`` [W/F] of its bus, its threshold ``V_P`` and the
    transition width ``w`` [V]."""
    q = np.flatnonzero((P_on != 0) & bus_on[load_bus])
    rows = (offset + load_bus[q]).astype(np.int64)
    Vq = V_P[q]
    Qf = np.ascontiguousarray(np.vstack([inv_C[load_bus[q]] * P_on[q], Vq, W_P * Vq]),
                              dtype=float).reshape(3, -1)
    return rows, Qf


@register_jitable(inline="always")
def add_current(f, y, Qi, Qf):
    """``f[r] -= I_P(y[r]) / C`` for each packed load (``Qi[0]`` its row, ``Qf`` from
    :func:`terms`)."""
    for q in range(Qi.shape[1]):
        r = Qi[0, q]
        f[r] -= cpl_current(y[r], Qf[0, q], Qf[1, q], Qf[2, q])


@register_jitable(inline="always")
def add_conductance(data, y, Qi, Qf):
    """``data[Qi[1]] -= dI_P/dV / C``: the loads' entries on the Jacobian's bus-voltage diagonal
    (``Qi[1]`` their positions in the Jacobian's data)."""
    for q in range(Qi.shape[1]):
        data[Qi[1, q]] -= d_cpl_current(y[Qi[0, q]], Qf[0, q], Qf[1, q], Qf[2, q])


def drawn_power(V, P, V_P):
    """Power [W] the constant-power part ``P`` [W] draws at bus voltage ``V`` [V] (threshold
    ``V_P`` [V]): ``P`` in the constant-power regime ``V >= V_P`` (to within the smooth
    transition's deviation), ``P V^2 / V_P^2`` below it. Plain numpy (not compiled)."""
    V, P, V_P = (np.asarray(x, float) for x in (V, P, V_P))
    return V * cpl_current(V, P, V_P, W_P * V_P)
