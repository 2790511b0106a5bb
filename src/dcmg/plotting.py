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
    "dg_currents_pu": ("DG currents (share of rating)", r"$I_G / I^{rated}$ [p.u.]"),
    "bus_voltages": ("Bus voltages", "V_N [V]"),
}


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


def draw_panel(ax, traj, key, legend: bool = True):
    """One panel of the paper's simulation figure; disconnected units are drawn as gaps. Up to
    :data:`LEGEND_MAX` units are named in a legend; more are coloured by number, with a colour
    bar beside the panel when ``legend`` (else the caller draws one key for several panels,
    :func:`unit_key`)."""
    net, c = traj.case.network, traj.case.controller
    if key == "bus_voltages":
        bus_on = np.array([w.op.bus_on for w in traj.windows])[traj.window_index]
        V = np.where(bus_on, traj.V_N, np.nan)
        many = net.n_bus > LEGEND_MAX
        for k, (name, col) in enumerate(zip(net.buses, unit_colors(net.n_bus), strict=True)):
            ax.plot(traj.t, V[:, k], lw=0.6 if many else 0.9, color=col,
                    label=None if many else name)
        names, noun = net.buses, "bus"
    else:
        data = {"dg_voltages": traj.u, "dg_currents": traj.I_G,
                "integration_errors": traj.integration_error,
                "dg_currents_pu": traj.I_G / net.I_rated}[key]
        on = traj.dg_on
        cv = set(net.converter.idx.tolist()) if key == "dg_voltages" else set()
        vo = traj.output_voltage if cv else None
        many = net.n_dg > LEGEND_MAX
        first_cv = True
        for i, (name, col) in enumerate(zip(net.dgs, unit_colors(net.n_dg), strict=True)):
            yv = np.where(on[:, i], data[:, i], np.nan)
            ax.plot(traj.t, yv, lw=0.8 if many else 1.0, color=col,
                    label=None if many else name + (" u" if cv else ""))
            if i in cv:           # an averaged converter's output beside its set-point
                ax.plot(traj.t, np.where(on[:, i], vo[:, i], np.nan), lw=0.7, ls=":",
                        color=col, label=(f"{name} v_C" if not many else
                                          "v_C (dotted) of averaged converters"
                                          if first_cv else None))
                first_cv = False
        names, noun = net.dgs, "DG"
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


def show_time_ticks(axes) -> None:
    """Tick labels on the time axis of every panel (a shared x axis hides them above the bottom
    row, and on a panel with no panel below it they would be nowhere)."""
    for ax in np.ravel(axes):
        if ax.axison:
            ax.tick_params(axis="x", labelbottom=True)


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


DG_COLORS = ["C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7"]
PAIR_COLORS = ["#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#9467bd"]


def _monotonicity_panel(ax, cert, set_name: str = "consensus", title: str | None = None) -> dict:
    """Entries of dM/dlambda|sym on a lambda set (the consensus line by default), its smallest
    eigenvalue there, and apart from them the smallest eigenvalue over the whole box. Returns the
    legend handles by label."""
    r = cert.results[set_name]
    ok = r["converged"]
    x = r["lam"][ok][:, 0]
    S = r["S"][ok]
    m = S.shape[1]
    handles = {}
    for i in range(m):
        h, = ax.plot(x, S[:, i, i], color=DG_COLORS[i % 8], lw=1.4)
        handles[f"diagonal, {cert.dgs[i]}"] = h
    k = 0
    for i in range(m):
        for j in range(i + 1, m):
            h, = ax.plot(x, S[:, i, j], color=PAIR_COLORS[k % 6], lw=0.9, ls="--")
            handles[f"off-diagonal, {cert.dgs[i]}-{cert.dgs[j]}"] = h
            k += 1
    h, = ax.plot(x, r["min_eig"][ok], color="k", lw=2.0)
    handles["smallest eigenvalue on the line"] = h
    a4 = cert.assumption4
    h = ax.axhline(a4["min_eig"], color="#d62728", ls=":", lw=1.8)
    handles[f"smallest eigenvalue over the box [{a4['box'][0]:g}, {a4['box'][1]:g}]^{m} "
            "(worst case)"] = h
    bad = ~ok
    if bad.any():
        h, = ax.plot(r["lam"][bad][:, 0], np.zeros(bad.sum()), "rx")
        handles["not converged"] = h
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_title(title or f"{cert.case.label}: Assumption 4 {a4['verdict']} "
                          f"(box min {a4['min_eig']:.2f})", fontsize=9.5)
    ax.set_xlabel(r"$s$ with $\lambda = s\,\mathbf{1}$ [-]" if set_name == "consensus"
                  else r"swept $\lambda_i$ [-]")
    ax.set_ylabel(r"entries of $\partial M/\partial\lambda|_{sym}$ [-]")
    ax.grid(alpha=0.3)
    return handles


def plot_certificate(cert, ax=None):
    """Entries of dM/dlambda|sym along the consensus line, the smallest eigenvalue there and the
    box-wide worst case (one panel)."""
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(7.5, 4.2), layout="constrained")
    else:
        fig = ax.figure
    handles = _monotonicity_panel(ax, cert)
    ax.legend(list(handles.values()), list(handles), fontsize=7, loc="center left",
              bbox_to_anchor=(1.01, 0.5), frameon=False)
    return fig


def plot_monotonicity_grid(certs: dict, titles: dict | None = None, set_name: str = "consensus"):
    """One panel per certificate (scheme) in a grid of three columns, the shared legend in a free
    panel (or below)."""
    n = len(certs)
    rows = -(-max(n, 1) // 3) + (1 if n % 3 == 0 else 0)
    fig, axes = plt.subplots(rows, 3, figsize=(12.5, 3.6 * rows), layout="constrained",
                             squeeze=False)
    handles = {}
    for ax, (s, cert) in zip(axes.flat, certs.items(), strict=False):
        handles.update(_monotonicity_panel(ax, cert, set_name, (titles or {}).get(s)))
    free = list(axes.flat)[n:]
    for ax in free:
        ax.axis("off")
    free[0].legend(list(handles.values()), list(handles), loc="center", frameon=False)
    return fig


#: default half-width [1/s] of the zoom near the imaginary axis (the controller modes of paper4)
ZOOM = 2.0


def plot_eigen(er, zoom: float | None = None):
    ev = er.eigenvalues
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for ax in (a1, a2):
        ax.scatter(ev.real, ev.imag, s=14, c="C0")
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.grid(alpha=0.3)
    z = ZOOM if zoom is None else zoom
    sel = ev.real >= -z
    a2.set_xlim(-z, 0.05 * z)
    if sel.any():
        lim = max(1e-3, 1.1 * np.abs(ev.imag[sel]).max())
        a2.set_ylim(-lim, lim)
    a1.set_title(f"{er.case.label}, {er.operating_point}: all modes", fontsize=9)
    a2.set_title(f"zoom: Re > -{z:g} 1/s", fontsize=9)
    return fig


#: symbols and units of the non-controller paths a sweep may vary (the controller parameters' come
#: from the registry, dcmg.controllers.registry)
SYMBOLS = {"scale.G": (r"G/G^*", "-"), "scale.I_rated": (r"I^{rated}/I^*", "-")}


def _symbol(path: str) -> tuple[str, str] | None:
    from .controllers.registry import PARAMS

    name = path.removeprefix("controller.")
    if path.startswith("controller.") and name in PARAMS:
        p = PARAMS[name]
        return p.symbol, p.unit or "-"
    return SYMBOLS.get(path)


def path_label(paths) -> str:
    """``$\tau_p = \tau_d$ [s]`` for swept paths with a known symbol, else the paths themselves."""
    syms = [_symbol(p) for p in paths]
    if all(syms) and len({u for _, u in syms}) == 1:
        return "$" + " = ".join(sym for sym, _ in syms) + f"$ [{syms[0][1]}]"
    return " = ".join(paths)


def plot_sweep(sw, zoom: float | None = None, titles: tuple[str, str] | None = None,
               mark: float | None = None):
    """Eigenvalue loci coloured by the swept value, all modes and a zoom near the imaginary axis;
    hollow circles mark the first value, dots the last, red crosses ``mark`` (a base case)."""
    ev = sw.eigenvalues
    vals = np.repeat(sw.values, ev.shape[1])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.5, 4.4), layout="constrained")
    logc = sw.values.min() > 0 and sw.values.max() / sw.values.min() > 50
    norm = matplotlib.colors.LogNorm(sw.values.min(), sw.values.max()) if logc else None
    label = path_label(sw.paths)
    for ax in (a1, a2):
        sc = ax.scatter(ev.real.ravel(), ev.imag.ravel(), c=vals, s=7, cmap="viridis", norm=norm,
                        zorder=2)
        ax.scatter(ev[0].real, ev[0].imag, s=60, facecolors="none", edgecolors="k", lw=0.8,
                   zorder=3)
        ax.scatter(ev[-1].real, ev[-1].imag, s=6, color="k", zorder=4)
        if mark is not None:
            k = int(np.argmin(np.abs(sw.values - mark)))
            ax.scatter(ev[k].real, ev[k].imag, s=40, marker="x", color="#d62728", zorder=5,
                       label=f"base case ({label.split(' [')[0]} = {sw.values[k]:g})")
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel(r"Re $\lambda_{eig}$ [1/s]")
        ax.set_ylabel(r"Im $\lambda_{eig}$ [rad/s]")
        ax.grid(alpha=0.3)
    z = ZOOM if zoom is None else zoom
    a2.set_xlim(-z, 0.05 * z)
    sel = ev.real.ravel() >= -z
    if sel.any():
        lim = max(1e-3, 1.1 * np.abs(ev.imag.ravel()[sel]).max())
        a2.set_ylim(-lim, lim)
    fig.colorbar(sc, ax=[a1, a2], label=label)
    t1, t2 = titles or (f"{sw.case.label}, {sw.operating_point}: eigenvalue loci", "zoom")
    a1.set_title(t1, fontsize=9.5)
    a2.set_title(f"{t2} (Re > -{z:g} 1/s)", fontsize=9.5)
    if mark is not None:
        a2.legend(loc="upper left")
    return fig


#: the quantities of a controller comparison: key -> (title, y label, one panel per controller)
COMPARE_QUANTITIES = {
    "dg_voltages": ("DG voltages u", "u [V]", True),
    "dg_currents_pu": ("DG currents (share of rating)", r"$I_G / I^{rated}$ [p.u.]", True),
    "bus_voltages": ("Bus voltages", "V_N [V]", True),
    "average_voltage": ("Average DG bus voltage", "mean V_N at the DGs [V]", False),
    "sharing_spread": ("Sharing spread", r"max - min of $I_G / I^{rated}$ [p.u.]", False),
}


def plot_comparison(cmp, quantity: str):
    """One figure of ``quantity`` with every controller of a comparison."""
    from . import metrics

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
        net = tr.case.network
        if quantity == "average_voltage":
            y = metrics.average_voltage(tr.V_N[:, net.dg_bus], tr.dg_on)
        else:
            r = np.where(tr.dg_on, tr.I_G / net.I_rated, np.nan)
            with np.errstate(all="ignore"):
                y = np.nanmax(r, axis=1) - np.nanmin(r, axis=1)
        ax.plot(tr.t, y, lw=1.1, label=spec)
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


def plot_cpl_sweep(sw):
    """Three panels against the constant-power share: the rightmost non-conserved eigenvalue,
    the loadability limit, and the lowest bus voltage in the scenario (when simulated)."""
    df = sw.to_frame()
    x = df.index.to_numpy(float)
    sim = "bus_min_pu" in df and np.isfinite(df["bus_min_pu"].to_numpy(float)).any()
    n = 3 if sim else 2
    fig, axes = plt.subplots(n, 1, figsize=(7.5, 2.4 * n), sharex=True, layout="constrained")
    ax = axes[0]
    ax.plot(x, df["max_real"], "o-", lw=1.1, ms=3)
    ax.axhline(0.0, color="k", lw=0.7)
    ax.set_ylabel("max Re(s) [1/s]")
    lim = sw.limit
    if lim and lim.get("share") is not None:
        for a in axes:
            a.axvline(lim["share"], color="tab:red", ls="--", lw=0.9)
        ax.annotate(f"{lim['cause']} at share {lim['share']:.3f}", (lim["share"], 0.0),
                    xytext=(4, 6), textcoords="offset points", color="tab:red", fontsize=8)
    ax = axes[1]
    ld = df["loadability"].to_numpy(float)
    ax.plot(x, np.where(np.isfinite(ld), ld, np.nan), "o-", lw=1.1, ms=3)
    ax.axhline(1.0, color="k", lw=0.7)
    ax.set_ylabel("loadability limit\n[x constant power]")
    if sim:
        ax = axes[2]
        ax.plot(x, df["bus_min_pu"], "o-", lw=1.1, ms=3, label="lowest bus voltage")
        c = sw.case.controller
        ax.axhline(c.V_min / sw.case.network.V_n, color="k", ls="--", lw=0.7, label="V_min")
        ax.set_ylabel("V_N min [p.u.]")
        ax.legend(fontsize=8, loc="lower left")
    for a in axes:
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("constant-power share of every load")
    fig.suptitle(f"Constant-power loads: {sw.case.label}", fontsize=11)
    return fig


def plot_converter_sweep(sw):
    """Two panels against the voltage-loop bandwidth (log): the fast subsystem's slowest time
    constant at the equilibrium beside the zero-order model's and min(tau_p, tau_d), and the
    rightmost non-conserved eigenvalue."""
    df = sw.to_frame()
    x = df.index.to_numpy(float)
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.0), sharex=True, layout="constrained")
    ax = axes[0]
    ax.loglog(x, df["epsilon_s"], "o-", lw=1.1, ms=3, label="averaged converter")
    eps0 = sw.zero_order.get("epsilon_s", np.nan)
    if np.isfinite(eps0):
        ax.axhline(eps0, color="k", lw=0.8, label="zero-order converter")
    c = sw.case.controller
    slow = float(min(np.min(c.tau_p), np.min(c.tau_d)))
    ax.axhline(slow, color="tab:gray", ls=":", lw=0.9, label="min(tau_p, tau_d)")
    if sw.separation_limit_hz is not None:
        for a in axes:
            a.axvline(sw.separation_limit_hz, color="tab:red", ls="--", lw=0.9)
        ax.annotate(f"separation limit {sw.separation_limit_hz:.3g} Hz",
                    (sw.separation_limit_hz, slow), xytext=(4, -12), textcoords="offset points",
                    color="tab:red", fontsize=8)
    ax.set_ylabel("epsilon [s]\n(slowest fast mode)")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.semilogx(x, df["max_real"], "o-", lw=1.1, ms=3)
    ax.axhline(0.0, color="k", lw=0.7)
    ax.set_ylabel("max Re(s) [1/s]")
    for a in axes:
        a.grid(alpha=0.3, which="both")
    axes[-1].set_xlabel("voltage-loop bandwidth f_v [Hz]")
    fig.suptitle(f"Averaged converters with inner loops: {sw.case.label}", fontsize=11)
    return fig


#: most labelled ticks on each axis of a study's heat map
HEAT_TICKS = 8


def plot_study(res, metric: str, x, y, by, agg, values, labels: dict | None = None):
    """A study's metric: lines against ``x`` (one per ``by`` value, min-max band), a heat map of
    the mean over ``x`` and ``y``, or a histogram over every point. ``labels`` maps a parameter
    or metric to its axis label (with its unit; default: the name)."""
    from matplotlib.ticker import MaxNLocator

    def lab(k):
        return (labels or {}).get(k, k)

    fig, ax = plt.subplots(figsize=(6.8, 4.0), layout="constrained")
    name = res.info.get("name", "")
    if x is None and y is None:
        v = values[np.isfinite(values)]
        ax.hist(v, bins=min(50, max(10, int(np.sqrt(v.size)))) if v.size else 10,
                color="tab:blue", alpha=0.8)
        ax.set_xlabel(lab(metric))
        ax.set_ylabel("points")
        ax.set_title(f"study {name}: {metric} over {v.size} points", fontsize=10)
        mark_negligible(ax, v, axis="x")
    elif y is None:
        groups = [(None, agg)] if by is None else list(agg.groupby(level=0))
        xs_all, names = _positions(agg.index.get_level_values(-1))
        where = dict(zip(agg.index.get_level_values(-1), xs_all, strict=True))
        for key, g in groups:
            xs = np.array([where[v] for v in g.index.get_level_values(-1)], float)
            order = np.argsort(xs)
            line, = ax.plot(xs[order], g["mean"].to_numpy(float)[order], "o-", ms=3, lw=1.1,
                            label=None if key is None else f"{by} = {_tick(key)}")
            if (g["count"] > 1).any():
                ax.fill_between(xs[order], g["min"].to_numpy(float)[order],
                                g["max"].to_numpy(float)[order], color=line.get_color(),
                                alpha=0.15, lw=0)
        if names is not None:
            _index_ticks(ax.xaxis, names)
        elif _log_spaced(xs_all):
            ax.set_xscale("log")
        if by is not None:
            ax.legend(fontsize=8, ncol=max(1, len(groups) // 12 + 1))
        ax.set_xlabel(lab(x))
        ax.set_ylabel(lab(metric) + ("\nmean, band: min-max" if (agg["count"] > 1).any()
                                     else ""))
        ax.grid(alpha=0.3, which="both")
        ax.set_title(f"study {name}: {metric} against {x}", fontsize=10)
        mark_negligible(ax, agg[["mean", "min", "max"]].to_numpy(float))
    else:
        mean = agg["mean"].unstack(level=-1).T.sort_index(axis=0).sort_index(axis=1)
        X, Y = list(mean.columns), list(mean.index)
        xe, xnames, xlog = _cell_edges(X)
        ye, ynames, ylog = _cell_edges(Y)
        im = ax.pcolormesh(xe, ye, mean.to_numpy(float), shading="flat", cmap="viridis")
        for axis, nm, log in ((ax.xaxis, xnames, xlog), (ax.yaxis, ynames, ylog)):
            if nm is not None:
                _index_ticks(axis, nm)
            elif log:
                (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
            else:
                axis.set_major_locator(MaxNLocator(nbins=HEAT_TICKS))
        ax.tick_params(axis="x", labelrotation=30)
        ax.set_xlabel(lab(x))
        ax.set_ylabel(lab(y))
        fig.colorbar(im, ax=ax, label=f"{lab(metric)}, mean over the other parameters"
                     if len(res.params) > 2 else lab(metric))
        ax.set_title(f"study {name}: {metric} over {x} and {y}", fontsize=10)
    return fig


def _log_spaced(xs) -> bool:
    xs = np.asarray(xs, float)
    return bool(xs.size and xs.min() > 0 and xs.max() / xs.min() > 50)


def _cell_edges(values) -> tuple[np.ndarray, list | None, bool]:
    """Edges of heat-map cells centred on parameter values (midway between neighbours, in log
    space when the values are positive and span more than a factor 50), or on 0, 1, ... for text
    values (with their names); and whether the axis is logarithmic."""
    xs, names = _positions(values)
    if names is not None:
        return np.arange(len(names) + 1) - 0.5, names, False
    xs = np.sort(xs)
    log = _log_spaced(xs)
    z = np.log10(xs) if log else xs
    if z.size == 1:
        half = 0.5 if z[0] == 0 else 0.1 * abs(z[0])
        e = np.array([z[0] - half, z[0] + half])
    else:
        mid = 0.5 * (z[1:] + z[:-1])
        e = np.concatenate([[z[0] - (mid[0] - z[0])], mid, [z[-1] + (z[-1] - mid[-1])]])
    return (10.0 ** e if log else e), None, log


def _index_ticks(axis, names: list) -> None:
    """At most :data:`HEAT_TICKS` labelled ticks at positions 0, 1, ... of text values."""
    n = len(names)
    idx = np.unique(np.round(np.linspace(0, n - 1, min(n, HEAT_TICKS))).astype(int))
    axis.set_ticks(idx, [names[i] for i in idx])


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


def _tick(v) -> str:
    return f"{v:.3g}" if isinstance(v, int | float | np.number) and not isinstance(v, bool) else str(v)


def _positions(values) -> tuple[np.ndarray, list | None]:
    """x positions of parameter values: the numbers themselves, or 0, 1, ... in order of first
    appearance (repeated values share one position), with their labels."""
    vals = list(values)
    if not any(isinstance(v, str) for v in vals):       # "4" is a label (a scheme), not 4.0
        try:
            return np.asarray(vals, float), None
        except (TypeError, ValueError):
            pass
    order = list(dict.fromkeys(vals))
    pos = {v: k for k, v in enumerate(order)}
    return np.array([pos[v] for v in vals], float), [str(v) for v in order]
