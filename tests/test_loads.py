"""ZIP loads: the constant-power characteristic, its Jacobian, and known results of constant-power
loads (the existence limit on a resistive line, the LC-filter stability condition)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.components.loads import V_P_DEFAULT, W_P, cpl_current, d_cpl_current
from dcmg.errors import InputError, SolverError
from dcmg.model import Layout, Model
from dcmg.model.events import normal_operation
from dcmg.steady import network_steady_state

from .conftest import case_of, grid_raw


def one_dg(P: float, G: float = 0.0, R_dg: float = 0.1, L_dg: float = 1e-3, C: float = 2e-3,
           R_line: float | None = None, V_P: float = 4.8, m_d: float = 0.0,
           controller: str = "droop") -> dict:
    """One DG (an ideal source V* behind R_dg, L_dg under droop with slope m_d) feeding a load
    with constant power P and conductance G, on its own bus or at the end of one line."""
    buses = [{"name": "B0", "C": C}]
    lines = []
    load_bus = "B0"
    if R_line is not None:
        buses.append({"name": "B1", "C": C})
        lines = [{"name": "L0", "from": "B0", "to": "B1", "R": R_line, "L": 1e-4}]
        load_bus = "B1"
    return {
        "case": {"name": "cpl", "description": "one DG and a constant-power load", "V_n": 48.0},
        "bus": buses, "line": lines,
        "dg": [{"name": "G0", "bus": "B0", "I_rated": 10.0, "R": R_dg, "L": L_dg}],
        "load": [{"name": "D0", "bus": load_bus, "G": G, "P": P, "V_P": V_P}],
        "controller": {"type": controller, "m_d": m_d},
        "scenario": {"t_end": 1.0},
    }


# --- the characteristic ----------------------------------------------------------------------


@given(V=st.floats(0.71, 2.0), P=st.floats(0.0, 1e4))
@settings(max_examples=200, deadline=None)
def test_constant_power_above_threshold(V, P):
    """Above the threshold the part draws P / V (power P) to within the stated bound
    2 (w / V) exp(-(V - V_P) / w), which is below 1e-7 from 0.9 V_n up."""
    Vn = 48.0
    V_P = V_P_DEFAULT * Vn
    w = W_P * V_P
    v = V * Vn
    bound = 2 * (w / v) * np.exp(-(v - V_P) / w) + 1e-14
    assert abs(cpl_current(v, P, V_P, w) - P / v) <= bound * P / v + 1e-300
    if V >= 0.9:
        assert bound < 1e-7
        assert d_cpl_current(v, P, V_P, w) == pytest.approx(-P / v**2, rel=1e-5, abs=1e-300)


@given(V=st.floats(-1.0, 0.6), P=st.floats(1.0, 1e4))
@settings(max_examples=200, deadline=None)
def test_constant_conductance_below_threshold(V, P):
    """Below the threshold the part is the conductance P / V_P^2, to within a relative
    2 (w / V_P) exp(-(V_P - V) / w)."""
    V_P = 33.6
    w = W_P * V_P
    v = V * 48.0
    bound = 2 * (w / V_P) * np.exp(-(V_P - v) / w) + 1e-14
    assert abs(cpl_current(v, P, V_P, w) - P * v / V_P**2) <= bound * abs(P * v / V_P**2) + 1e-300


def test_characteristic_derivative_and_smoothness():
    """The analytic derivative matches central differences everywhere, through the transition."""
    V_P, P = 33.6, 500.0
    w = W_P * V_P
    v = np.linspace(-10.0, 80.0, 2001)
    h = 1e-6
    fd = (cpl_current(v + h, P, V_P, w) - cpl_current(v - h, P, V_P, w)) / (2 * h)
    assert np.max(np.abs(fd - d_cpl_current(v, P, V_P, w))) <= 1e-6 * np.max(np.abs(fd))
    # continuous and bounded: the largest current is near the threshold, about P / V_P
    i = cpl_current(v, P, V_P, w)
    assert np.max(i) == pytest.approx(P / V_P, rel=0.05)


# --- the model -------------------------------------------------------------------------------


@given(seed=st.integers(0, 10_000), share=st.floats(0.05, 1.0))
@settings(max_examples=20, deadline=None)
def test_jacobian_with_constant_power_matches_fd(seed, share):
    """The analytic Jacobian of a random grid whose loads are partly constant power matches central
    differences (bus voltages around V_n and below the threshold)."""
    raw = grid_raw(5, [(0, 1), (1, 2), (2, 3), (1, 4)], [0, 3], seed=seed)
    for ld in raw["load"]:
        ld["P"] = share * ld["G"] * 48.0**2
    case = case_of(raw)
    m = Model(case.network, case.controller, normal_operation(case))
    rng = np.random.default_rng(seed)
    y = rng.normal(size=m.layout.n)
    y[m.layout.V_N] = rng.uniform(20.0, 55.0, case.network.n_bus)
    J = m.jac(0.0, y).toarray()
    eps = 1e-6 * np.maximum(1.0, np.abs(y))
    Jfd = np.column_stack([(m.rhs(0, y + e) - m.rhs(0, y - e)) / (2 * e[k])
                           for k, e in enumerate(np.diag(eps))])
    assert np.max(np.abs(J - Jfd)) <= 1e-6 * np.max(np.abs(J))


def test_power_balance_at_equilibrium():
    """At a steady state with ZIP loads the DGs deliver exactly the line and filter losses plus
    every load's G V^2 + I_cte V + P (V above the threshold)."""
    raw = grid_raw(4, [(0, 1), (1, 2), (2, 3)], [0, 3], seed=3)
    for ld in raw["load"]:
        ld["P"] = 0.5 * ld["G"] * 48.0**2
    case = case_of(raw)
    eq = dcmg.equilibrium(case, loadability=False)
    net = case.network
    IG, IE, V = eq.block("I_G"), eq.block("I_E"), eq.block("V_N")
    delivered = float(np.sum(eq.u * IG))
    losses = float(np.sum(net.R_dg * IG**2) + np.sum(net.R_line * IE**2))
    Vl = V[net.load_bus]
    loads = float(np.sum(net.G_load * Vl**2 + net.I_load * Vl + net.P_load))
    assert delivered == pytest.approx(losses + loads, rel=1e-9)


# --- known results ---------------------------------------------------------------------------


@pytest.mark.parametrize("factor", [0.5, 0.9, 0.99])
def test_resistive_line_steady_state_closed_form(factor):
    """A constant-power load P behind a resistance R from a source E: V = (E + sqrt(E^2 - 4PR)) / 2
    (the high-voltage solution) for P below P_max = E^2 / (4R)."""
    R = 0.1 + 0.3
    E = 48.0
    P = factor * E**2 / (4 * R)
    case = case_of(one_dg(P, R_dg=0.1, R_line=0.3))
    m = Model(case.network, case.controller, normal_operation(case).replace(control_on=False))
    y = network_steady_state(m)
    assert y[m.layout.V_N][1] == pytest.approx((E + np.sqrt(E * E - 4 * P * R)) / 2, rel=1e-9)


def test_resistive_line_existence_limit():
    """Above P_max = E^2 / (4R) the high-voltage solution does not exist: the steady-state solve
    says so (the branch ends), and the equilibrium's loadability limit is P_max / P."""
    R, E = 0.4, 48.0
    P_max = E**2 / (4 * R)
    case = case_of(one_dg(1.02 * P_max, R_dg=0.1, R_line=0.3))
    m = Model(case.network, case.controller, normal_operation(case).replace(control_on=False))
    with pytest.raises(SolverError, match="branch ends"):
        network_steady_state(m)
    # with droop (m_d = 0: u = V_ref = E) the closed loop's limit is the same circuit's
    P = 0.5 * P_max
    eq = dcmg.equilibrium(case_of(one_dg(P, R_dg=0.1, R_line=0.3)))
    assert eq.loadability * P == pytest.approx(P_max, rel=2e-3)
    # with a droop slope the Thevenin resistance grows by m_d / I_rated
    eq = dcmg.equilibrium(case_of(one_dg(P / 2, R_dg=0.1, R_line=0.3, m_d=2.0)))
    assert eq.loadability * P / 2 == pytest.approx(E**2 / (4 * (R + 2.0 / 10.0)), rel=2e-3)


def nested_cpl(P: float, V_P: float) -> dict:
    """The nested controller's DG (u = V* = 48 V at its equilibrium: one DG, so v = 0) feeding a
    constant-power load over R = 0.001 + 1.0 ohm, with a set-point range (0-200 A) far above
    what the line can carry."""
    raw = one_dg(P, R_dg=0.001, R_line=1.0, V_P=V_P)
    raw["dg"][0]["I_rated"] = 100.0
    raw["controller"] = {"type": "nested", "B_v": 1e-5, "B_zeta": 1e-3}
    raw["communication"] = {"links": []}
    return raw


R_NESTED, E_NESTED = 1.001, 48.0


def threshold_power(V_P: float) -> float:
    """The constant power at which the bus of the one-line circuit reaches ``V_P``: there
    ``(E - V_P) / R = s P V_P / m(V_P)^2`` with the smooth maximum ``m(V_P) = V_P (1 + W_P ln 2)``
    of docs/model.md (the load draws 97.3 % of ``s P`` at its threshold)."""
    m = V_P * (1.0 + W_P * np.log(2.0))
    return (E_NESTED - V_P) / R_NESTED * m**2 / V_P


def test_demand_beyond_the_grid_is_not_served_as_constant_power(tmp_path):
    """2000 W over 1.001 ohm from 48 V (P_max = 575 W): the equilibrium that exists has the bus
    below the threshold V_P = 33.6 V, and the result says the demand is not served; the
    loadability limit is the end of the constant-power branch (the bus reaching V_P, above the
    nose voltage E / 2), below 1, at the closed form; the CLI says so in words."""
    from click.testing import CliRunner

    from dcmg.casewriter import write_case
    from dcmg.cli import cli

    P, V_P = 2000.0, 33.6
    raw = nested_cpl(P, V_P)
    case = case_of(raw)
    eq = dcmg.equilibrium(case)
    V = eq.block("V_N")[1]
    I = eq.block("I_G")[0]
    assert eq.u[0] == pytest.approx(E_NESTED, abs=1e-6)
    assert I == pytest.approx((E_NESTED - V) / R_NESTED, rel=1e-9)      # KCL over the line
    cp = eq.constant_power
    assert V < V_P and not cp["served"]
    assert [r["load"] for r in cp["below_threshold"]] == ["D0"]
    assert cp["drawn_W"] == pytest.approx(V * I, rel=1e-9)               # what the load takes
    assert cp["drawn_W"] < E_NESTED**2 / (4 * R_NESTED) < P
    assert eq.loadability < 1.0
    assert eq.loadability * P == pytest.approx(threshold_power(V_P), rel=1e-3)
    assert eq.loadability_end.startswith("threshold") and "V_P" in eq.loadability_end
    f = write_case(raw, tmp_path / "cpl.toml")
    r = CliRunner().invoke(cli, ["equilibrium", str(f)])
    assert r.exit_code == 0, r.output
    assert "cannot be served as constant power" in r.output and "below the threshold" in r.output
    assert f"{eq.loadability * P:.6g} W" in r.output                    # what it can serve
    assert "beyond 100x" not in r.output


@pytest.mark.parametrize("P", [500.0, 2000.0])
def test_constant_power_branch_ends_at_the_fold_below_the_nose_threshold(P):
    """With the threshold below the nose voltage E / 2 the constant-power branch ends at the fold,
    P_max = E^2 / (4 R), whether the demand is served (500 W: the margin beyond it) or not
    (2000 W: the share the grid can serve)."""
    eq = dcmg.equilibrium(case_of(nested_cpl(P, 14.4)))
    assert eq.constant_power["served"] == (P < E_NESTED**2 / (4 * R_NESTED))
    assert eq.loadability * P == pytest.approx(E_NESTED**2 / (4 * R_NESTED), rel=1e-3)
    assert eq.loadability_end.startswith("fold")


def test_fold_is_told_when_the_set_point_range_is_just_above_the_fold_current():
    """I_rated = 12.5 A (set-points up to 25 A) against the fold current E / (2 R) = 24 A: the
    branch still ends at the fold, P_max = E^2 / (4 R), and is labelled so (not a solver stall)."""
    raw = nested_cpl(500.0, 14.4)
    raw["dg"][0]["I_rated"] = 12.5
    eq = dcmg.equilibrium(case_of(raw))
    assert eq.loadability * 500.0 == pytest.approx(E_NESTED**2 / (4 * R_NESTED), rel=1e-3)
    assert eq.loadability_end.startswith("fold")


def test_an_equilibrium_the_linear_stand_in_misses_is_found_and_its_limit_is_the_set_points():
    """100 W with I_rated = 4.28 A and phi = 0.5: the load's conductance at V_n would draw too
    little current for the set-points' lower end (0.5 p.u.), so the continuation's linear start
    has no equilibrium, but the grid has one: V = (E + sqrt(E^2 - 4 P R)) / 2 at u = V*. Its
    branch ends where the set-points reach their top, (1 + phi) I_rated = I_top, at
    P = I_top (E - R I_top)."""
    raw = nested_cpl(100.0, 33.6)
    raw["dg"][0]["I_rated"] = 4.28
    raw["controller"]["phi"] = 0.5
    eq = dcmg.equilibrium(case_of(raw))
    V = (E_NESTED + np.sqrt(E_NESTED**2 - 4 * 100.0 * R_NESTED)) / 2
    assert eq.block("V_N")[1] == pytest.approx(V, rel=1e-6) and eq.constant_power["served"]
    I_top = 1.5 * 4.28
    assert eq.loadability * 100.0 == pytest.approx(I_top * (E_NESTED - R_NESTED * I_top), rel=2e-3)
    assert eq.loadability_end.startswith("set-point range")


def test_served_demand_ends_at_the_threshold_not_in_the_conductance_regime():
    """400 W served as constant power, threshold 33.6 V above the nose: the branch's end is the
    bus reaching V_P (the conductance regime beyond it is not the constant-power branch)."""
    P, V_P = 400.0, 33.6
    eq = dcmg.equilibrium(case_of(nested_cpl(P, V_P)))
    assert eq.constant_power["served"] and eq.block("V_N")[1] > V_P
    assert eq.loadability * P == pytest.approx(threshold_power(V_P), rel=1e-3)
    assert eq.loadability_end.startswith("threshold")


@pytest.mark.parametrize("P", [100.0, 400.0, 700.0, 900.0, 1100.0])
def test_lc_filter_constant_power_stability(P):
    """A source behind R, L feeding a capacitor C with a constant-power load P and conductance G:
    the linearization has the characteristic polynomial s^2 + (R/L + g/C) s + (1 + R g)/(L C) with
    g = G - P / V0^2 (the load's incremental conductance), so it is stable exactly when
    R/L + g/C > 0 and 1 + R g > 0. dcmg's eigenvalues are its roots."""
    R, L, C, G = 0.1, 1e-3, 2e-3, 0.05
    case = case_of(one_dg(P, G=G, R_dg=R, L_dg=L, C=C))
    er = dcmg.eig(case)
    net = case.network
    V0 = float(er.y[Layout(net.n_dg, net.n_line, net.n_bus).V_N][0])
    g = G - P / V0**2
    roots = np.roots([1.0, R / L + g / C, (1 + R * g) / (L * C)])
    lam = er.eigenvalues[np.abs(er.eigenvalues) > 1e-9]
    assert np.sort_complex(lam) == pytest.approx(np.sort_complex(roots), rel=1e-8)
    assert er.stable == bool(R / L + g / C > 0 and 1 + R * g > 0)


def test_events_and_shares():
    """scale / set act on P; disconnecting a load removes its constant power; ZIP shares of an
    import are validated."""
    from dcmg.importers import check_zip_shares

    raw = one_dg(200.0, G=0.1)
    raw["scenario"] = {"t_end": 2.0}
    raw["event"] = [{"t": 0.5, "action": "scale", "target": "load.D0.P", "factor": 2.0},
                    {"t": 1.0, "action": "set", "target": "load.D0.P", "value": 50.0},
                    {"t": 1.5, "action": "disconnect", "target": "load.D0"}]
    tr = dcmg.simulate(case_of(raw))
    V, IG = tr.V_N[:, 0], tr.I_G[:, 0]
    u = 48.0
    for t, G, P in ((0.45, 0.1, 200.0), (0.95, 0.1, 400.0), (1.45, 0.1, 50.0), (1.95, 0.0, 0.0)):
        k = int(np.argmin(np.abs(tr.t - t)))
        # steady state in each window: the source delivers G V^2 + P plus the filter loss
        assert u * IG[k] == pytest.approx(G * V[k] ** 2 + P + 0.1 * IG[k] ** 2, rel=1e-5,
                                          abs=1e-4)
    assert check_zip_shares((0.5, 0.0, 0.5)) == (0.5, 0.0, 0.5)
    with pytest.raises(InputError, match="sum to 1"):
        check_zip_shares((0.5, 0.5, 0.5))
    bad = copy.deepcopy(raw)
    bad["load"][0]["V_P"] = 60.0
    with pytest.raises(InputError, match="below case.V_n"):
        case_of(bad)


# --- the constant-power study ----------------------------------------------------------------


def test_with_constant_power_keeps_the_demand_at_nominal_voltage():
    """Turning a share into constant power keeps every load's demand at V_n."""
    case = dcmg.load_case("paper4")
    net = case.network
    before = net.G_load * net.V_n**2 + net.I_load * net.V_n + net.P_load
    for s in (0.0, 0.3, 1.0):
        n2 = dcmg.with_constant_power(case, s).network
        assert n2.G_load * n2.V_n**2 + n2.I_load * n2.V_n + n2.P_load == pytest.approx(before)
        assert n2.P_load == pytest.approx(s * before)
    with pytest.raises(InputError, match="in \\[0, 1\\]"):
        dcmg.with_constant_power(case, 1.5)


def lc_critical_share(R, L, C, G, E):
    """One source E behind R, L; a bus C with the load G (1 - s) + constant power s G E^2: the
    steady state solves (1 + R G') V^2 - E V + R P = 0 and the loop is stable while
    R/L + (G' - P / V^2) / C > 0. The critical share of that closed form (a scalar root, no dcmg
    code involved)."""
    from scipy.optimize import brentq

    def margin(s):
        Gs, P = (1 - s) * G, s * G * E**2
        V = (E + np.sqrt(E * E - 4 * (1 + R * Gs) * R * P)) / (2 * (1 + R * Gs))
        return R / L + (Gs - P / V**2) / C

    return brentq(margin, 0.0, 1.0, xtol=1e-12)


def test_stability_limit_matches_the_lc_closed_form():
    """The critical share of :func:`lc_critical_share` and dcmg's bisection on its eigenvalues
    agree."""
    R, L, C, G, E = 0.1, 1e-3, 2e-3, 1.0, 48.0
    s_crit = lc_critical_share(R, L, C, G, E)
    case = case_of(one_dg(0.0, G=G, R_dg=R, L_dg=L, C=C))
    lim = dcmg.stability_limit(case, tol=1e-4)
    assert lim["cause"] == "unstable"
    assert lim["share"] == pytest.approx(s_crit, abs=2e-4)


def test_cpl_sweep_result_and_cli(tmp_path):
    """The sweep's verdicts agree with the simulation cross-check, and the result and the CLI
    write their files."""
    from click.testing import CliRunner

    from dcmg.cli import cli

    case = case_of(one_dg(0.0, G=1.0, R_dg=0.1, L_dg=1e-3, C=2e-3))
    s_crit = lc_critical_share(0.1, 1e-3, 2e-3, 1.0, 48.0)
    shares = [0.0, 0.5 * s_crit, 0.5 * (1 + s_crit)]
    sw = dcmg.cpl_sweep(case, shares=shares)
    df = sw.to_frame()
    assert list(df.index) == pytest.approx(shares)
    assert df["stable"].tolist() == [s < s_crit for s in shares]      # the closed form
    assert (df["departs"] == ~df["stable"]).all()              # eigenvalues vs simulation
    assert sw.limit["share"] == pytest.approx(s_crit, abs=2e-3)
    files = {p.name for p in sw.save(tmp_path / "sw")}
    assert {"cpl_sweep.csv", "cpl_sweep.json", "cpl_sweep.png"} <= files
    r = CliRunner().invoke(cli, ["cpl-sweep", "paper4", "--shares", "0:0.2:2", "--no-simulate",
                                 "--no-limit", "--out", str(tmp_path / "cli")])
    assert r.exit_code == 0, r.output
    assert "loadability" in r.output and (tmp_path / "cli" / "cpl_sweep.csv").exists()
    r = CliRunner().invoke(cli, ["cpl-sweep", "paper4", "--shares", "0:2:3", "--out",
                                 str(tmp_path / "bad")])
    assert r.exit_code == 2 and "in [0, 1]" in r.output and "Traceback" not in r.output


def test_quasi_steady_map_with_constant_power():
    """With constant power the fast subsystem's unknowns include the bus voltages: its Jacobian and
    lambda-derivative match central differences, and at the equilibrium's lambda the quasi-steady
    state is the equilibrium's (currents and bus voltages)."""
    from dcmg.steady import with_lambda_star
    from dcmg.steady.quasi_steady import FastSubsystem

    case = with_lambda_star(dcmg.with_constant_power(dcmg.load_case("paper4"), 0.25))
    fs = FastSubsystem(Model(case.network, case.controller, normal_operation(case)))
    assert fs.cpl and fs.nx == 2 * fs.m + fs.nb
    rng = np.random.default_rng(4)
    lam = rng.uniform(-0.6, 0.2, (1, fs.m))
    x = fs._guess(1)
    x[:, :fs.m] = rng.normal(size=fs.m) * 0.3
    x[:, 2 * fs.m:] += rng.normal(size=fs.nb)
    F, J, dF, _ = fs.residual_jac(lam, x)
    for k in range(fs.nx):
        h = 1e-6 * max(1.0, abs(x[0, k]))
        e = np.zeros_like(x)
        e[0, k] = h
        col = (fs.residual_jac(lam, x + e)[0] - fs.residual_jac(lam, x - e)[0])[0] / (2 * h)
        assert col == pytest.approx(J[0, :, k], abs=1e-6 * np.max(np.abs(J)))
    for k in range(fs.m):
        e = np.zeros_like(lam)
        e[0, k] = 1e-6
        col = (fs.residual_jac(lam + e, x)[0] - fs.residual_jac(lam - e, x)[0])[0] / 2e-6
        assert col == pytest.approx(dF[0, :, k], abs=1e-6 * np.max(np.abs(J)))
    eq = dcmg.equilibrium(case, loadability=False)
    sol = fs.solve(eq.block("lambda")[None, :], sensitivity=False)
    assert sol.converged[0]
    assert sol.I_G[0] == pytest.approx(eq.block("I_G"), rel=1e-6)
    assert sol.V[0] == pytest.approx(eq.block("V_N"), rel=1e-8)
