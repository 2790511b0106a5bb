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


def _drawn_is_a_sample(t, ref, x, y):
    """Whether each drawn point (x, y) is a sample of the series ``ref`` over ``t`` (value in
    float32; at a repeated time, an event's two samples, either of them)."""
    pos = np.searchsorted(t, x)
    ok = t[np.minimum(pos, t.size - 1)] == x
    same = ref[pos].astype(np.float32)
    nxt = np.minimum(pos + 1, t.size - 1)
    twin = (t[nxt] == x) & (nxt != pos)
    match = (y == same) | (np.isnan(y) & np.isnan(same))
    match |= twin & ((y == ref[nxt].astype(np.float32))
                     | (np.isnan(y) & np.isnan(ref[nxt])))
    return ok & match


def test_a_shifted_series_is_not_taken_for_the_run():
    """The check above fails when the drawn values are the next samples' (it must be able to)."""
    t = np.arange(10.0)
    ref = np.arange(10.0) ** 2
    assert _drawn_is_a_sample(t, ref, t[:-1], ref[:-1].astype(np.float32)).all()
    assert not _drawn_is_a_sample(t, ref, t[:-1], ref[1:].astype(np.float32)).any()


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
            ref = Y[:, j]
            assert np.all(_drawn_is_a_sample(run4.t, ref, x, y)), (key, name)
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


def test_many_averaged_converters_are_drawn_as_their_envelope_too():
    """More than UNITS_MAX averaged converters: their outputs v_C are drawn as an envelope as
    well, not one trace (and one legend entry) each."""
    from dcmg.casefile import build_case
    from dcmg.plotting import UNITS_MAX

    raw = dcmg.generate(UNITS_MAX + 60, UNITS_MAX + 10, seed=3, t_end=3.0, V_n=48.0)
    tr = dcmg.simulate(dcmg.with_converter(build_case(raw), f_v=30.0), t_end=3.0)
    fig = trajectory_figure(tr, panels=["dg_voltages"])
    assert len(fig.data) == 6
    vo = tr.output_voltage
    hi = np.asarray(fig.data[5].y, float)
    assert fig.data[5].name.startswith("max over") and "converter" in fig.data[5].name
    assert np.nanmax(hi) == np.float32(np.nanmax(vo))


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
    """A mouse drag on the DG-voltage panel zooms its time axis. What Chromium then draws (the
    vertices of each DG's line in the zoomed panel, read back from the SVG and converted to data
    by the axes) lies on the run's samples, and over each whole bin inside the zoom it reaches
    the run's extremes, within a pixel."""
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
    pg.wait_for_timeout(800)
    t0, t1 = float(run4.t[0]), float(run4.t[-1])
    drawn = pg.evaluate("""() => {
      const g = document.querySelector('.plotly-graph-div');
      const xa = g._fullLayout.xaxis, ya = g._fullLayout.yaxis;
      const out = [];
      g.querySelectorAll('.subplot.xy .scatterlayer .trace').forEach((tr, k) => {
        const d = g._fullData[k];
        if (!d || (d.xaxis || 'x') !== 'x') { return; }
        const path = tr.querySelector('path.js-line');
        const pts = [];
        if (path) {
          for (const seg of (path.getAttribute('d') || '').split(/[ML]/)) {
            if (!seg) { continue; }
            const [px, py] = seg.split(',').map(Number);
            pts.push([xa.p2d(px), ya.p2d(py)]);
          }
        }
        out.push([d.name, pts]);
      });
      return {range: xa.range, yrange: ya.range, height: ya._length, width: xa._length,
              traces: out};
    }""")
    assert not errors, errors
    lo, hi = drawn["range"]
    assert t0 + 0.2 * (t1 - t0) < lo < hi < t0 + 0.6 * (t1 - t0)     # a zoom of the drag
    dx = (hi - lo) / drawn["width"]                                  # a pixel in data units
    dy = (drawn["yrange"][1] - drawn["yrange"][0]) / drawn["height"]
    names = list(run4.case.network.dgs)
    edges = np.linspace(t0, t1, BINS + 1)
    whole = edges[(edges >= lo) & (edges <= hi)]
    assert whole.size >= 3
    checked = 0
    for name, pts in drawn["traces"][:len(names)]:
        j = names.index(name)
        ref = np.where(run4.dg_on[:, j], run4.u[:, j], np.nan)
        P = np.asarray(pts, float).reshape(-1, 2)
        P = P[(P[:, 0] >= lo) & (P[:, 0] <= hi)]
        if P.shape[0] < 5:
            continue                                     # this DG is out here (a gap)
        checked += 1
        k = np.clip(np.searchsorted(run4.t, P[:, 0]), 1, run4.t.size - 1)
        near = np.minimum(np.abs(run4.t[k] - P[:, 0]), np.abs(run4.t[k - 1] - P[:, 0]))
        assert near.max() <= 1.5 * dx                    # at the run's sample times
        for a, b in zip(whole[:-1], whole[1:], strict=True):
            rin = (run4.t >= a) & (run4.t < b) & np.isfinite(ref)
            din = (P[:, 0] >= a - 0.5 * dx) & (P[:, 0] < b + 0.5 * dx)
            if rin.any() and din.any():                  # the bin's extremes are drawn
                assert abs(P[din, 1].max() - ref[rin].max()) <= 1.5 * dy + 1e-9
                assert abs(P[din, 1].min() - ref[rin].min()) <= 1.5 * dy + 1e-9
    assert checked >= 2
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


@pytest.fixture(scope="module")
def tau_study(tmp_path_factory):
    """A small eigenvalue study: tau_p log-spaced (4 values) by tau_d linear (3 values)."""
    d = tmp_path_factory.mktemp("study")
    (d / "s.toml").write_text("""
[study]
name = "tau-small"
case = "paper4"
scheme = "4"
[[parameter]]
path = "controller.tau_p"
range = [0.1, 100.0, 4]
log = true
[[parameter]]
path = "controller.tau_d"
range = [1.0, 10.0, 3]
[analysis]
kind = "eig"
""")
    return dcmg.study(d / "s.toml", out=d / "out", serial=True)


def test_study_heat_map_shows_the_parameter_values_not_their_logarithms(tau_study):
    res = tau_study
    px, py = "controller.tau_p", "controller.tau_d"
    fig = res.plot("max_real", x=px, y=py, interactive=True)
    hm = fig.data[0]
    mean = res.aggregate("max_real", px, py)["mean"].unstack(level=-1).T
    mean = mean.sort_index(axis=0).sort_index(axis=1)
    assert np.allclose(np.asarray(hm.z, float), mean.to_numpy(float), equal_nan=True)
    taus = np.asarray(mean.columns, float)
    assert np.allclose(np.asarray(hm.x, float), np.log10(taus))       # log-spaced cells
    cd = np.asarray(hm.customdata, dtype=object)
    assert [float(v) for v in cd[0, :, 0]] == pytest.approx(list(taus), rel=1e-3)  # hover: values
    assert [float(v) for v in cd[:, 0, 1]] == pytest.approx(list(mean.index), rel=1e-3)
    labels = [float(v) for v in fig.layout.xaxis.ticktext]
    assert min(labels) == pytest.approx(taus.min(), rel=1e-3)          # ticks: values too
    assert np.allclose(np.asarray(hm.y, float), np.asarray(mean.index, float))   # linear axis


def test_study_lines_and_histogram_draw_the_aggregates(tau_study, tmp_path):
    res = tau_study
    px, py = "controller.tau_p", "controller.tau_d"
    fig = res.plot("max_real", x=px, by=py, interactive=True)
    agg = res.aggregate("max_real", px, by=py)
    lines = [t for t in fig.data if t.mode == "lines+markers"]
    assert len(lines) == agg.index.get_level_values(0).nunique()
    for t, (_, g) in zip(lines, agg.groupby(level=0), strict=True):
        order = np.argsort(g.index.get_level_values(-1).to_numpy(float))
        assert np.allclose(np.asarray(t.y, float), g["mean"].to_numpy(float)[order])
    assert fig.layout.xaxis.type == "log"
    hist = res.plot("max_real", interactive=True).data[0]
    ok = res.results["status"] == "ok"
    assert np.asarray(hist.x).size == int(np.isfinite(res.results.loc[ok, "max_real"]).sum())
    r = CliRunner().invoke(cli, ["study-plot", str(res.root), "max_real", "--x", px, "--y", py,
                                 "--interactive", "--out", str(tmp_path / "heat.png")])
    assert r.exit_code == 0, r.output
    page = tmp_path / "heat.html"
    assert page.exists() and page.stat().st_size <= page_limit()


def test_sweep_and_comparison_pages_stay_under_their_stated_limit(tmp_path):
    sw = dcmg.sweep(dcmg.load_case("paper4", scheme="4"), "controller.tau_p",
                    np.geomspace(1, 100, 40))
    paths = sw.save(tmp_path / "eig", interactive=True)
    page = next(p for p in paths if p.name == "sweep_loci.html")
    assert page.stat().st_size <= page_limit(n_points=2 * sw.eigenvalues.size)
    cmp = dcmg.compare(dcmg.load_case("paper4", scheme="4"), ["nested", "droop", "secondary"])
    from dcmg.plotting import COMPARE_QUANTITIES

    n = sum(len(cmp.plot(q, interactive=True).data) for q in COMPARE_QUANTITIES)
    paths = cmp.save(tmp_path / "cmp", figures=False, interactive=True)
    page = next(p for p in paths if p.name == "comparison.html")
    assert page.stat().st_size <= page_limit(n)
