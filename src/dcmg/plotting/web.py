"""Interactive figures (plotly): the decimation that keeps every peak, the traces built from it,
and pages that carry plotly.js once however many figures they hold.

A page works offline: plotly.js is written into it from the installed plotly package, never
fetched. Long time series are decimated for display per bin of
the time axis (:data:`BINS` bins, about one per pixel of a wide figure): each bin keeps its first
and last sample, its minimum and its maximum (the "M4" rule) and its first gap, so that the drawn
line has the same extremes in every bin as the run, and a zoom shows the run's own samples.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

__all__ = ["BINS", "LAZY_SCRIPT", "PAGE_OVERHEAD", "UNITS_MAX", "decimate", "figure_div", "lazy_figure",
           "page", "page_limit",
           "plotly_js", "rgb", "time_traces", "write_page"]

#: bins of the time axis a trace is decimated to: about one per pixel of a figure on a wide screen
BINS = 1200
#: panels with more units than this draw the units' minimum, mean and maximum at each time
#: instead of one trace per unit (a 3,000-bus feeder would otherwise write 3,000 traces)
UNITS_MAX = 60
#: bytes a page may hold besides plotly.js and its series (titles, layout, scripts)
PAGE_OVERHEAD = 300_000


def page_limit(n_series: int = 0, bins: int = BINS, n_points: int = 0) -> int:
    """The stated size limit of a page of :func:`write_page` [bytes]: plotly.js (about 4.8 MB),
    :data:`PAGE_OVERHEAD`, per time series at most ``5 * bins`` samples of a float64 time and a
    float32 value, base64-encoded (16 bytes a sample: 96 kB a series at 1,200 bins), and per
    marker of a scatter (``n_points``: an eigenvalue in each panel of a sweep) four float64
    values, base64-encoded (43 bytes).

    Examples
    --------
    >>> from dcmg.plotting import BINS, page_limit
    >>> page_limit(5) - page_limit(4) == 5 * BINS * 16   # bytes one more series may add
    True
    >>> page_limit(1, bins=100) < page_limit(1)          # fewer bins, a smaller page
    True
    """
    return len(plotly_js()) + PAGE_OVERHEAD + n_series * 5 * bins * 16 + n_points * 43


def decimate(t, Y, bins: int = BINS) -> list[np.ndarray]:
    """The samples of each column of ``Y`` (over the nondecreasing times ``t``) to draw: per bin
    of ``bins`` equal bins of ``[t[0], t[-1]]``, the first and the last finite sample, the first
    minimum, the first maximum and the first non-finite sample (a gap: a bin with gaps draws at
    least one), in time order. Returns
    one index array per column; every sample when there are at most ``4 * bins``.

    Examples
    --------
    >>> import numpy as np
    >>> from dcmg.plotting import decimate
    >>> t = np.linspace(0.0, 100.0, 200_001)
    >>> y = np.sin(t)
    >>> y[123_457] = 5.0                                 # a one-sample spike
    >>> y[1_000:2_000] = np.nan                          # a gap
    >>> idx, = decimate(t, y, bins=100)
    >>> len(idx) <= 5 * 100, bool((np.diff(idx) > 0).all())   # at most 5 a bin, in time order
    (True, True)
    >>> float(y[idx][np.isfinite(y[idx])].max()), bool(np.isnan(y[idx]).any())   # both kept
    (5.0, True)
    >>> int(idx[0]), int(idx[-1])                        # the first and the last sample
    (0, 200000)
    >>> len(decimate(t[:400], y[:400], bins=100)[0])     # at most 4 bins' worth: every sample
    400
    """
    t = np.asarray(t, float)
    Y = np.asarray(Y, float)
    Y = Y[:, None] if Y.ndim == 1 else Y
    n, m = Y.shape
    if m == 0:
        return []
    if n <= 4 * bins or t[-1] <= t[0]:
        return [np.arange(n) for _ in range(m)]
    starts = np.unique(np.searchsorted(t, np.linspace(t[0], t[-1], bins + 1)[:-1]))
    starts = starts[starts < n]
    rows = np.broadcast_to(np.arange(n)[:, None], (n, m))
    fin = np.isfinite(Y)
    of_bin = np.repeat(np.arange(starts.size), np.diff(np.append(starts, n)))
    lo = np.minimum.reduceat(np.where(fin, Y, np.inf), starts, axis=0)
    hi = np.maximum.reduceat(np.where(fin, Y, -np.inf), starts, axis=0)

    def first(mask):
        return np.minimum.reduceat(np.where(mask, rows, n), starts, axis=0)

    cand = np.concatenate([first(fin), np.maximum.reduceat(np.where(fin, rows, -1), starts, axis=0),
                           first(fin & (Y == lo[of_bin])), first(fin & (Y == hi[of_bin])),
                           first(~fin)])
    col = np.broadcast_to(np.arange(m), cand.shape)
    ok = (cand >= 0) & (cand < n)
    key = np.unique(col[ok].astype(np.int64) * n + cand[ok])
    c, r = np.divmod(key, n)
    return np.split(r, np.searchsorted(c, np.arange(1, m)))


def rgb(color) -> str:
    """A matplotlib colour as ``#rrggbb``."""
    from matplotlib.colors import to_hex

    return to_hex(color)


def time_traces(t, Y, names, colors, bins: int = BINS, dash: str | None = None,
                group: str = "", show: bool = True, unit: str = "") -> list:
    """Plotly line traces of the columns of ``Y`` over ``t``, decimated (:func:`decimate`),
    non-finite values drawn as gaps, in float32 (the page's data); ``group`` ties a unit's traces
    across panels (one legend entry toggles them all)."""
    import plotly.graph_objects as go

    Y = np.asarray(Y, float)
    Y = Y[:, None] if Y.ndim == 1 else Y
    idx = decimate(t, Y, bins)
    t = np.asarray(t, float)
    out = []
    for k, (name, col) in enumerate(zip(names, colors, strict=True)):
        i = idx[k]
        out.append(go.Scatter(
            x=t[i], y=Y[i, k].astype(np.float32), mode="lines", name=name,
            legendgroup=(group or "") + name, showlegend=show,
            line={"color": rgb(col), "width": 1.2, "simplify": False,   # every kept sample drawn
                  **({"dash": dash} if dash else {})},
            hovertemplate=f"{html.escape(name)}<br>t = %{{x:.6g}} s<br>%{{y:.6g}} {unit}"
                          "<extra></extra>"))
    return out


def plotly_js() -> str:
    """The installed plotly.js, minified (about 4.8 MB)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


#: records script errors and marks the page once every figure has been drawn (the tests read it)
_SCRIPT = """<script>
window.addEventListener('error',function(e){document.body.setAttribute('data-errors',
 (document.body.getAttribute('data-errors')||'')+e.message+';');});
window.addEventListener('load',function(){var g=document.querySelectorAll('.plotly-graph-div'),ok=0;
 for(var i=0;i<g.length;i++){if(g[i]._fullLayout){ok++;}}
 document.body.setAttribute('data-plots',ok+'/'+g.length);});
</script>"""

_CSS = ("body{font-family:system-ui,Segoe UI,Helvetica,Arial,sans-serif;max-width:1280px;"
        "margin:1.5em auto;padding:0 1em;color:#222}h1{font-size:1.4em}"
        "p.note{font-size:.85em;color:#444}")


def figure_div(fig, div_id: str) -> str:
    """One figure as a ``<div>`` and the script that draws it (plotly.js not included)."""
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id,
                       config={"displaylogo": False, "responsive": True})


#: draws a lazy figure (:func:`lazy_figure`) the first time its ``<details>`` opens, and marks
#: the body with the count of lazy figures drawn (``data-lazy-drawn``) for the tests
LAZY_SCRIPT = """<script>
document.addEventListener('toggle',function(e){var d=e.target;
 if(!d.open||!d.dataset||!d.dataset.plot||d.dataset.drawn){return;}
 var f=JSON.parse(document.getElementById(d.dataset.plot+'-json').textContent);
 Plotly.newPlot(document.getElementById(d.dataset.plot),f.data,f.layout,
  {displaylogo:false,responsive:true}).then(function(){d.dataset.drawn='1';
  var b=document.body;b.setAttribute('data-lazy-drawn',
   (parseInt(b.getAttribute('data-lazy-drawn')||'0')+1).toString());});},true);
</script>"""


def lazy_figure(fig, div_id: str, summary: str) -> str:
    """A figure inside a closed ``<details>``, drawn by :data:`LAZY_SCRIPT` when it first opens
    (a page of many figures opens at once; plotly.js must be on the page)."""
    js = fig.to_json().replace("</", "<\\/")
    return (f"<details class='interactive' data-plot='{div_id}'><summary>{html.escape(summary)}"
            f"</summary><div id='{div_id}' class='lazy-plot'></div>"
            f"<script type='application/json' id='{div_id}-json'>{js}</script></details>")


def page(figures, title: str, note: str = "") -> str:
    """An HTML page of plotly ``figures`` with plotly.js written in once and the page's error and
    drawing marks."""
    js = f"<script type='text/javascript'>{plotly_js()}</script>"
    divs = "\n".join(figure_div(f, f"figure-{k}") for k, f in enumerate(figures))
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style>{_SCRIPT}{js}</head><body>"
            f"<h1>{html.escape(title)}</h1>"
            + (f"<p class='note'>{html.escape(note)}</p>" if note else "") + divs
            + "</body></html>")


def write_page(path: str | Path, figures, title: str, note: str = "") -> Path:
    """Write :func:`page` to ``path`` atomically, plotly.js inside (the page works offline).

    Examples
    --------
    >>> import dcmg
    >>> from dcmg.plotting import page_limit, trajectory_figure, write_page
    >>> traj = dcmg.simulate(dcmg.load_case("paper4", scheme="4"), t_end=20.0)
    >>> figs = [trajectory_figure(traj, panels=["dg_voltages"]),
    ...         trajectory_figure(traj, panels=["bus_voltages"])]
    >>> page = write_page("run.html", figs, "paper4, the first 20 s", note="DG and bus voltages")
    >>> page.name, page.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    ('run.html', True)
    >>> n_series = sum(len(f.data) for f in figs)       # 4 DGs and 4 buses
    >>> n_series, page.stat().st_size <= page_limit(n_series)
    (8, True)
    """
    from ..io import write_text

    return write_text(Path(path), page(list(figures), title, note))
