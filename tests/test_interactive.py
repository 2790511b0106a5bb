"""Interactive figures: the decimation keeps every bin's extremes and gaps (property-based), the
figures carry the run's own samples, a page carries plotly.js once and stays under its stated
size, the CLI writes the pages, and a headless Chromium draws them without a console error and
zooms into the run's data."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.cli import cli
from dcmg.plotting import BINS, decimate, page, page_limit, trajectory_figure
from dcmg.plotting.web import plotly_js

from .conftest import open_page

pytest.importorskip("plotly")


def _bins_of(t, bins):
    """Each sample's bin, written here from the definition (equal bins of [t0, t1], the last
    one closed)."""
    k = np.floor((t - t[0]) / (t[-1] - t[0]) * bins).astype(int)
    return np.minimum(k, bins - 1)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(30, 400), m=st.integers(1, 4), bins=st.integers(2, 7),
       seed=st.integers(0, 2**31 - 1), nan_frac=st.sampled_from([0.0, 0.05, 0.5]),
       repeats=st.booleans())
def test_decimation_keeps_each_bins_extremes_gaps_and_ends(n, m, bins, seed, nan_frac, repeats):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 10.0, n))
    if repeats:                       # event instants: a time twice (window end, next start)
        t[n // 3] = t[n // 3 - 1]
    Y = rng.normal(size=(n, m)).round(1)         # ties between samples too
    Y[rng.uniform(size=Y.shape) < nan_frac] = np.nan
    idx = decimate(t, Y, bins)
    assert len(idx) == m
    b = _bins_of(t, bins)
    for j in range(m):
        i = idx[j]
        assert np.all(np.diff(i) > 0) and i.min() >= 0 and i.max() < n
        if n <= 4 * bins:
            assert i.size == n
            continue
        assert i.size <= 5 * bins
        y = Y[:, j]
        for k in np.unique(b):
            whole = y[b == k]
            kept = y[i[b[i] == k]]
            fin, kfin = whole[np.isfinite(whole)], kept[np.isfinite(kept)]
            if fin.size:
                assert kfin.min() == fin.min() and kfin.max() == fin.max()
                on = np.flatnonzero((b == k) & np.isfinite(y))
                assert on[0] in i and on[-1] in i             # the bin's first and last sample
            if np.isnan(whole).any():
                assert np.isnan(kept).any()                   # a gap stays a gap


def test_few_samples_are_all_kept():
    t = np.linspace(0, 1, 50)
    assert [i.size for i in decimate(t, np.ones((50, 3)), bins=20)] == [50, 50, 50]


@pytest.fixture(scope="module")
def run4():
    """paper4, Scheme 4, the whole 400 s scenario: more output times than 4 * BINS."""
    tr = dcmg.simulate(dcmg.load_case("paper4", scheme="4"))
    assert tr.t.size > 4 * BINS
    return tr


def test_trajectory_figure_draws_the_runs_own_samples_with_gaps(run4):
    from dcmg.plotting import panel_series, trajectory_panels

    fig = trajectory_figure(run4)
    keys = trajectory_panels(run4)
    assert "integration_errors" in keys and len(keys) == 5
    n_dg = run4.case.network.n_dg
    traces = list(fig.data)
    assert len(traces) == 4 * n_dg + run4.case.network.n_bus
    k = 0
    for key in keys:
        Y, names, _, _ = panel_series(run4, key)
        for j, name in enumerate(names):
            tr = traces[k]
            k += 1
            assert tr.name == name
            x, y = np.asarray(tr.x, float), np.asarray(tr.y, float)
            pos = np.searchsorted(run4.t, x)
            assert np.all(run4.t[pos] == x)            # sample times of the run
            ref = Y[:, j]
            # at a repeated time (an event) either sample may be the one drawn
            ok = (np.isclose(y, ref[pos].astype(np.float32), rtol=0, atol=0, equal_nan=True)
                  | np.isclose(y, ref[np.minimum(pos + 1, ref.size - 1)].astype(np.float32),
                               rtol=0, atol=0, equal_nan=True))
            assert ok.all(), (key, name)
            fin = np.isfinite(ref)
            assert np.nanmax(y) == np.float32(ref[fin].max())   # the peak is drawn
            assert np.nanmin(y) == np.float32(ref[fin].min())
            if not fin.all():                                   # DG1 is out for 150-220 s
                assert np.isnan(y).any()
    # a legend entry per unit, toggling it in every panel
    shown = [t.name for t in traces if t.showlegend]
    assert shown == list(run4.case.network.dgs) + list(run4.case.network.buses)


def test_a_page_carries_plotly_js_once_and_stays_under_its_limit(run4, tmp_path):
    figs = [trajectory_figure(run4), trajectory_figure(run4, panels=["bus_voltages"])]
    html = page(figs, "two figures")
    js = plotly_js()
    assert html.count(js[:200]) == 1 and len(js) > 1_000_000
    assert html.count("class=\"plotly-graph-div\"") == 2
    n_series = sum(len(f.data) for f in figs)
    assert len(html.encode()) <= page_limit(n_series)
    assert "cdn" not in html.split(js[:200])[0].lower()        # nothing fetched: works offline


def test_many_units_are_drawn_as_their_envelope():
    """A panel of more than UNITS_MAX units draws their min, mean and max at each time."""
    from dcmg.casefile import build_case
    from dcmg.plotting import UNITS_MAX

    case = build_case(dcmg.generate(UNITS_MAX + 20, 6, seed=3, t_end=3.0))
    tr = dcmg.simulate(case, t_end=1.0)
    fig = trajectory_figure(tr, panels=["bus_voltages"])
    names = [t.name for t in fig.data]
    assert len(names) == 3 and names[0].startswith("min over")
    lo, hi = np.asarray(fig.data[0].y, float), np.asarray(fig.data[2].y, float)
    V = tr.V_N
    assert np.nanmin(lo) == np.float32(np.nanmin(V)) and np.nanmax(hi) == np.float32(np.nanmax(V))


def test_cli_writes_the_interactive_pages(tmp_path):
    r = CliRunner().invoke(cli, ["simulate", "paper4", "-s", "4", "--t-end", "30", "--no-figures",
                                 "--interactive", "--out", str(tmp_path / "sim")])
    assert r.exit_code == 0, r.output
    assert "trajectory.html" in r.output and (tmp_path / "sim" / "trajectory.html").stat().st_size
    r = CliRunner().invoke(cli, ["eig", "paper4", "--interactive"])
    assert r.exit_code == 2 and "--sweep" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["eig", "paper4", "-s", "4", "--sweep",
                                 "controller.tau_p=1:10:4:log", "--interactive", "--out",
                                 str(tmp_path / "eig")])
    assert r.exit_code == 0, r.output
    html = (tmp_path / "eig" / "sweep_loci.html").read_text()
    assert html.count("class=\"plotly-graph-div\"") == 1
    r = CliRunner().invoke(cli, ["compare", "paper4", "-s", "4", "-c", "nested,droop",
                                 "--t-end", "20", "--no-figures", "--interactive", "--out",
                                 str(tmp_path / "cmp")])
    assert r.exit_code == 0, r.output
    from dcmg.plotting import COMPARE_QUANTITIES

    html = (tmp_path / "cmp" / "comparison.html").read_text()
    assert html.count("class=\"plotly-graph-div\"") == len(COMPARE_QUANTITIES)


def test_a_zoom_in_chromium_shows_the_runs_data(run4, tmp_path, browser):
    """A mouse drag on the DG-voltage panel zooms its time axis; the samples drawn inside the
    zoom are the run's, and each whole bin inside it has the run's extremes."""
    run4.save(tmp_path / "sim", figures=False, interactive=True)
    pg, errors = open_page(browser, tmp_path / "sim" / "trajectory.html")
    assert pg.evaluate("document.body.getAttribute('data-plots')") == "1/1"
    box = pg.locator(".plotly-graph-div .nsewdrag").first.bounding_box()
    y0 = box["y"] + box["height"] / 2
    pg.mouse.move(box["x"] + 0.36 * box["width"], y0)
    pg.mouse.down()
    pg.mouse.move(box["x"] + 0.40 * box["width"], y0 + 2, steps=8)
    pg.mouse.move(box["x"] + 0.44 * box["width"], y0 + 3, steps=8)
    pg.mouse.up()
    pg.wait_for_timeout(500)
    lo, hi = pg.evaluate("document.querySelector('.plotly-graph-div').layout.xaxis.range")
    t0, t1 = float(run4.t[0]), float(run4.t[-1])
    assert t0 + 0.2 * (t1 - t0) < lo < hi < t0 + 0.6 * (t1 - t0)     # a zoom of the drag
    # the figure's own data (plotly.js decodes the page's base64 arrays into typed arrays)
    drawn = pg.evaluate("""() => document.querySelector('.plotly-graph-div').data
        .filter(d => d.xaxis === undefined || d.xaxis === 'x')
        .map(d => [d.name, Array.from(d.x._inputArray || d.x),
                   Array.from(d.y._inputArray || d.y, v => v === null ? NaN : v)])""")
    assert not errors, errors
    on = run4.dg_on
    names = list(run4.case.network.dgs)
    edges = np.linspace(t0, t1, BINS + 1)
    inside = (edges >= lo) & (edges <= hi)
    a, b = edges[inside][0], edges[inside][-1]           # the whole bins inside the zoom
    assert b > a
    for name, x, y in drawn[:len(names)]:
        j = names.index(name)
        x, y = np.asarray(x, float), np.asarray(y, float)
        ref = np.where(on[:, j], run4.u[:, j], np.nan)
        sel = (x >= lo) & (x <= hi)
        assert sel.sum() > 10
        pos = np.searchsorted(run4.t, x[sel])
        assert np.all(run4.t[pos] == x[sel])             # the run's sample times
        yr = ref[pos].astype(np.float32)
        y2 = ref[np.minimum(pos + 1, ref.size - 1)].astype(np.float32)
        assert np.all((y[sel] == yr) | (y[sel] == y2) | (np.isnan(y[sel]) & np.isnan(yr)))
        rin = (run4.t >= a) & (run4.t < b) & np.isfinite(ref)
        din = (x >= a) & (x < b) & np.isfinite(y)
        if rin.any():
            assert np.float32(ref[rin].max()) == y[din].max()
            assert np.float32(ref[rin].min()) == y[din].min()
    pg.close()


def test_the_other_pages_open_without_console_errors(tmp_path, browser):
    sw = dcmg.sweep(dcmg.load_case("paper4", scheme="4"), "controller.tau_p",
                    np.geomspace(1, 10, 4))
    sw.save(tmp_path / "eig", interactive=True)
    cmp = dcmg.compare(dcmg.load_case("paper4", scheme="4"), ["nested", "droop"], t_end=20.0)
    cmp.save(tmp_path / "cmp", figures=False, interactive=True)
    for path, n in ((tmp_path / "eig" / "sweep_loci.html", 1),
                    (tmp_path / "cmp" / "comparison.html", 5)):
        pg, errors = open_page(browser, path)
        assert pg.evaluate("document.body.getAttribute('data-plots')") == f"{n}/{n}"
        assert not errors, (path.name, errors)
        assert pg.evaluate("document.body.getAttribute('data-errors')") is None
        pg.close()
