"""Figures of the reproduction report, numbered as the paper numbers its own (Fig. 3-6).

Sized for a page about 1180 px wide (and for print): panels in grids, tick labels of 9 pt,
legends outside the data, axes in the paper's symbols with units, disconnected units as gaps.
"""

from __future__ import annotations

from ..plotting import (
    PANELS,
    draw_panel,
    mark_negligible,
    plot_monotonicity_grid,
    plot_sweep,
    plt,
    show_time_ticks,
)
from .measure import eigen_spread

plt.rcParams.update({"font.size": 9, "axes.titlesize": 9.5, "axes.labelsize": 9,
                     "xtick.labelsize": 8.5, "ytick.labelsize": 8.5, "legend.fontsize": 8.5})


def fig3_monotonicity(certs: dict, set_name: str = "consensus"):
    """Fig. 3: entries of dM/dlambda|sym along the consensus line, one panel per scheme, with the
    smallest eigenvalue on the line and, apart from it, the smallest over the whole lambda box."""
    from .cs1 import PANEL

    return plot_monotonicity_grid(certs, set_name=set_name, titles={
        s: f"({PANEL[s]}) Scheme {s}: Assumption 4 {c.assumption4['verdict']} (box min "
           f"{c.assumption4['min_eig']:.2f})" for s, c in certs.items()})


def fig4_simulations(trajs: dict):
    """Fig. 4: DG voltages, DG currents and integration errors; rows Scheme 4, 5, PI."""
    from .cs2 import PANELS as LETTERS

    fig, axes = plt.subplots(len(trajs), 3, figsize=(13, 3.0 * len(trajs) + 0.8), sharex=True,
                             layout="constrained", squeeze=False)
    for row, (s, tr) in zip(axes, trajs.items(), strict=True):
        for ax, key, letter in zip(row, ("dg_voltages", "dg_currents", "integration_errors"),
                                   LETTERS[s], strict=True):
            draw_panel(ax, tr, key, legend=False)
            name = "Scheme 4 with PI" if s == "pi" else f"Scheme {s}"
            ax.set_title(f"({letter}) {name}: {PANELS[key][0]}")
            if ax not in axes[-1]:
                ax.set_xlabel("")
    show_time_ticks(axes)
    h, lab = axes[0][0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside upper center", ncol=len(lab))
    return fig


def fig5_tau(st, tau_base: float):
    """Fig. 5(a)-(b): eigenvalue loci over tau_p = tau_d, all modes and near zero."""
    return plot_sweep(st, titles=("(a) all modes", "(b) near the imaginary axis"), mark=tau_base)


def fig5_alpha(sa, title: str):
    """Fig. 5(c): eigenvalue loci over alpha; overlapping loci are stated with their spread."""
    fig = plot_sweep(sa, titles=(f"{title}: all modes", "near the imaginary axis"))
    ptp, rel = eigen_spread(sa.eigenvalues)
    if rel <= 1e-6:
        fig.suptitle(f"All {sa.values.size} values of alpha give the same eigenvalues: the loci "
                     f"coincide (largest change of an eigenvalue {ptp:.1e} 1/s); hollow circles: "
                     f"alpha = {sa.values[0]:g}, dots: alpha = {sa.values[-1]:g}", fontsize=9)
    return fig


def sweep_damping(st):
    """The smallest damping ratio of the oscillatory modes at each point of a sweep [-]."""
    import numpy as np

    from .cs3 import min_damping

    return np.array([min_damping(ev) for ev in st.eigenvalues])


#: a margin that changes by less than this fraction over the sweep is stated as negligible
NEGLIGIBLE_REL = 1e-4


def fig5_margins(st, tau_base: float):
    """dcmg's reading of Fig. 5(a)-(b): the slowest decay rate and the smallest damping ratio over
    the sweep of tau_p = tau_d; a margin that changes by less than :data:`NEGLIGIBLE_REL` of its
    value is drawn on a +-5 % axis with a note saying so (not on an offset axis that magnifies
    nothing into a curve)."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.5, 3.6), layout="constrained")
    a1.loglog(st.values, -st.max_real, color="k")
    a1.set_ylabel(r"slowest decay rate $-\max\,$Re [1/s]")
    damp = sweep_damping(st)
    a2.semilogx(st.values, damp, color="k")
    a2.set_ylabel("smallest damping ratio [-]")
    for ax, v in ((a1, -st.max_real), (a2, damp)):
        ax.axvline(tau_base, color="#d62728", ls=":", lw=1.2, label=f"base case {tau_base:g} s")
        ax.set_xlabel(r"$\tau_p = \tau_d$ [s]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="best")
        mark_negligible(ax, v, rel=NEGLIGIBLE_REL)
    return fig


def fig6_ieee33(traj):
    """Fig. 6: IEEE 33-bus generator voltages, integration errors, bus voltages (stacked)."""
    fig, axes = plt.subplots(3, 1, figsize=(12.5, 9.5), sharex=True, layout="constrained")
    for ax, key, letter in zip(axes, ("dg_voltages", "integration_errors", "bus_voltages"), "abc",
                               strict=True):
        draw_panel(ax, traj, key, legend=False)
        ax.set_title(f"({letter}) {PANELS[key][0]}")
        if key != "bus_voltages":
            ax.legend(loc="center left", bbox_to_anchor=(1.005, 0.5), frameon=False)
        else:
            import matplotlib

            n = traj.case.network.n_bus
            sm = matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(1, n), "viridis")
            fig.colorbar(sm, ax=ax, label="bus number along the feeder", pad=0.01)
        if ax is not axes[-1]:
            ax.set_xlabel("")
    show_time_ticks(axes)
    return fig
