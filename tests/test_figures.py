"""Figures that scale: many DGs get distinct colours and a key beside the data, every time-axis
panel has its time tick labels, and a panel whose data hardly vary says so."""

from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba

import dcmg
from dcmg.casefile import build_case
from dcmg.plotting import LEGEND_MAX, mark_negligible


@pytest.fixture(scope="module")
def many_dgs():
    """A generated feeder with 20 DGs, 3 s of its scenario."""
    case = build_case(dcmg.generate(buses=30, dgs=20, seed=1, t_end=3.0), "generated")
    return dcmg.simulate(case)


@pytest.fixture(scope="module")
def paper4_short():
    return dcmg.simulate(dcmg.load_case("paper4"), t_end=20.0)


def _unit_lines(ax, traj):
    """The lines of the units (one point per output time; the band and event lines have two)."""
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) == traj.t.size]


def _overlap(a, b) -> float:
    """Area of the intersection of two display-space bounding boxes."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(w, 0.0) * max(h, 0.0)


@pytest.mark.parametrize("which", ["dg_voltages", "dg_currents", "integration_errors",
                                   "bus_voltages"])
def test_many_units_have_distinct_colours_and_a_key_beside_the_data(many_dgs, which):
    fig = many_dgs.plot(which)
    ax = fig.axes[0]
    net = many_dgs.case.network
    n = net.n_bus if which == "bus_voltages" else net.n_dg
    assert n > LEGEND_MAX
    lines = _unit_lines(ax, many_dgs)
    assert len(lines) == n
    colours = {to_rgba(ln.get_color()) for ln in lines}
    assert len(colours) == n                       # no colour repeats
    fig.canvas.draw()
    leg = ax.get_legend()
    if leg is not None:                            # only the band, never one entry per unit
        assert len(leg.get_texts()) <= 2
        box, area = leg.get_window_extent(), ax.get_window_extent()
        assert box.width * box.height < 0.1 * area.width * area.height
    # the key is a colour bar outside the data area, one colour per unit
    bars = [a for a in fig.axes if a is not ax]
    assert len(bars) == 1
    cb = bars[0]
    assert _overlap(cb.get_window_extent(), ax.get_window_extent()) == 0
    assert ("DG number" if which != "bus_voltages" else "bus number") in cb.get_ylabel()
    ticks = [t for t in cb.get_yticks() if 1 <= t <= n]
    assert 2 <= len(ticks) <= 11 and all(float(t).is_integer() for t in ticks)
    plt.close(fig)


def test_a_few_dgs_keep_their_named_legend(paper4_short):
    fig = paper4_short.plot("dg_voltages")
    ax = fig.axes[0]
    names = paper4_short.case.network.dgs
    assert len(names) <= LEGEND_MAX and len(fig.axes) == 1    # no colour bar
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert all(any(t.startswith(d) for t in texts) for d in names)
    assert len({to_rgba(ln.get_color()) for ln in _unit_lines(ax, paper4_short)}) == len(names)
    plt.close(fig)


def _time_labels_visible(ax) -> int:
    return sum(1 for t in ax.get_xticklabels() if t.get_visible() and t.get_text())


@pytest.mark.parametrize("controllers", [["nested", "droop", "secondary"],
                                         ["nested", "predecessor", "droop", "secondary"]])
def test_every_panel_of_a_comparison_has_time_tick_labels(controllers):
    """Three controllers in two columns leave the top-right panel with none below it: a shared
    time axis hid its tick labels."""
    cmp = dcmg.compare(dcmg.load_case("paper4"), controllers, t_end=20.0)
    for q in ("dg_voltages", "dg_currents_pu", "bus_voltages"):
        fig = cmp.plot(q)
        fig.canvas.draw()
        panels = [ax for ax in fig.axes if ax.axison and ax.get_title()]
        assert len(panels) == len(controllers)
        for ax in panels:
            assert _time_labels_visible(ax) >= 3, (q, ax.get_title())
        plt.close(fig)


def test_every_panel_of_the_report_time_figures_has_time_tick_labels(paper4_short):
    from dcmg.paper.figures import fig4_simulations, fig6_ieee33

    fig = fig4_simulations({"4": paper4_short, "5": paper4_short, "pi": paper4_short})
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 9 and all(_time_labels_visible(ax) >= 3 for ax in panels)
    plt.close(fig)
    fig = fig6_ieee33(paper4_short)
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 3 and all(_time_labels_visible(ax) >= 3 for ax in panels)
    plt.close(fig)


def _note(ax):
    return [t for t in ax.texts if t.get_gid() == "negligible-variation"]


def test_a_negligible_variation_is_stated_not_magnified():
    fig, ax = plt.subplots()
    v = np.linspace(0.092840, 0.092848, 30)           # 8.6e-5 relative
    ax.plot(np.arange(30), v)
    assert mark_negligible(ax, v)
    fig.canvas.draw()
    assert ax.yaxis.get_major_formatter().get_offset() == ""       # no "+9.284e-2" offset
    lo, hi = ax.get_ylim()
    assert hi - lo >= 0.09 * v.max()                                # a meaningful range
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert len(set(labels)) == len(labels)                          # no repeated tick labels
    assert "negligible" in _note(ax)[0].get_text() and "0.09284" in _note(ax)[0].get_text()
    plt.close(fig)
    fig, ax = plt.subplots()                                        # a real change: untouched
    w = np.linspace(0.09, 0.1, 30)
    ax.plot(np.arange(30), w)
    assert not mark_negligible(ax, w) and not _note(ax)
    plt.close(fig)


def test_the_report_margins_figure_says_when_the_damping_hardly_changes():
    """Fig. 5's reading: a damping ratio that moves by 1e-4 of its value over the sweep gets the
    note; the decay rate, which changes by orders of magnitude, does not."""
    from dcmg.paper.figures import fig5_margins, sweep_damping

    tau = np.logspace(-1, 2, 25)
    zeta = 0.092840 + 8e-6 * np.linspace(0, 1, 25)           # the damping ratio of a pair
    wn = 1.0 / tau
    osc = -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2)
    ev = np.stack([osc, osc.conj(), -10.0 * np.ones(25)], axis=1)
    st = SimpleNamespace(values=tau, max_real=ev.real.max(axis=1), eigenvalues=ev)
    assert np.allclose(sweep_damping(st), zeta)
    fig = fig5_margins(st, 10.0)
    a1, a2 = fig.axes
    fig.canvas.draw()
    assert _note(a2) and not _note(a1)
    assert a2.yaxis.get_major_formatter().get_offset() == ""
    lo, hi = a2.get_ylim()
    assert lo < zeta.min() and hi > zeta.max() and hi - lo >= 0.09 * zeta.max()
    plt.close(fig)
