"""The past of the states that delayed terms read (the method of steps): accepted steps' times,
values and derivatives, cubic Hermite between them, grown by the compiled loop."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def hist_at(Ht, Hy, Hf, hn, s, col):
    """Value and derivative of history column ``col`` at time ``s`` (:class:`History`)."""
    if hn == 1:
        return Hy[0, col], 0.0
    k = np.searchsorted(Ht[:hn], s, side="right") - 1
    k = min(max(k, 0), hn - 2)
    h = Ht[k + 1] - Ht[k]
    if h <= 0.0:                         # the two points of an event: take the later one
        h = 1.0
        th = 1.0
    else:
        th = min(max((s - Ht[k]) / h, 0.0), 1.0)
    y0, y1, f0, f1 = Hy[k, col], Hy[k + 1, col], Hf[k, col], Hf[k + 1, col]
    t2 = th * th
    t3 = t2 * th
    val = y0 + (3 * t2 - 2 * t3) * (y1 - y0) + h * ((t3 - 2 * t2 + th) * f0 + (t3 - t2) * f1)
    der = (6 * th - 6 * t2) * (y1 - y0) / h + (3 * t2 - 4 * th + 1) * f0 + (3 * t2 - 2 * th) * f1
    if s <= Ht[0]:
        val = Hy[0, col]
    if s < Ht[0]:                        # before the start: the initial value, at rest
        der = 0.0
    return val, der


@nb.njit(cache=True, nogil=True)
def set_copies(z, s, rx, pos, tau, Ht, Hy, Hf, hn):
    for q in range(rx.size):
        z[rx[q]] = hist_at(Ht, Hy, Hf, hn, s - tau[q], pos[q])[0]


@nb.njit(cache=True, nogil=True)
def push(Ht, Hy, Hf, hn, t, y, f, cols):
    """Append ``(t, y[cols], f[cols])`` to the history, doubling its arrays when full."""
    if hn == Ht.size:
        Ht2 = np.empty(2 * Ht.size)
        Hy2 = np.empty((2 * Ht.size, Hy.shape[1]))
        Hf2 = np.empty((2 * Ht.size, Hf.shape[1]))
        Ht2[:hn] = Ht[:hn]
        Hy2[:hn] = Hy[:hn]
        Hf2[:hn] = Hf[:hn]
        Ht, Hy, Hf = Ht2, Hy2, Hf2
    Ht[hn] = t
    for j in range(cols.size):
        Hy[hn, j] = y[cols[j]]
        Hf[hn, j] = f[cols[j]]
    return Ht, Hy, Hf, hn + 1


def no_history():
    return (_Z, _Z, np.zeros(0), np.zeros(0), _Z, np.zeros(1), np.zeros((1, 0)),
            np.zeros((1, 0)), 0)


class History:
    """The past of the states that delayed links carry: the accepted steps' times, values and
    derivatives (cubic Hermite between them, the initial value before the first; an event leaves
    two points at its time, before and after), grown by the compiled loop (amortized doubling)."""

    def __init__(self, cols: np.ndarray, t0: float, y0: np.ndarray, f0: np.ndarray):
        self.cols = np.asarray(cols, np.int64)
        m = self.cols.size
        self.t = np.empty(64)
        self.y = np.empty((64, m))
        self.f = np.empty((64, m))
        self.n = 0
        self.t_start = float(t0)
        #: times where the derivative may jump (the start and the event-window boundaries)
        self.breaks = [float(t0)]
        self.t, self.y, self.f, self.n = push(self.t, self.y, self.f, 0, float(t0),
                                               np.asarray(y0, float), np.asarray(f0, float),
                                               self.cols)


_Z = np.zeros(0, np.int64)
