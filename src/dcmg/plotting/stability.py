"""Figures of stability analyses: the certificate's monotonicity panels, eigenvalue maps and loci,
the constant-power and converter sweeps, delays, and the global-stability probe."""

from __future__ import annotations

import matplotlib.colors
import numpy as np

from .style import DG_COLORS, PAIR_COLORS, plt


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
    from ..controllers.registry import PARAMS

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


def plot_delay_modes(dm):
    """The roots in the complex plane."""
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    ax.plot(dm.roots.real, dm.roots.imag, "x")
    ax.axvline(0.0, color="k", lw=0.7)
    ax.set_xlabel("Re [1/s]")
    ax.set_ylabel("Im [rad/s]")
    ax.grid(alpha=0.3)
    ax.set_title(f"Rightmost roots, link delay {dm.delay:g} s: {dm.case.label}",
                 fontsize=9)
    return fig


def plot_delay_margin(dm):
    """The rightmost non-conserved real part against the common link delay."""
    fig, ax = plt.subplots(figsize=(7.0, 3.4), layout="constrained")
    ax.semilogx(dm.delays, dm.max_real, "o-", ms=3, lw=1.1)
    ax.axhline(0.0, color="k", lw=0.7)
    if dm.margin_s is not None:
        ax.axvline(dm.margin_s, color="tab:red", ls="--", lw=0.9)
        ax.annotate(f"delay margin {dm.margin_s:.4g} s", (dm.margin_s, 0.0),
                    xytext=(4, 6), textcoords="offset points", color="tab:red", fontsize=8)
    ax.set_xlabel("delay of every link [s]")
    ax.set_ylabel("rightmost root, Re [1/s]")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(f"Delay margin: {dm.case.label}", fontsize=10)
    return fig


def plot_probe(pr):
    """Every sample's distance to the equilibrium against time, with the linearization's
    slowest rate drawn through the median tail."""
    fig, ax = plt.subplots(figsize=(7.0, 3.6), layout="constrained")
    t = np.maximum(pr.t, pr.t[pr.t > 0][0] if np.any(pr.t > 0) else 1e-6)
    for k in range(pr.samples):
        ax.loglog(t, pr.distance[k], lw=0.8, alpha=0.6,
                  color="tab:blue" if pr.reached[k] else "tab:red")
    ax.axhline(pr.reach_tol, color="k", ls=":", lw=0.8)
    m = pr.metrics()
    if pr.eig_rate > 0 and np.isfinite(m["rate_median"]):
        tt = np.geomspace(max(t[0], 0.05 / pr.eig_rate), t[-1], 50)
        d_ref = np.nanmedian(pr.distance[:, -1])
        ax.loglog(tt, d_ref * np.exp(pr.eig_rate * (t[-1] - tt)), "k--", lw=0.9,
                  label=f"slowest mode exp(-{pr.eig_rate:.3g} t)")
        ax.legend(fontsize=8, loc="lower left")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("scaled RMS distance to equilibrium")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(f"Global-stability probe: {pr.case.label}: {m['reached']}/{m['samples']} "
                 "reached", fontsize=10)
    return fig


def plot_not_applicable(na, ax=None):
    """A panel that states the reason (nothing to draw)."""
    fig, ax = plt.subplots(figsize=(6, 1.6)) if ax is None else (ax.figure, ax)
    ax.axis("off")
    ax.text(0.01, 0.5, f"certificate not applicable: {na.reason}", wrap=True, fontsize=9,
            va="center")
    return fig


def plot_tune(res):
    """Sharing deviation against the certificate margin of every design a tuning evaluated,
    coloured by the slowest decay rate; the Pareto front joined and marked by its verdict."""
    import numpy as np

    df = res.candidates
    fig, ax = plt.subplots(figsize=(7.5, 4.5), layout="constrained")
    ok = np.isfinite(df["margin"].to_numpy(float)) & (df["objective"].to_numpy(float) < 1e5)
    d = df[ok]
    rate = d["slowest_rate"].to_numpy(float) if "slowest_rate" in d else np.zeros(len(d))
    lr = np.log10(np.maximum(rate, 1e-300))
    lo, hi = (float(np.nanmin(lr)), float(np.nanmax(lr))) if lr.size else (0.0, 1.0)
    if hi - lo < 0.5:                   # one rate for every design: a colour scale of one decade
        lo, hi = lo - 0.5, hi + 0.5
    sc = ax.scatter(d["margin"], d["objective"], c=lr, s=14, cmap="viridis", alpha=0.6,
                    vmin=lo, vmax=hi, label="designs evaluated")
    fig.colorbar(sc, ax=ax, label="log10 slowest decay rate [1/s]", format="%.2f")
    fr = res.front
    fr = fr[np.isfinite(fr["margin"].to_numpy(float))].sort_values("margin")
    ax.plot(fr["margin"], fr["objective"], "k-", lw=0.8)
    marks = {"proved": ("*", "tab:green"), "refuted": ("x", "tab:red"),
             "undecided": ("s", "tab:orange"), "unrefuted (sampled)": ("o", "tab:blue"),
             "fails (sampled)": ("v", "tab:red")}
    for v, (mk, col) in marks.items():
        s = fr[fr["verdict"] == v]
        if len(s):
            ax.scatter(s["margin"], s["objective"], marker=mk, s=60, color=col,
                       edgecolor="k", linewidth=0.5, label=f"front: {v}", zorder=3)
    ax.axvline(res.margin, color="0.5", ls="--", lw=0.8, label="required margin")
    ax.set_xlabel("certificate margin: min eigenvalue of dM/dlambda|sym (sampled)")
    ax.set_ylabel(f"sharing deviation ({res.objective}) [p.u.]")
    ax.set_yscale("log")
    ax.set_title(f"{res.case.label}: tuning {', '.join(k.path for k in res.knobs)}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return fig
