"""Conservation laws: power balance (instantaneous and along a trajectory) and KCL."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import simpson

import dcmg
from dcmg.model import Model
from dcmg.model.events import windows
from dcmg.model.integrate import Options, integrate_window
from dcmg.model.operating import Operating
from dcmg.steady import network_steady_state

from .conftest import case_of, grid_raw, random_grid
from .test_jacobian import random_state


def energy_terms(m, y):
    """Stored energy, its rate from the RHS, supplied and dissipated power."""
    net, lay, op = m.net, m.layout, m.op
    IG, IE, V = y[..., lay.I_G], y[..., lay.I_E], y[..., lay.V_N]
    E = 0.5 * (np.sum(net.L_dg * IG**2, -1) + np.sum(net.L_line * IE**2, -1)
               + np.sum(net.C * V**2, -1))
    P_in = np.sum(m.u(y) * IG * op.dg_on, -1)
    P_loss = (np.sum(net.R_dg * IG**2, -1) + np.sum(net.R_line * IE**2, -1)
              + np.sum(m.G_bus * V**2, -1) + np.sum(m.I_bus * V, -1))
    return E, P_in, P_loss


def stored_rate(m, y):
    f = m.rhs(0, y)
    net, lay = m.net, m.layout
    return (np.sum(net.L_dg * y[lay.I_G] * f[lay.I_G]) + np.sum(net.L_line * y[lay.I_E] * f[lay.I_E])
            + np.sum(net.C * y[lay.V_N] * f[lay.V_N]))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), st.integers(0, 4), st.integers(0, 10_000))
def test_power_balance_identity_random_grids(n_bus, extra, seed):
    """dE/dt = sum u I_G - losses at any state: checks every sign of the incidence matrices."""
    rng = np.random.default_rng(seed)
    raw, _, _ = random_grid(n_bus, extra, seed)
    case = case_of(raw)
    m = Model(case.network, case.controller, Operating.base(case.network))
    y = random_state(m, rng, saturated=bool(seed % 2))
    _, P_in, P_loss = energy_terms(m, y)
    dE = stored_rate(m, y)
    assert np.isclose(dE, P_in - P_loss, rtol=1e-10, atol=1e-9 * (abs(P_in) + abs(P_loss)))


def test_power_balance_along_trajectory():
    """E(t1) - E(t0) = integral of (supplied - dissipated) over a transient window."""
    case = dcmg.load_case("paper4", scheme="pi")
    ws = windows(case.network, case.scenario)
    w = ws[1]  # control activation: strong transient
    m = Model(case.network, case.controller, w.op)
    y0 = network_steady_state(Model(case.network, case.controller, ws[0].op))
    t = np.linspace(w.start, w.start + 2.0, 40001)
    _, Y, _, status, _ = integrate_window(m, y0, w.start, t[-1], t, Options(rtol=1e-10, atol=1e-10))
    assert status == 0
    E, P_in, P_loss = energy_terms(m, Y)
    supplied = simpson(P_in - P_loss, x=t)
    assert abs(E[-1] - E[0]) > 0.1  # the stored energy really changes
    assert np.isclose(E[-1] - E[0], supplied, rtol=1e-6, atol=1e-6)


def test_kcl_at_equilibrium(paper4_cases):
    for s in ("1", "4", "5", "pi"):
        eq = dcmg.equilibrium(paper4_cases[s])
        net = eq.case.network
        V = eq.block("V_N")
        load = np.sum(eq.op.G_bus * V + eq.op.I_bus)
        assert np.isclose(np.sum(eq.block("I_G")), load, rtol=1e-10)
        # and power: supplied = dissipated
        m = Model(net, eq.case.controller, eq.op)
        _, P_in, P_loss = energy_terms(m, eq.y)
        assert np.isclose(P_in, P_loss, rtol=1e-10)


def test_network_steady_state_closed_form():
    """One DG feeding one resistive bus: I = V*/(R + 1/G)."""
    raw = grid_raw(1, [], [0], seed=1)
    raw["load"][0]["I_cte"] = 0.0
    case = case_of(raw)
    m = Model(case.network, case.controller, Operating.base(case.network, control_on=False))
    y = network_steady_state(m)
    R, G = case.network.R_dg[0], case.network.G_load[0]
    assert np.isclose(y[m.layout.I_G][0], 48.0 / (R + 1 / G), rtol=1e-12)


def test_bus_voltage_band_is_reported_apart_from_the_dg_outputs():
    """A tenfold load on bus 1 pulls its voltage far below the band although every DG output u
    stays inside it (the controller bounds u by construction): the summary must say both."""
    case = dcmg.load_case("paper4", scheme="4", overrides={"load.Load1.G": 0.25 * 10})
    tr = dcmg.simulate(case, t_end=40.0)
    s = tr.summary()
    assert s["voltage_containment"]
    bv = s["bus_voltages"]
    assert not bv["within_band"] and bv["min"] < case.controller.V_min
    assert bv["per_bus"]["B1"]["time_outside_s"] > 0
    # the time outside is the length of the samples below the band, bus by bus
    V = tr.V_N[:, 0]
    dt = np.diff(tr.t, append=tr.t[-1])
    assert np.isclose(bv["per_bus"]["B1"]["time_outside_s"],
                      dt[(V < case.controller.V_min) | (V > case.controller.V_max)].sum())


def test_band_report_closed_form():
    from dcmg.metrics import band_report

    t = np.linspace(0.0, 10.0, 11)
    V = np.column_stack([np.full(11, 1.0), np.where((t >= 2) & (t < 5), 3.0, 1.0)])
    on = np.ones((11, 2), bool)
    on[8:, 1] = False                                  # bus 2 out from t = 8: not counted
    r = band_report(t, V, on, 0.5, 2.0)
    assert r["time_outside"].tolist() == [0.0, 3.0] and not r["within"]
    assert r["max"].tolist() == [1.0, 3.0] and r["min"].tolist() == [1.0, 1.0]


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 7), st.integers(0, 3), st.integers(0, 10_000))
def test_kcl_and_ohm_at_every_equilibrium_of_random_grids(n_bus, extra, seed):
    """At any equilibrium of a random grid, from the case's own tables (not the model's matrices):
    Ohm's law on every line and DG filter, and KCL at every bus."""
    raw, lines, dg_buses = random_grid(n_bus, extra, seed)
    case = case_of(raw)
    try:
        eq = dcmg.equilibrium(case)
    except dcmg.NonUniqueEquilibrium:
        return
    except dcmg.SolverError as e:        # only where no equilibrium can (or may) exist
        assert "no equilibrium may exist" in str(e) or "no equilibrium: the load" in str(e)
        return
    V, IE, IG, u = eq.block("V_N"), eq.block("I_E"), eq.block("I_G"), eq.u
    scale = 1e-7 * max(1.0, float(np.max(np.abs(IG))))
    for j, (a, b) in enumerate(lines):   # positive current a -> b
        R = raw["line"][j]["R"]
        assert abs(IE[j] - (V[a] - V[b]) / R) <= scale
    for i, k in enumerate(dg_buses):
        assert abs(IG[i] - (u[i] - V[k]) / raw["dg"][i]["R"]) <= scale
    for k in range(n_bus):
        inflow = (sum(IE[j] for j, (a, b) in enumerate(lines) if b == k)
                  - sum(IE[j] for j, (a, b) in enumerate(lines) if a == k)
                  + sum(IG[i] for i, kk in enumerate(dg_buses) if kk == k))
        load = raw["load"][k]["G"] * V[k] + raw["load"][k]["I_cte"]
        assert abs(inflow - load) <= scale


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), st.integers(0, 4), st.integers(0, 10_000))
def test_the_source_free_network_is_passive(n_bus, extra, seed):
    """With the sources off (u = 0, no constant-current loads) the stored energy
    E = 1/2 (sum L I^2 + sum C V^2) can only fall: dE/dt = -sum R I^2 - sum G V^2 <= 0, at any
    state of any grid."""
    raw, _, _ = random_grid(n_bus, extra, seed)
    for ld in raw["load"]:
        ld["I_cte"] = 0.0
    case = case_of(raw)
    m = Model(case.network, case.controller, Operating.base(case.network, control_on=False))
    lay, net = m.layout, m.net
    rng = np.random.default_rng(seed + 1)
    y = np.zeros(lay.n)
    y[: lay.v.start] = rng.normal(size=lay.v.start) * 10
    f = m.A @ y                                # the network's linear part, sources excluded
    dE = (np.sum(net.L_dg * y[lay.I_G] * f[lay.I_G]) + np.sum(net.L_line * y[lay.I_E] * f[lay.I_E])
          + np.sum(net.C * y[lay.V_N] * f[lay.V_N]))
    losses = (np.sum(net.R_dg * y[lay.I_G] ** 2) + np.sum(net.R_line * y[lay.I_E] ** 2)
              + np.sum(m.G_bus * y[lay.V_N] ** 2))
    assert dE <= 1e-9 * losses
    assert np.isclose(dE, -losses, rtol=1e-10)
