"""Equilibrium: optimal sharing, saturation, uniqueness, lambda*, and stationarity under simulation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.controllers import nested_functions as control
from dcmg.errors import NonUniqueEquilibrium
from dcmg.model import Model
from dcmg.model.events import operating_at
from dcmg.model.integrate import Options, integrate_window
from dcmg.steady import p_of_v, v_of_p

from .conftest import case_of, nodal_admittance, random_grid


def test_scheme4_optimal_sharing(paper4_cases):
    eq = dcmg.equilibrium(paper4_cases["4"])
    d = eq.to_dict()
    assert d["residual"] < 1e-8
    assert d["sharing_spread"] < 1e-6
    assert d["lambda_spread"] < 1e-6
    assert not any(d["saturated"]) and d["voltage_ok"]
    # the paper's equilibrium table: lambda = -0.3100 in consensus, zeta = 0.00
    assert np.allclose(d["lambda"], -0.31, atol=5e-4)
    assert np.allclose(d["zeta"], 0.0, atol=5e-3)
    # steady state of the v-equation: Lambda I_G = sigma(lambda) - B_v v / K_v
    c = eq.case.controller
    sig = c.K_I + c.D_I * np.tanh(eq.block("lambda") / c.D_I)
    np.testing.assert_allclose(eq.block("I_G") / eq.case.network.I_rated,
                               sig - c.B_v * eq.block("v") / c.K_v, atol=1e-12)


def test_saturated_equilibrium_is_solved(paper4_cases):
    # scheme 5 with DG1 out: a DG sits deep in saturation (v ~ -3e5)
    case = paper4_cases["5"]
    eq = dcmg.equilibrium(case, at=160.0)
    assert eq.residual < 1e-8
    assert eq.saturated.any()
    assert np.max(np.abs(eq.block("v")[eq.saturated])) > 1e3
    assert eq.voltage_ok
    assert not eq.op.dg_on[0] and eq.block("I_G")[0] == 0.0


def test_lambda_star_is_the_normal_operation_consensus(paper4_cases):
    eq4 = dcmg.equilibrium(paper4_cases["4"])
    eq5 = dcmg.equilibrium(paper4_cases["5"])
    star = eq5.case.controller.lambda_star
    assert np.allclose(star, np.mean(eq4.block("lambda")), atol=1e-9)
    # under normal operation B_lambda (lambda - lambda*) vanishes: scheme 5 = scheme 4 there
    np.testing.assert_allclose(eq5.block("lambda"), eq4.block("lambda"), atol=1e-8)


@pytest.mark.parametrize("path,direction", [("controller.B_v", "v["), ("controller.B_zeta", "zeta[")])
def test_non_unique_is_reported(path, direction):
    case = dcmg.load_case("paper4", scheme="4", overrides={path: 0.0})
    with pytest.raises(NonUniqueEquilibrium) as e:
        dcmg.equilibrium(case)
    assert direction in str(e.value) and path.split(".")[1] in str(e.value)


def test_small_positive_leakage_is_ill_conditioned_not_non_unique():
    eq = dcmg.equilibrium(dcmg.load_case("paper4", scheme="4", overrides={"controller.B_v": 1e-8}))
    assert eq.conditioning is not None and "ill-conditioned" in eq.conditioning
    assert eq.sharing_spread < 1e-8 and eq.residual < 1e-8
    assert dcmg.equilibrium(dcmg.load_case("paper4", scheme="4")).conditioning is None


@pytest.mark.parametrize("scheme,at", [("4", None), ("pi", None), ("4", 310.0), ("5", 160.0)])
def test_equilibrium_is_stationary_under_simulation(paper4_cases, scheme, at):
    eq = dcmg.equilibrium(paper4_cases[scheme], at=at)
    m = Model(eq.case.network, eq.case.controller, eq.op)
    y, _, _, status, _ = integrate_window(m, eq.y, 0.0, 200.0, np.array([200.0]),
                                       Options(rtol=1e-9, atol=1e-9))
    assert status == 0
    lay = m.layout
    assert np.max(np.abs(y[lay.I_G] - eq.y[lay.I_G])) < 1e-6
    assert np.max(np.abs(y[lay.lam] - eq.y[lay.lam])) < 1e-6


def test_operating_at_applies_events(paper4_cases):
    case = paper4_cases["4"]
    op = operating_at(case, 310.0)
    assert op.control_on and op.dg_on.all() and not op.load_on[3]
    op = operating_at(case, 60.0)
    assert np.isclose(op.I_load[0], 1.25)


@settings(max_examples=60, deadline=None)
@given(st.floats(-5.0, 5.0) | st.floats(-1e6, 1e6), st.sampled_from(["1", "4", "pi"]))
def test_p_v_map_inverts(p, scheme):
    c = dcmg.load_case("paper4", scheme=scheme).controller
    pp = np.full(4, p)
    v = v_of_p(pp, c)
    np.testing.assert_allclose(p_of_v(v, c), pp, rtol=0, atol=1e-12 * (1 + abs(p)))


def _feeder(n_bus=40, seed=3, **ctrl):
    from .conftest import case_of, grid_raw

    rng = np.random.default_rng(seed)
    lines = [(k, int(rng.integers(max(0, k - 3), k))) for k in range(1, n_bus)]
    dgs = list(range(0, n_bus, 8))
    comm = [(i, i + 1) for i in range(len(dgs) - 1)]
    if len(dgs) > 2:
        comm.append((len(dgs) - 1, 0))
    raw = grid_raw(n_bus, lines, dgs, comm=comm, seed=seed, controller=ctrl)
    for ld in raw["load"]:
        ld["G"] *= 0.1
        ld["I_cte"] *= 0.1
    for ln in raw["line"]:
        ln["R"] *= 0.05
    return case_of(raw)


def test_sparse_newton_agrees_with_dense(monkeypatch):
    from dcmg.steady import newton as E

    case = _feeder()
    dense = dcmg.equilibrium(case)
    monkeypatch.setattr(E, "DENSE_MAX", 10)
    sparse = dcmg.equilibrium(case)
    assert sparse.method == "newton-splu" and dense.method != "newton-splu"
    for b in ("I_G", "I_E", "V_N", "lambda", "zeta"):
        np.testing.assert_allclose(sparse.block(b), dense.block(b), rtol=1e-7, atol=1e-8)
    # v's common mode is pinned only by B_v (sigma_min ~ 1e-8): known to residual / sigma_min
    np.testing.assert_allclose(sparse.block("v"), dense.block("v"), atol=1e-5)
    assert np.isclose(sparse.sigma_min, dense.sigma_min, rtol=1e-3)
    with pytest.raises(NonUniqueEquilibrium, match="v\\["):
        dcmg.equilibrium(_feeder(B_v=0.0))


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 12), st.integers(0, 1000))
def test_random_grid_equilibria_satisfy_kcl(n_bus, seed):
    case = _feeder(n_bus, seed)
    eq = dcmg.equilibrium(case)
    assert eq.residual < 1e-7
    V = eq.block("V_N")
    assert np.isclose(eq.block("I_G").sum(), np.sum(eq.op.G_bus * V + eq.op.I_bus), rtol=1e-9)
    if not eq.saturated.any():  # unsaturated: proportional sharing up to the B_v leakage
        assert eq.sharing_spread < 1e-5


def _sum_bounds_from_tables(raw: dict, case) -> tuple[float, float]:
    """Extremes of sum_i I_G,i / I_rated,i over DG outputs in V* +- (D1 + D2), by nodal analysis
    of the raw tables (independent of dcmg's model): each DG a source u_i behind R_i, loads G and
    I_cte, lines R; I_G,i = (u_i - V_k) / R_i with V = Y^-1 (sum_i u_i / R_i e_k - I_cte)."""
    Y, Ic, k = nodal_admittance(raw)
    n = len(k)
    dgs = raw["dg"]
    B = np.zeros((n, len(dgs)))
    for i, d in enumerate(dgs):
        Y[k[d["bus"]], k[d["bus"]]] += 1.0 / d["R"]
        B[k[d["bus"]], i] = 1.0 / d["R"]
    Yi = np.linalg.inv(Y)
    # I_G = D (u - B^T-selection of V), V = Yi (B u - Ic)
    S = np.zeros((len(dgs), n))
    for i, d in enumerate(dgs):
        S[i, k[d["bus"]]] = 1.0
    R = np.array([d["R"] for d in dgs])
    w = 1.0 / np.array([d["I_rated"] for d in dgs])
    gain = (w / R) @ (np.eye(len(dgs)) - S @ Yi @ B)       # d(sum w I) / du
    off = (w / R) @ (S @ Yi @ Ic)
    c = case.controller
    lo, hi = c.V_star - c.D1 - c.D2, c.V_star + c.D1 + c.D2
    return (off + float(np.sum(np.minimum(gain * lo, gain * hi))),
            off + float(np.sum(np.maximum(gain * lo, gain * hi))))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 6), st.integers(0, 3), st.integers(0, 10_000), st.floats(-1.5, 2.0))
def test_an_equilibrium_obeys_the_sum_rule_and_its_absence_is_told_at_once(n_bus, extra, seed,
                                                                           log_load):
    """With B_lambda = 0 the per-unit DG currents sum to the set-points' sum at an equilibrium, so
    that sum lies in (sum(1 - phi), sum(1 + phi)): on random grids with loads scaled by up to 100,
    every equilibrium found satisfies the rule with the sum inside the extremes computed from the
    tables, and where the extremes exclude the rule the solve says so at once (no Jacobian
    evaluated)."""
    raw, _, _ = random_grid(n_bus, extra, seed)
    for ld in raw["load"]:
        ld["G"] *= 10.0**log_load
        ld["I_cte"] *= 10.0**log_load
    case = case_of(raw)
    s_min, s_max = _sum_bounds_from_tables(raw, case)
    phi = case.controller.phi
    top, bottom = float(np.sum(1 + phi)), float(np.sum(1 - phi))
    hopeless = s_min >= top or s_max <= bottom
    calls = []
    jac = Model.jac

    def counted(self, t, y):
        calls.append(1)
        return jac(self, t, y)

    Model.jac = counted
    try:
        eq = dcmg.equilibrium(case)
    except NonUniqueEquilibrium:
        return
    except dcmg.SolverError as e:
        if hopeless:
            assert "no equilibrium: the load" in str(e) and not calls
        return
    finally:
        Model.jac = jac
    assert not hopeless
    total = float(np.sum(eq.block("I_G") / case.network.I_rated))
    sigma = control.sigma(eq.block("lambda"), case.controller.K_I, case.controller.D_I)
    assert total == pytest.approx(float(np.sum(sigma)), rel=1e-6, abs=1e-9)
    assert s_min - 1e-6 <= total <= s_max + 1e-6


def test_a_hopeless_load_fails_fast_with_the_reason(monkeypatch):
    """ieee33 with one load's conductance at 1 S (160 MW at 12.66 kV against 7.25 MVA of DGs):
    no equilibrium, said before any Newton iteration (the fuzz suite's slowest input took 14.6 s
    of solver work before ending in the same answer)."""
    case = dcmg.load_case("ieee33", overrides={"load.Load30.G": 1.0})
    calls = []
    jac = Model.jac
    monkeypatch.setattr(Model, "jac", lambda self, t, y: (calls.append(1), jac(self, t, y))[1])
    with pytest.raises(dcmg.SolverError, match="no equilibrium: the load needs"):
        dcmg.equilibrium(case)
    assert not calls
