"""Interactive figures (plotly) of runs, comparisons, eigenvalue sweeps and studies: the
counterparts of the static figures of :mod:`.runs`, :mod:`.stability` and :mod:`.study`, drawn
from the same data, with time series decimated by :func:`.web.decimate` (every bin's extremes
kept). Pages of them: :func:`.web.write_page`."""

from __future__ import annotations

import numpy as np

from .runs import COMPARE_QUANTITIES, PANELS, comparison_series, panel_series
from .stability import ZOOM, path_label
from .study import cell_edges, log_spaced, positions, tick_label
from .style import unit_colors
from .web import BINS, UNITS_MAX, rgb, time_traces

__all__ = ["comparison_figure", "study_figure", "sweep_figure", "trajectory_figure",
           "trajectory_panels"]

#: y labels in plain text (the static figures' labels use TeX, which plotly would need MathJax for)
_LABELS = {"integration_errors": "Λ I_G − σ(λ) [p.u.]", "dg_currents_pu": "I_G / I_rated [p.u.]",
           "sharing_spread": "max − min of I_G / I_rated [p.u.]"}
#: vertical lines at event times drawn at most (a study-generated scenario may have thousands)
_EVENT_LINES = 200


def trajectory_panels(traj) -> list[str]:
    """The panels of a trajectory's interactive figure: every panel of :data:`PANELS` the case
    has (the integration errors only where some DG runs the nested family)."""
    nested = bool(traj.case.controller.nested_family.any())
    return [k for k in PANELS if k != "integration_errors" or nested]


def _unit_traces(t, Y, names, noun, group: str, show: bool, bins: int, unit: str,
                 dash: str | None = None) -> list:
    """One trace per unit, or the units' minimum, mean and maximum when there are more than
    :data:`UNITS_MAX` of them."""
    if len(names) <= UNITS_MAX:
        return time_traces(t, Y, names, unit_colors(len(names)), bins=bins, group=group,
                           show=show, unit=unit, dash=dash)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            env = np.column_stack([np.nanmin(Y, axis=1), np.nanmean(Y, axis=1),
                                   np.nanmax(Y, axis=1)])
    n = len(names)
    plural = f"{noun}es" if noun == "bus" else f"{noun}s"
    labels = [f"min over {n} {plural}", f"mean over {n} {plural}", f"max over {n} {plural}"]
    return time_traces(t, env, labels, ["#1f77b4", "#444444", "#d62728"], bins=bins, group=group,
                       show=show, unit=unit, dash=dash)


def _event_lines(fig, traj, rows: int) -> None:
    for w in traj.windows[1:_EVENT_LINES + 1]:
        for r in range(1, rows + 1):
            fig.add_vline(x=w.start, line={"color": "#cccccc", "width": 1}, row=r, col=1)


def _band(fig, c, row: int | None, col: int = 1) -> None:
    """The band's edges, dashed (``row`` None: a figure without subplots)."""
    at = {} if row is None else {"row": row, "col": col}
    for lim in (c.V_min, c.V_max):
        fig.add_hline(y=lim, line={"color": "black", "dash": "dash", "width": 1}, **at)


def trajectory_figure(traj, panels: list[str] | None = None, bins: int = BINS):
    """The panels (default :func:`trajectory_panels`) one below the other on a shared time axis;
    one legend entry per unit toggles it in every panel; the band dashed, event times grey.

    Examples
    --------
    >>> import dcmg
    >>> from dcmg.plotting import trajectory_figure, trajectory_panels
    >>> traj = dcmg.simulate(dcmg.load_case("paper4", scheme="4"), t_end=20.0)
    >>> trajectory_panels(traj)
    ['dg_voltages', 'dg_currents', 'integration_errors', 'dg_currents_pu', 'bus_voltages']
    >>> fig = trajectory_figure(traj)                   # what traj.plot(interactive=True) draws
    >>> len(fig.data) == 5 * 4                          # a trace per unit and panel
    True
    >>> sorted({tr.legendgroup for tr in fig.data})     # one legend entry per unit
    ['DG:DG1', 'DG:DG2', 'DG:DG3', 'DG:DG4', 'bus:B1', 'bus:B2', 'bus:B3', 'bus:B4']
    >>> tucci = dcmg.simulate(dcmg.load_case("tucci6"), t_end=2.0)
    >>> "integration_errors" in trajectory_panels(tucci)     # the nested family's only
    False
    """
    from plotly.subplots import make_subplots

    keys = trajectory_panels(traj) if panels is None else list(panels)
    for k in keys:
        if k not in PANELS:
            raise ValueError(f"unknown panel {k!r} (known: {', '.join(PANELS)})")
    fig = make_subplots(rows=len(keys), cols=1, shared_xaxes=True, vertical_spacing=0.04,
                        subplot_titles=[PANELS[k][0] for k in keys])
    shown = set()
    for r, key in enumerate(keys, start=1):
        Y, names, noun, conv = panel_series(traj, key)
        unit = _LABELS.get(key, PANELS[key][1]).rsplit("[", 1)[-1].rstrip("]")
        group = noun + ":"
        show = group not in shown
        shown.add(group)
        for tr in _unit_traces(traj.t, Y, names, noun, group, show, bins, unit):
            fig.add_trace(tr, row=r, col=1)
        if conv:                  # the averaged converters' outputs v_C, dotted
            idx = sorted(conv)
            Yc = np.column_stack([conv[i] for i in idx])
            cnames = [f"{names[i]} v_C" for i in idx]
            traces = (time_traces(traj.t, Yc, cnames, [unit_colors(len(names))[i] for i in idx],
                                  bins=bins, dash="dot", group="vC:", unit=unit)
                      if len(idx) <= UNITS_MAX else
                      _unit_traces(traj.t, Yc, cnames, "converter", "vC:", True,
                                   bins, unit, dash="dot"))
            for tr in traces:
                fig.add_trace(tr, row=r, col=1)
        if key in ("dg_voltages", "bus_voltages"):
            _band(fig, traj.case.controller, r)
        fig.update_yaxes(title_text=_LABELS.get(key, PANELS[key][1]), row=r, col=1)
    _event_lines(fig, traj, len(keys))
    fig.update_xaxes(title_text="t [s]", row=len(keys), col=1)
    fig.update_layout(title=traj.case.label, height=230 * len(keys) + 120, hovermode="closest",
                      legend={"groupclick": "togglegroup"}, template="plotly_white")
    return fig


def comparison_figure(cmp, quantity: str, bins: int = BINS):
    """``quantity`` of :data:`COMPARE_QUANTITIES` under every controller of a comparison: one
    panel per controller (shared axes) for the per-unit quantities, else one line each.

    Examples
    --------
    >>> import dcmg
    >>> from dcmg.plotting import COMPARE_QUANTITIES, comparison_figure
    >>> cmp = dcmg.compare(dcmg.load_case("paper4", scheme="4"), ["nested", "droop"], t_end=20.0)
    >>> list(COMPARE_QUANTITIES)
    ['dg_voltages', 'dg_currents_pu', 'bus_voltages', 'average_voltage', 'sharing_spread']
    >>> len(comparison_figure(cmp, "dg_voltages").data)        # a panel per controller, 4 DGs each
    8
    >>> [tr.name for tr in comparison_figure(cmp, "sharing_spread").data]   # a line per controller
    ['nested', 'droop']
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    if quantity not in COMPARE_QUANTITIES:
        raise ValueError(f"unknown quantity {quantity!r} (known: {', '.join(COMPARE_QUANTITIES)})")
    title, ylabel, per_panel = COMPARE_QUANTITIES[quantity]
    ylabel = _LABELS.get(quantity, ylabel if "$" not in ylabel else quantity)
    specs = [s for s in cmp.specs if s in cmp.runs]
    c = cmp.case.controller
    if per_panel:
        fig = make_subplots(rows=max(len(specs), 1), cols=1, shared_xaxes=True,
                            shared_yaxes=True, vertical_spacing=0.05,
                            subplot_titles=[s + (" (failed)" if s in cmp.errors else "")
                                            for s in specs])
        for r, spec in enumerate(specs, start=1):
            tr = cmp.runs[spec]
            Y, names, noun, _ = panel_series(tr, quantity)
            for t in _unit_traces(tr.t, Y, names, noun, noun + ":", r == 1, bins, ""):
                fig.add_trace(t, row=r, col=1)
            if quantity in ("dg_voltages", "bus_voltages"):
                _band(fig, c, r)
            fig.update_yaxes(title_text=ylabel, row=r, col=1)
        height = 260 * max(len(specs), 1) + 120
    else:
        fig = go.Figure()
        for k, spec in enumerate(specs):
            tr = cmp.runs[spec]
            for t in time_traces(tr.t, comparison_series(tr, quantity), [spec],
                                 [f"C{k % 10}"], bins=bins):
                fig.add_trace(t)
        if quantity == "average_voltage":
            _band(fig, c, None)
            fig.add_hline(y=c.V_star, line={"color": "gray", "dash": "dot", "width": 1})
        else:
            fig.update_yaxes(type="log")
        fig.update_yaxes(title_text=ylabel)
        height = 460
    fig.update_xaxes(title_text="t [s]")
    fig.update_layout(title=f"{title}: {cmp.case.label}", height=height,
                      legend={"groupclick": "togglegroup"}, template="plotly_white")
    return fig


def sweep_figure(sw, zoom: float | None = None):
    """Eigenvalue loci of a sweep coloured by the swept value (hover: the value), all modes and
    a zoom near the imaginary axis (half-width ``zoom``, default :data:`ZOOM` 1/s).

    Examples
    --------
    >>> import dcmg
    >>> from dcmg.plotting import sweep_figure
    >>> sw = dcmg.sweep(dcmg.load_case("paper4", scheme="4"), "controller.tau_p", [1.0, 10.0])
    >>> fig = sweep_figure(sw, zoom=1.0)                # what sw.plot(interactive=True) draws
    >>> [len(tr.x) for tr in fig.data] == [sw.eigenvalues.size] * 2   # all modes; the zoom
    True
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    ev = sw.eigenvalues
    vals = np.repeat(sw.values, ev.shape[1]).astype(float)
    label = path_label(sw.paths)
    logc = bool(sw.values.min() > 0 and sw.values.max() / sw.values.min() > 50)
    colour = np.log10(vals) if logc else vals
    z = ZOOM if zoom is None else zoom
    fig = make_subplots(rows=1, cols=2, subplot_titles=[
        f"{sw.case.label}, {sw.operating_point}: eigenvalue loci", f"zoom (Re > −{z:g} 1/s)"])
    for col in (1, 2):
        fig.add_trace(go.Scatter(
            x=ev.real.ravel(), y=ev.imag.ravel(), mode="markers", name="eigenvalues",
            showlegend=False, customdata=vals,
            marker={"size": 5, "color": colour, "colorscale": "Viridis",
                    "showscale": col == 2,
                    "colorbar": {"title": ("log10 " if logc else "") + label}},
            hovertemplate=f"{label.split(' [')[0]} = %{{customdata:.6g}}<br>Re = %{{x:.6g}} 1/s"
                          "<br>Im = %{y:.6g} rad/s<extra></extra>"), row=1, col=col)
        fig.add_vline(x=0, line={"color": "black", "width": 1}, row=1, col=col)
    sel = ev.real.ravel() >= -z
    lim = max(1e-3, 1.1 * float(np.abs(ev.imag.ravel()[sel]).max())) if sel.any() else 1.0
    fig.update_xaxes(title_text="Re [1/s]")
    fig.update_yaxes(title_text="Im [rad/s]")
    fig.update_xaxes(range=[-z, 0.05 * z], row=1, col=2)
    fig.update_yaxes(range=[-lim, lim], row=1, col=2)
    fig.update_layout(height=520, template="plotly_white")
    return fig


def study_figure(res, metric: str, x, y, by, agg, values, labels: dict | None = None):
    """A study's metric as :func:`.study.plot_study` draws it: lines against ``x`` (one per
    ``by`` value, the min-max band shaded), a heat map of the mean over ``x`` and ``y``, or a
    histogram over every point; hover gives each value.

    Examples
    --------
    >>> import dcmg
    >>> from pathlib import Path
    >>> from dcmg.plotting import study_figure
    >>> _ = Path("tau.toml").write_text('''
    ... [study]
    ... name = "tau"
    ... case = "paper4"
    ... [[parameter]]
    ... path = "controller.tau_p"
    ... values = [1.0, 10.0, 100.0]
    ... [analysis]
    ... kind = "eig"
    ... ''')
    >>> res = dcmg.study("tau.toml", out="out/tau", serial=True)
    >>> fig = res.plot("max_real", x="controller.tau_p", interactive=True)   # draws study_figure
    >>> fig.data[0].type, len(fig.data[0].x)            # a line over the three values
    ('scatter', 3)
    >>> agg = res.aggregate("max_real")
    >>> hist = study_figure(res, "max_real", None, None, None, agg, res.results["max_real"])
    >>> hist.data[0].type                               # no parameter named: a histogram
    'histogram'
    """
    import plotly.graph_objects as go

    def lab(k):
        return (labels or {}).get(k, k)

    fig = go.Figure()
    name = res.info.get("name", "")
    if x is None and y is None:
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        fig.add_trace(go.Histogram(x=v, nbinsx=min(50, max(10, int(np.sqrt(v.size)))) if v.size
                                   else 10, name=metric))
        fig.update_layout(title=f"study {name}: {metric} over {v.size} points",
                          xaxis_title=lab(metric), yaxis_title="points")
    elif y is None:
        groups = [(None, agg)] if by is None else list(agg.groupby(level=0))
        xs_all, names = positions(agg.index.get_level_values(-1))
        where = dict(zip(agg.index.get_level_values(-1), xs_all, strict=True))
        for k, (key, g) in enumerate(groups):
            xs = np.array([where[v] for v in g.index.get_level_values(-1)], float)
            o = np.argsort(xs)
            col = rgb(f"C{k % 10}")
            label = "mean" if key is None else f"{by} = {tick_label(key)}"
            if (g["count"] > 1).any():
                band = np.concatenate([g["max"].to_numpy(float)[o], g["min"].to_numpy(float)[o][::-1]])
                fig.add_trace(go.Scatter(x=np.concatenate([xs[o], xs[o][::-1]]), y=band,
                                         fill="toself", fillcolor=col, opacity=0.15,
                                         line={"width": 0}, hoverinfo="skip", showlegend=False,
                                         legendgroup=label))
            fig.add_trace(go.Scatter(x=xs[o], y=g["mean"].to_numpy(float)[o], mode="lines+markers",
                                     name=label, legendgroup=label, line={"color": col}))
        if names is not None:
            fig.update_xaxes(tickvals=list(range(len(names))), ticktext=names)
        elif log_spaced(xs_all):
            fig.update_xaxes(type="log")
        fig.update_layout(title=f"study {name}: {metric} against {x}", xaxis_title=lab(x),
                          yaxis_title=lab(metric) + (" (mean; band: min-max)"
                                                     if (agg["count"] > 1).any() else ""),
                          showlegend=by is not None)
    else:
        mean = agg["mean"].unstack(level=-1).T.sort_index(axis=0).sort_index(axis=1)
        axes = []
        for vals in (list(mean.columns), list(mean.index)):
            _, nm, lg = cell_edges(vals)
            if nm is not None:                      # text values: cells 0, 1, ... named
                pos = np.arange(len(nm), dtype=float)
                ticks = (pos, nm)
            else:                                   # numbers: log-spaced ones on log10 cells
                v = np.asarray(vals, float)
                pos = np.log10(v) if lg else v
                k = np.unique(np.round(np.linspace(0, v.size - 1, min(v.size, 8))).astype(int))
                ticks = (pos[k], [tick_label(float(t)) for t in v[k]])
            axes.append((pos, [str(t) if nm is not None else tick_label(float(t)) for t in vals],
                         ticks))
        (xp, xl, xt), (yp, yl, yt) = axes
        real = np.dstack(np.meshgrid(np.array(xl, dtype=object), np.array(yl, dtype=object)))
        fig.add_trace(go.Heatmap(
            x=xp, y=yp, z=mean.to_numpy(float), customdata=real, colorscale="Viridis",
            colorbar={"title": lab(metric)},
            hovertemplate=f"{x} = %{{customdata[0]}}<br>{y} = %{{customdata[1]}}<br>{metric} = "
                          "%{z:.6g}<extra></extra>"))
        fig.update_xaxes(tickvals=list(xt[0]), ticktext=list(xt[1]), title_text=lab(x))
        fig.update_yaxes(tickvals=list(yt[0]), ticktext=list(yt[1]), title_text=lab(y))
        fig.update_layout(title=f"study {name}: {metric} over {x} and {y}")
    fig.update_layout(height=520, template="plotly_white")
    return fig
