"""Figures of studies: a metric against one or two parameters, by group."""

from __future__ import annotations

import numpy as np

from .style import mark_negligible, plt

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
        xs_all, names = positions(agg.index.get_level_values(-1))
        where = dict(zip(agg.index.get_level_values(-1), xs_all, strict=True))
        for key, g in groups:
            xs = np.array([where[v] for v in g.index.get_level_values(-1)], float)
            order = np.argsort(xs)
            line, = ax.plot(xs[order], g["mean"].to_numpy(float)[order], "o-", ms=3, lw=1.1,
                            label=None if key is None else f"{by} = {tick_label(key)}")
            if (g["count"] > 1).any():
                ax.fill_between(xs[order], g["min"].to_numpy(float)[order],
                                g["max"].to_numpy(float)[order], color=line.get_color(),
                                alpha=0.15, lw=0)
        if names is not None:
            _index_ticks(ax.xaxis, names)
        elif log_spaced(xs_all):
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
        xe, xnames, xlog = cell_edges(X)
        ye, ynames, ylog = cell_edges(Y)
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


def log_spaced(xs) -> bool:
    xs = np.asarray(xs, float)
    return bool(xs.size and xs.min() > 0 and xs.max() / xs.min() > 50)


def cell_edges(values) -> tuple[np.ndarray, list | None, bool]:
    """Edges of heat-map cells centred on parameter values (midway between neighbours, in log
    space when the values are positive and span more than a factor 50), or on 0, 1, ... for text
    values (with their names); and whether the axis is logarithmic."""
    xs, names = positions(values)
    if names is not None:
        return np.arange(len(names) + 1) - 0.5, names, False
    xs = np.sort(xs)
    log = log_spaced(xs)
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



def tick_label(v) -> str:
    return f"{v:.3g}" if isinstance(v, int | float | np.number) and not isinstance(v, bool) else str(v)


def positions(values) -> tuple[np.ndarray, list | None]:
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
