"""Event semantics of docs/model.md (Events and the start of a run), checked on simulated trajectories."""

import numpy as np
import pytest

import dcmg
from dcmg.cases import builtin_raw
from dcmg.errors import InputError
from dcmg.model import Model
from dcmg.model.events import windows

from .conftest import case_of, grid_raw


@pytest.fixture(scope="module")
def traj4():
    case = dcmg.load_case("paper4", scheme="4")
    t = np.unique(np.concatenate([np.linspace(0, 400, 4001), [149.999, 150.0, 219.999, 220.0]]))
    return dcmg.simulate(case, t_eval=t)


def at(traj, t):
    return int(np.argmin(np.abs(traj.t - t)))


def test_before_activation_u_is_V_star_and_controller_states_zero(traj4):
    sel = traj4.t < 10.0
    lay = traj4.layout
    assert np.all(traj4.u[sel] == 48.0)
    for b in ("v", "lambda", "zeta"):
        assert np.all(traj4.y[sel][:, lay.slice(b)] == 0.0)
    # the start is the steady state of the network under u = V*
    assert np.allclose(traj4.y[0], traj4.y[at(traj4, 9.9)], atol=1e-9)
    # and the controller moves right after activation
    assert np.all(traj4.y[at(traj4, 11.0)][lay.v] != 0)


def test_dg_disconnection_forces_zero_current_and_holds_controller(traj4):
    lay = traj4.layout
    sel = (traj4.t >= 150.0) & (traj4.t < 220.0)
    Y = traj4.y[sel]
    assert np.all(Y[:, lay.I_G][:, 0] == 0.0)
    for b in ("v", "lambda", "zeta"):
        col = Y[:, lay.slice(b)][:, 0]
        assert np.all(col == col[0])
        # held at the value it had just before the disconnection
        assert np.isclose(col[0], traj4.y[at(traj4, 149.999)][lay.slice(b)][0], rtol=1e-4, atol=1e-6)
    # ... and resumes after reconnection
    k0, k1 = at(traj4, 220.0), at(traj4, 230.0)
    assert traj4.y[k1][lay.lam][0] != traj4.y[k0][lay.lam][0]
    assert traj4.y[k1][lay.I_G][0] > 1.0


def test_disconnected_dg_leaves_communication_graph():
    case = dcmg.load_case("paper4", scheme="4")
    w = next(w for w in windows(case.network, case.scenario) if w.start == 150.0)
    m = Model(case.network, case.controller, w.op)
    L = m.Lap.toarray()
    assert np.all(L[0] == 0) and np.all(L[:, 0] == 0)
    assert L[1, 1] == 1 and L[3, 3] == 1 and L[2, 2] == 2  # ring minus DG1 is a path 2-3-4


def test_load_events_scale_present_value_and_disconnect():
    case = dcmg.load_case("paper4", scheme="4")
    ws = {w.start: w for w in windows(case.network, case.scenario)}
    I0 = case.network.I_load[0]
    assert np.isclose(ws[50.0].op.I_load[0], 1.25 * I0)
    assert np.isclose(ws[100.0].op.I_load[0], 1.25 * 0.85 * I0)
    assert np.isclose(ws[75.0].op.G_load[2], 1.15 * case.network.G_load[2])
    assert ws[300.0].op.G_bus[3] == 0 and ws[300.0].op.I_bus[3] == 0
    assert ws[370.0].op.G_bus[3] == case.network.G_load[3]


def test_bus_disconnection_removes_dgs_lines_loads():
    # ring of 4 buses, DGs on B0 and B2 and B3; disconnect bus B2 for a while
    raw = grid_raw(4, [(0, 1), (1, 2), (2, 3), (3, 0)], [0, 2, 3], comm=[(0, 1), (1, 2), (2, 0)],
                   events=[{"t": 0.5, "until": 1.5, "action": "disconnect", "target": "bus.B2"}],
                   t_end=2.0)
    case = case_of(raw)
    ws = windows(case.network, case.scenario)
    op = ws[1].op
    assert list(op.dg_on) == [True, False, True]
    assert list(op.line_on) == [True, False, False, True]
    assert not op.load_on[2] and op.G_bus[2] == 0
    traj = dcmg.simulate(case, t_eval=np.linspace(0, 2, 201))
    lay = traj.layout
    sel = (traj.t >= 0.5) & (traj.t < 1.5)
    assert np.all(traj.y[sel][:, lay.I_E][:, [1, 2]] == 0)
    Vb = traj.y[sel][:, lay.V_N][:, 2]
    assert np.all(Vb == Vb[0])  # isolated capacitor holds its voltage
    assert np.all(ws[2].op.dg_on) and np.all(ws[2].op.line_on)


def test_link_disconnection_keeping_graph_connected_is_allowed():
    raw = grid_raw(3, [(0, 1), (1, 2)], [0, 1, 2], comm=[(0, 1), (1, 2), (2, 0)],
                   events=[{"t": 1.0, "action": "disconnect", "target": "link.G2-G0"}], t_end=2.0)
    case = case_of(raw)
    w = windows(case.network, case.scenario)[-1]
    assert list(w.op.link_on) == [True, True, False]


def test_disconnection_splitting_communication_graph_is_rejected():
    raw = grid_raw(3, [(0, 1), (1, 2)], [0, 1, 2], comm=[(0, 1), (1, 2)],
                   events=[{"t": 1.0, "until": 2.0, "action": "disconnect", "target": "dg.G1"}],
                   t_end=3.0)
    with pytest.raises(InputError, match="communication graph is disconnected after the event"):
        case_of(raw)


def test_islanding_a_loaded_bus_is_rejected():
    raw = grid_raw(3, [(0, 1), (1, 2)], [0], comm=[],
                   events=[{"t": 1.0, "action": "disconnect", "target": "line.L1"}], t_end=3.0)
    with pytest.raises(InputError, match="bus B2 has no electrical path to a connected DG"):
        case_of(raw)


def test_scale_until_restores():
    raw = grid_raw(2, [(0, 1)], [0, 1], events=[
        {"t": 1.0, "until": 2.0, "action": "scale", "target": "load.D1.G", "factor": 1.25}],
        t_end=3.0)
    case = case_of(raw)
    ws = windows(case.network, case.scenario)
    G0 = case.network.G_load[1]
    assert [round(w.op.G_load[1] / G0, 12) for w in ws] == [1.0, 1.25, 1.0]


def test_set_until_restores_the_value_before_the_event():
    raw = grid_raw(2, [(0, 1)], [0, 1], events=[
        {"t": 1.0, "action": "scale", "target": "load.D1.G", "factor": 2.0},
        {"t": 2.0, "until": 3.0, "action": "set", "target": "load.D1.G", "value": 0.5}], t_end=4.0)
    case = case_of(raw)
    G0 = case.network.G_load[1]
    got = [w.op.G_load[1] for w in windows(case.network, case.scenario)]
    np.testing.assert_allclose(got, [G0, 2 * G0, 0.5, 2 * G0])


def test_lambda0_equilibrium_starts_the_consensus_states_at_the_equilibrium():
    """scenario.lambda0 = equilibrium: at activation lambda and zeta jump to the normal-operation
    equilibrium (the wiring: the values of dcmg.equilibrium), v stays at zero so u is continuous."""
    case = dcmg.load_case("paper4", scheme="4", overrides={"scenario.lambda0": "equilibrium"})
    tr = dcmg.simulate(case, t_end=12.0, t_eval=np.array([9.0, 10.0, 10.0 + 1e-6, 12.0]))
    eq = dcmg.equilibrium(case)
    lay = tr.layout
    assert np.all(tr.y[0][lay.lam] == 0.0)                       # held at zero before activation
    np.testing.assert_allclose(tr.y[1][lay.lam], eq.block("lambda"), atol=1e-12)
    np.testing.assert_allclose(tr.y[1][lay.zeta], eq.block("zeta"), atol=1e-12)
    assert np.all(tr.y[1][lay.v] == 0.0) and np.allclose(tr.u[2], 48.0, atol=1e-3)
    # starting at the consensus value there is no wind-up: the integration errors stay small
    assert np.max(np.abs(tr.integration_error[-1])) < np.max(np.abs(tr.integration_error[0]))
    with pytest.raises(InputError, match="lambda0"):
        dcmg.load_case("paper4", overrides={"scenario.lambda0": "mean"})


def test_start_at_the_closed_loop_equilibrium_rests_until_the_first_event():
    """scenario.start = equilibrium (no activation): the run starts at the normal-operation
    equilibrium of the closed loop and stays there until the first load event at 50 s."""
    raw = builtin_raw("paper4")
    raw["event"] = [e for e in raw["event"] if e["action"] != "activate"]
    raw["scenario"] = {**raw.get("scenario", {}), "start": "equilibrium"}
    case = case_of(raw, variant="4")
    tr = dcmg.simulate(case, t_end=60.0, t_eval=np.array([0.0, 25.0, 49.9, 60.0]))
    eq = dcmg.equilibrium(case)
    np.testing.assert_allclose(tr.y[0], eq.y, atol=1e-12)
    scale = np.maximum(np.abs(eq.y), 1e-3)
    assert np.max(np.abs(tr.y[2] - eq.y) / scale) < 1e-4       # at rest before the first event
    assert np.max(np.abs(tr.y[3] - eq.y) / scale) > 1e-3       # and moves after it
    raw["event"].append({"t": 10.0, "action": "activate"})
    with pytest.raises(InputError, match="scenario.start"):
        case_of(raw, variant="4")
