"""Figures of runs: a trajectory's panels, an equilibrium's bars, controllers compared."""

from __future__ import annotations

import numpy as np

from .style import LEGEND_MAX, plt, show_time_ticks, unit_colors, unit_key

#: panels of the paper's simulation figure: key -> (title, y label)
PANELS = {
    "dg_voltages": ("DG voltages u", "u [V]"),
    "dg_currents": ("DG currents", "I_G [A]"),
    "integration_errors": ("Integration errors", r"$\Lambda I_G - \sigma(\lambda)$ [p.u.]"),
    "dg_currents_pu": ("DG currents (share of rating)", r"$I_G / I^{rated}$ [p.u.]"),
    "bus_voltages": ("Bus voltages", "V_N [V]"),
}



def panel_series(traj, key: str) -> tuple[np.ndarray, list, str, dict]:
    """The data of panel ``key`` of :data:`PANELS`: the values (times x units, NaN where the unit
    is disconnected), the units' names, their noun, and the averaged converters' outputs v_C
    (unit index -> values) on the DG-voltage panel."""
    net = traj.case.network
    if key == "bus_voltages":
        bus_on = np.array([w.op.bus_on for w in traj.windows])[traj.window_index]
        return np.where(bus_on, traj.V_N, np.nan), list(net.buses), "bus", {}
    if key not in PANELS:
        raise ValueError(f"unknown panel {key!r} (known: {', '.join(PANELS)})")
    data = {"dg_voltages": traj.u, "dg_currents": traj.I_G,
            "integration_errors": traj.integration_error,
            "dg_currents_pu": traj.I_G / net.I_rated}[key]
    on = traj.dg_on
    cv = net.converter.idx.tolist() if key == "dg_voltages" else []
    vo = traj.output_voltage if cv else None
    return (np.where(on, data, np.nan), list(net.dgs), "DG",
            {i: np.where(on[:, i], vo[:, i], np.nan) for i in cv})


def draw_panel(ax, traj, key, legend: bool = True):
    """One panel of the paper's simulation figure; disconnected units are drawn as gaps. Up to
    :data:`LEGEND_MAX` units are named in a legend; more are coloured by number, with a colour
    bar beside the panel when ``legend`` (else the caller draws one key for several panels,
    :func:`unit_key`)."""
    c = traj.case.controller
    Y, names, noun, conv = panel_series(traj, key)
    many = len(names) > LEGEND_MAX
    first_cv = True
    for i, (name, col) in enumerate(zip(names, unit_colors(len(names)), strict=True)):
        ax.plot(traj.t, Y[:, i], lw=(0.6 if noun == "bus" else 0.8) if many else
                (0.9 if noun == "bus" else 1.0), color=col,
                label=None if many else name + (" u" if conv else ""))
        if i in conv:             # an averaged converter's output beside its set-point
            ax.plot(traj.t, conv[i], lw=0.7, ls=":", color=col,
                    label=(f"{name} v_C" if not many else "v_C (dotted) of averaged converters"
                           if first_cv else None))
            first_cv = False
    if key in ("dg_voltages", "bus_voltages"):
        for lim in (c.V_min, c.V_max):
            ax.axhline(lim, color="k", ls="--", lw=0.7,
                       label="band V_min, V_max" if lim == c.V_min else None)
    for w in traj.windows[1:]:
        ax.axvline(w.start, color="0.85", lw=0.6, zorder=0)
    title, ylabel = PANELS[key]
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    if legend:
        unit_key(ax.figure, ax, names, noun)
        labelled = ax.get_legend_handles_labels()[0]
        if labelled:
            ax.legend(fontsize=7, ncol=min(4, len(labelled)), loc="best")



def plot_trajectory(traj, which: str = "all"):
    """One panel (``which`` in :data:`PANELS`) or all three side by side (the third shows the
    integration errors when some DG runs the nested family, else the currents' shares)."""
    third = ("integration_errors" if traj.case.controller.nested_family.any()
             else "dg_currents_pu")
    keys = ["dg_voltages", "dg_currents", third] if which == "all" else [which]
    if which != "all" and which not in PANELS:
        raise ValueError(f"unknown panel {which!r} (known: all, {', '.join(PANELS)})")
    fig, axes = plt.subplots(1, len(keys), figsize=(5.2 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys, strict=True):
        draw_panel(ax, traj, key)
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



#: the quantities of a controller comparison: key -> (title, y label, one panel per controller)
COMPARE_QUANTITIES = {
    "dg_voltages": ("DG voltages u", "u [V]", True),
    "dg_currents_pu": ("DG currents (share of rating)", r"$I_G / I^{rated}$ [p.u.]", True),
    "bus_voltages": ("Bus voltages", "V_N [V]", True),
    "average_voltage": ("Average DG bus voltage", "mean V_N at the DGs [V]", False),
    "sharing_spread": ("Sharing spread", r"max - min of $I_G / I^{rated}$ [p.u.]", False),
}


def comparison_series(tr, quantity: str) -> np.ndarray:
    """The one-line quantities of a comparison (``average_voltage``, ``sharing_spread``) of one
    run, at each of its output times."""
    from .. import metrics

    net = tr.case.network
    if quantity == "average_voltage":
        return metrics.average_voltage(tr.V_N[:, net.dg_bus], tr.dg_on)
    r = np.where(tr.dg_on, tr.I_G / net.I_rated, np.nan)
    with np.errstate(all="ignore"):
        return np.nanmax(r, axis=1) - np.nanmin(r, axis=1)


def plot_comparison(cmp, quantity: str):
    """One figure of ``quantity`` with every controller of a comparison."""
    if quantity not in COMPARE_QUANTITIES:
        raise ValueError(f"unknown quantity {quantity!r} (known: {', '.join(COMPARE_QUANTITIES)})")
    title, ylabel, per_panel = COMPARE_QUANTITIES[quantity]
    specs = [s for s in cmp.specs if s in cmp.runs]
    c = cmp.case.controller
    if per_panel:
        ncol = 2 if len(specs) > 1 else 1
        nrow = int(np.ceil(len(specs) / ncol)) or 1
        fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 3.3 * nrow), sharex=True,
                                 sharey=True, squeeze=False, layout="constrained")
        used = list(axes.flat)[:len(specs)]
        for ax, spec in zip(used, specs, strict=True):
            draw_panel(ax, cmp.runs[spec], quantity, legend=False)
            ax.set_title(spec + (" (failed)" if spec in cmp.errors else ""), fontsize=10)
        for i, ax in enumerate(used):
            if i + ncol < len(specs):       # a panel below shares this x axis: label it once
                ax.set_xlabel("")
            if i % ncol:                    # shared y axis: label the first column only
                ax.set_ylabel("")
        for ax in list(axes.flat)[len(specs):]:
            ax.axis("off")
        show_time_ticks(used)
        if used:                            # one key for every panel: a legend, or a colour bar
            net = cmp.runs[specs[0]].case.network
            names, noun = (net.buses, "bus") if quantity == "bus_voltages" else (net.dgs, "DG")
            unit_key(fig, list(axes.flat), names, noun)
            h, lab = used[0].get_legend_handles_labels()
            if h:
                used[0].legend(h, lab, fontsize=7, ncol=min(4, len(h)), loc="best")
        fig.suptitle(f"{title}: {cmp.case.label}", fontsize=11)
        return fig
    fig, ax = plt.subplots(figsize=(9, 3.8), layout="constrained")
    for spec in specs:
        tr = cmp.runs[spec]
        ax.plot(tr.t, comparison_series(tr, quantity), lw=1.1, label=spec)
    if quantity == "average_voltage":
        for lim in (c.V_min, c.V_max):
            ax.axhline(lim, color="k", ls="--", lw=0.7)
        ax.axhline(c.V_star, color="0.5", ls=":", lw=0.8, label="V*")
    else:
        ax.set_yscale("symlog", linthresh=1e-3)
    first = next(iter(cmp.runs.values()), None)
    if first is not None:
        for w in first.windows[1:]:
            ax.axvline(w.start, color="0.85", lw=0.6, zorder=0)
    ax.set_title(f"{title}: {cmp.case.label}", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
