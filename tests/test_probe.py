"""The global-stability probe: the box, the held states and conserved sums, the rate fit, and the
probe's rate against the linearization (an independent computation: eigenvalues, not time steps)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.analysis.probe import DEFAULT_BOX, fit_rate, initial_states, state_scales
from dcmg.errors import InputError
from dcmg.model import Layout, Model
from dcmg.model.events import normal_operation

from .conftest import case_of, grid_raw


@pytest.fixture(scope="module")
def scheme5():
    return dcmg.load_case("paper4", scheme="5")


def test_initial_states_fill_the_box_and_keep_held_states(scheme5):
    eq = dcmg.equilibrium(scheme5)
    Y = initial_states(scheme5, eq.y, 400, DEFAULT_BOX, seed=1)
    lay = Layout.of(scheme5.network, scheme5.controller)
    s = state_scales(scheme5)
    dev = (Y - eq.y) / s
    for block, group in (("I_G", "I"), ("I_E", "I"), ("V_N", "V"), ("v", "v"),
                         ("lambda", "lambda"), ("zeta", "zeta")):
        d = dev[:, lay.slice(block)]
        r = DEFAULT_BOX[group]
        assert np.all(np.abs(d) <= r + 1e-12)
        assert np.abs(d).max() > 0.9 * r          # the draws reach the box's edges
    # the scales are the documented ones
    assert np.allclose(s[lay.I_G], scheme5.network.I_rated)
    assert np.allclose(s[lay.V_N], scheme5.controller.V_n)
    assert np.allclose(s[lay.v], scheme5.controller.D)
    # the same seed gives the same states, another seed others
    assert np.array_equal(Y, initial_states(scheme5, eq.y, 400, DEFAULT_BOX, seed=1))
    assert not np.allclose(Y, initial_states(scheme5, eq.y, 400, DEFAULT_BOX, seed=2))


def test_conserved_sums_are_projected_back():
    # droop with distributed secondary control conserves linear sums of its states, so the
    # equilibrium a sample reaches is the one with the sums its start has: the draws keep the
    # equilibrium's sums
    raw = grid_raw(5, [(0, 1), (1, 2), (2, 3), (3, 4)], [0, 2, 4],
                   controller={"type": "secondary"}, seed=3)
    case = case_of(raw)
    m = Model(case.network, case.controller, normal_operation(case))
    assert m.invariants, "the predecessor should declare its conserved sum"
    eq = dcmg.equilibrium(case)
    Y = initial_states(case, eq.y, 50, DEFAULT_BOX, seed=0)
    for _, cols, w in m.invariants:
        dev = (Y - eq.y)
        sums = np.zeros(len(Y))
        for c, wk in zip(cols, w, strict=True):     # repeated columns add up
            sums += wk * dev[:, c]
        assert np.allclose(sums, 0.0, atol=1e-10)
    assert np.abs(Y - eq.y).max() > 0.1              # and the draws are not all projected away
    held = m.held
    assert np.all(Y[:, held] == eq.y[held])
    # so every sample reaches that equilibrium
    pr = dcmg.probe(case, samples=3, seed=5)
    assert pr.reached.all() and pr.certificate is None      # the certificate does not apply


@settings(max_examples=30, deadline=None)
@given(rate=st.floats(1e-6, 1e3), peak=st.floats(1.0, 1e3), d0=st.floats(1e-2, 10.0))
def test_fit_rate_recovers_an_exponential_after_a_transient(rate, peak, d0):
    # rise to a peak, then decay at `rate`: the fit sees the tail only
    t = np.concatenate([[0.0], np.geomspace(1e-4, 40.0 / rate, 400)])
    tp = 1.0 / rate
    d = np.where(t < tp, d0 + (peak - d0) * t / tp, peak * np.exp(-rate * (t - tp)))
    got = fit_rate(t, d, floor=1e-12)
    assert got == pytest.approx(rate, rel=1e-6)


def test_fit_rate_nan_when_nothing_decays():
    t = np.linspace(0, 10, 50)
    assert np.isnan(fit_rate(t, np.ones_like(t), 1e-9))
    assert np.isnan(fit_rate(t, np.exp(t), 1e-9))


def test_probe_reaches_the_equilibrium_at_the_linear_rate(scheme5):
    pr = dcmg.probe(scheme5, samples=3, seed=4, certificate=False)
    m = pr.metrics()
    lin = dcmg.eig(scheme5)
    # the reached rule is the documented one, on the recorded distances
    assert np.array_equal(pr.reached, pr.distance[:, -1] <= pr.reach_tol)
    assert m["reached"] == 3 and m["failed"] == 0
    # the tail decays at the slowest mode's rate, computed from the eigenvalues
    assert m["rate_median"] == pytest.approx(-lin.max_real, rel=0.1)
    # the recorded start is the drawn state
    s = state_scales(scheme5)
    mv = ~Model(scheme5.network, scheme5.controller, normal_operation(scheme5)).held
    d0 = np.sqrt(np.mean(((pr.initial[:, mv] - pr.y_eq[mv]) / s[mv]) ** 2, axis=1))
    assert np.allclose(pr.distance[:, 0], d0, rtol=1e-9)
    df = pr.to_frame()
    assert list(df.index) == [0, 1, 2] and df["reached"].all()


def test_probe_too_short_does_not_reach(scheme5):
    pr = dcmg.probe(scheme5, samples=2, t_end=1.0, certificate=False)
    assert not pr.reached.any()
    assert pr.metrics()["fraction_reached"] == 0.0


def test_probe_rejects_bad_input(scheme5):
    with pytest.raises(InputError, match="box.Q"):
        dcmg.probe(scheme5, box={"Q": 1.0})
    with pytest.raises(InputError, match="samples"):
        dcmg.probe(scheme5, samples=0)
    with pytest.raises(InputError, match="reach_tol"):
        dcmg.probe(scheme5, reach_tol=2.0)
    with pytest.raises(InputError, match="seed"):
        dcmg.probe(scheme5, seed=-1)


def test_simulate_from_a_given_state(scheme5):
    lay = Layout.of(scheme5.network, scheme5.controller)
    eq = dcmg.equilibrium(scheme5)
    run = scheme5.replace(scenario=dcmg.model.events.Scenario(t_end=1.0, events=()))
    tr = dcmg.simulate(run, t_eval=[0.0, 1.0], y0=eq.y)
    assert np.allclose(tr.y[0], eq.y)
    assert np.allclose(tr.y[-1], eq.y, atol=1e-5)   # the equilibrium stays put
    with pytest.raises(InputError, match="y0"):
        dcmg.simulate(run, y0=np.zeros(lay.n + 1))


def test_probe_cli(tmp_path):
    from click.testing import CliRunner

    from dcmg.cli import cli

    r = CliRunner().invoke(cli, ["probe", "paper4", "-s", "5", "--samples", "2",
                                 "--no-certificate", "--out", str(tmp_path / "p")])
    assert r.exit_code == 0, r.output
    assert "2/2 initial states reached" in r.output
    assert (tmp_path / "p" / "probe.json").is_file() and (tmp_path / "p" / "probe.png").is_file()
    r = CliRunner().invoke(cli, ["probe", "paper4", "--box", "I=x", "--out", str(tmp_path / "q")])
    assert r.exit_code == 2 and "'x' is not a number" in r.output
