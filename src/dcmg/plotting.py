"""All matplotlib drawing (imported lazily by the result objects; uses the Agg backend when no
display is configured)."""

from __future__ import annotations

import os

import matplotlib

if not os.environ.get("DISPLAY") and not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: panels of the paper's simulation figure: key -> (title, y label)
PANELS = {
    "dg_voltages": ("DG voltages u", "u [V]"),
    "dg_currents": ("DG currents", "I_G [A]"),
    "integration_errors": ("Integration errors", r"$\Lambda I_G - \sigma(\lambda)$ [p.u.]"),
}


def _panel(ax, traj, key):
    net, c = traj.case.network, traj.case.controller
    data = {"dg_voltages": traj.u, "dg_currents": traj.I_G,
            "integration_errors": traj.integration_error}[key]
    on = traj.dg_on
    for i, name in enumerate(net.dgs):
        yv = np.where(on[:, i], data[:, i], np.nan)
        ax.plot(traj.t, yv, lw=1.0, label=name)
    if key == "dg_voltages":
        for lim in (c.V_min, c.V_max):
            ax.axhline(lim, color="k", ls="--", lw=0.7)
    for w in traj.windows[1:]:
        ax.axvline(w.start, color="0.85", lw=0.6, zorder=0)
    title, ylabel = PANELS[key]
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=min(4, net.n_dg), loc="best")


def plot_trajectory(traj, which: str = "all"):
    """One panel (``which`` in :data:`PANELS`) or all three side by side."""
    keys = list(PANELS) if which == "all" else [which]
    if which != "all" and which not in PANELS:
        raise ValueError(f"unknown panel {which!r} (known: all, {', '.join(PANELS)})")
    fig, axes = plt.subplots(1, len(keys), figsize=(5.2 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys, strict=True):
        _panel(ax, traj, key)
    fig.suptitle(traj.case.label, fontsize=10)
    fig.tight_layout()
    return fig


def plot_equilibrium(eq):
    net = eq.case.network
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    x = np.arange(net.n_dg)
    a1.bar(x, eq.block("I_G") / net.I_rated)
    a1.set_xticks(x, net.dgs)
    a1.set_ylabel("I_G / I_rated [p.u.]")
    a2.bar(x, eq.u)
    a2.set_xticks(x, net.dgs)
    a2.set_ylabel("u [V]")
    c = eq.case.controller
    a2.set_ylim(c.V_min - 0.2 * c.D, c.V_max + 0.2 * c.D)
    for lim in (c.V_min, c.V_max):
        a2.axhline(lim, color="k", ls="--", lw=0.7)
    fig.suptitle(f"Equilibrium: {eq.case.label}", fontsize=10)
    fig.tight_layout()
    return fig
