"""The figures' common style: the backend (Agg when no display is configured), unit colours and
their key, time ticks, and the marking of negligible values."""

from __future__ import annotations

import os

import matplotlib

if not os.environ.get("DISPLAY") and not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["DG_COLORS", "LEGEND_MAX", "PAIR_COLORS", "UNIT_CMAP", "mark_negligible", "plt",
           "show_time_ticks", "unit_colors", "unit_key"]

#: panels with more units (DGs, buses) than this colour them by number along :data:`UNIT_CMAP`
#: with a colour bar as the key, instead of the default colour cycle and a legend of names (which
#: would cover the data and repeat colours)
LEGEND_MAX = 8
UNIT_CMAP = "viridis"


def unit_colors(n: int) -> list:
    """``n`` distinct colours for ``n`` units: the default cycle while ``n <= LEGEND_MAX``, else
    :data:`UNIT_CMAP` sampled at ``n`` evenly spaced points."""
    if n <= LEGEND_MAX:
        return [f"C{i}" for i in range(n)]
    cmap = plt.get_cmap(UNIT_CMAP)
    return [cmap(k / max(n - 1, 1)) for k in range(n)]


def unit_key(fig, axes, names, noun: str):
    """The colour key of a panel (or panels) of many units: a discrete colour bar ``noun``
    number 1..n beside ``axes`` (None, and nothing drawn, while ``len(names) <= LEGEND_MAX``: a
    legend names them)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.ticker import MaxNLocator

    n = len(names)
    if n <= LEGEND_MAX:
        return None
    sm = ScalarMappable(BoundaryNorm(np.arange(0.5, n + 1.0), n),
                        ListedColormap(unit_colors(n)))
    cb = fig.colorbar(sm, ax=axes, pad=0.01,
                      label=f"{noun} number, 1 = {names[0]} ... {n} = {names[-1]}")
    ticks = MaxNLocator(nbins=10, integer=True, min_n_ticks=2).tick_values(1, n)
    cb.set_ticks([int(t) for t in ticks if 1 <= t <= n])
    cb.minorticks_off()
    return cb


def show_time_ticks(axes) -> None:
    """Tick labels on the time axis of every panel (a shared x axis hides them above the bottom
    row, and on a panel with no panel below it they would be nowhere)."""
    for ax in np.ravel(axes):
        if ax.axison:
            ax.tick_params(axis="x", labelbottom=True)



DG_COLORS = ["C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7"]
PAIR_COLORS = ["#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#9467bd"]


def mark_negligible(ax, values, rel: float = 1e-4, axis: str = "y") -> bool:
    """When the finite ``values`` drawn on ``axis`` vary by at most ``rel`` of their magnitude,
    say so: plain tick labels (no offset such as ``+9.284e-2`` over a few ticks of nothing), the
    limits widened to +-5 % around the values, and a note in the panel with the range. Returns
    whether the panel was marked."""
    v = np.asarray(values, float).ravel()
    v = v[np.isfinite(v)]
    if v.size < 2:
        return False
    lo, hi = float(v.min()), float(v.max())
    scale = max(abs(lo), abs(hi))
    if hi - lo > rel * scale:
        return False
    if scale == 0:
        note = "constant: 0"
    else:
        mid = 0.5 * (lo + hi)
        lim = (mid - 0.05 * scale, mid + 0.05 * scale)
        if (ax.get_yscale() if axis == "y" else ax.get_xscale()) == "log":
            lim = (mid / 1.05, mid * 1.05)
        (ax.set_ylim if axis == "y" else ax.set_xlim)(*lim)
        note = (f"constant: {lo:.6g}" if hi == lo else
                f"varies by only {(hi - lo) / scale:.1e} relative ({lo:.6g} to {hi:.6g}): "
                "negligible")
    if (ax.get_yscale() if axis == "y" else ax.get_xscale()) == "linear":
        ax.ticklabel_format(axis=axis, useOffset=False, style="plain")
    ax.text(0.02, 0.04, note, transform=ax.transAxes, fontsize=7.5, ha="left", va="bottom",
            bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.6", "alpha": 0.9},
            gid="negligible-variation")
    return True
