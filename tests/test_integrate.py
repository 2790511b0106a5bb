"""The Rosenbrock integrators: their tableaus, stability, a closed-form RLC circuit and convergence."""

import numpy as np
import pytest
import scipy.linalg as sla

from dcmg.model import Model
from dcmg.model.integrate import Options, integrate_window
from dcmg.model.operating import Operating
from dcmg.numerics import tableaus as I
from dcmg.numerics.dense_lu import lu_factor, lu_solve

from .conftest import case_of

TABLEAUS = [I.RODAS3, I.ROS34PW2, I.RODAS4]
#: how many of the order conditions below a method of order 1..4 satisfies
N_COND = {1: 1, 2: 2, 3: 4, 4: 8}


def _order_conditions(tab, b):
    """Residuals of the Rosenbrock order conditions up to order 4 (HW II, Table 7.1), with
    beta_ij = alpha_ij + gamma_ij (j < i), beta'_i its row sums and alpha_i alpha's."""
    g = tab.gamma
    al = tab.alpha
    beta = al + tab.Gamma - np.diag(np.diag(tab.Gamma))
    bp, a = beta.sum(1), al.sum(1)
    return np.array([b.sum() - 1, b @ bp - (0.5 - g), b @ a**2 - 1 / 3,
                     b @ beta @ bp - (1 / 6 - g + g * g), b @ a**3 - 1 / 4,
                     b @ (a * (al @ bp)) - (1 / 8 - g / 3), b @ beta @ a**2 - (1 / 12 - g / 3),
                     b @ beta @ beta @ bp - (1 / 24 - g / 2 + 1.5 * g * g - g**3)])


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_tableau_order_conditions(tab):
    """The main solution satisfies the conditions of its order, the embedded one those of one
    order less and not all of the next; both are stiffly accurate (b_hat: RODAS's is not)."""
    main, emb = _order_conditions(tab, tab.b), _order_conditions(tab, tab.b_hat)
    k = N_COND[tab.order]
    assert np.allclose(main[:k], 0, atol=1e-10)
    assert np.allclose(emb[: N_COND[tab.order - 1]], 0, atol=1e-10)
    assert not np.allclose(emb[:k], 0, atol=1e-6)
    assert np.allclose(tab.b, (tab.alpha + tab.Gamma)[-1])      # stiffly accurate


def _R(z, main=True, tab=I.RODAS3):
    """Stability function of the transformed scheme (the implementation's) on y' = z y, h = 1."""
    T = tab.transformed
    W = 1 / tab.gamma - z
    U = []
    for i in range(tab.stages):
        yi = 1 + sum(T["a"][i, j] * U[j] for j in range(i))
        r = z * yi + sum(T["C"][i, j] * U[j] for j in range(i))
        U.append(r / W)
    m = T["m"] if main else T["m"] - T["e"]
    return 1 + sum(m[i] * U[i] for i in range(tab.stages))


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_transformed_form_is_the_method(tab):
    """The transformed coefficients give the standard form's stability function
    R(z) = 1 + z b^T (I - z (alpha + Gamma))^-1 1 (an independent formula)."""
    B = tab.alpha + tab.Gamma
    for z in (-0.3, -5.0, 2.0 + 1j, -100 + 30j):
        for bb, main in ((tab.b, True), (tab.b_hat, False)):
            ref = 1 + z * bb @ np.linalg.solve(np.eye(tab.stages) - z * B, np.ones(tab.stages))
            assert np.isclose(_R(z, main, tab), ref, rtol=1e-12)


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_convergence_order_with_an_approximate_jacobian(tab):
    """Global order ``order`` with the exact Jacobian; with W = I/(gamma h) - (J + E) only the
    W-method keeps it (Rodas3 and Rodas4 drop to order 1): the property ``w_order`` states."""
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(1)
    n = 4
    J = rng.normal(size=(n, n)) - 2 * np.eye(n)
    E = rng.normal(size=(n, n))

    def f(y):
        return J @ y + 0.3 * np.sin(y)

    T = tab.transformed
    ref = solve_ivp(lambda t, y: f(y), (0, 1), np.ones(n), rtol=1e-13, atol=1e-13,
                    method="DOP853").y[:, -1]
    for pert, order in ((0.0, tab.order), (1.0, tab.w_order)):
        errs = []
        for N in (20, 40, 80, 160):
            h, y = 1.0 / N, np.ones(n)
            for _ in range(N):
                W = np.eye(n) / (tab.gamma * h) - (J + 0.3 * np.diag(np.cos(y)) + pert * E)
                U = []
                for i in range(tab.stages):
                    yi = y + sum(T["a"][i, j] * U[j] for j in range(i))
                    U.append(np.linalg.solve(W, f(yi) + sum(T["C"][i, j] / h * U[j]
                                                            for j in range(i))))
                y = y + sum(T["m"][j] * U[j] for j in range(tab.stages))
            errs.append(np.max(np.abs(y - ref)))
        p = np.polyfit(np.log([1 / 20, 1 / 40, 1 / 80, 1 / 160]), np.log(errs), 1)[0]
        assert abs(p - order) < 0.3, (pert, p)


def test_L_stability():
    for tab in TABLEAUS:
        assert abs(_R(-1e12 + 0j, tab=tab)) < 1e-10
        w = np.logspace(-3, 5, 400)
        assert max(abs(_R(1j * x, tab=tab)) for x in w) <= 1 + 1e-12  # A-stable on the axis
    assert abs(_R(-1e12 + 0j, main=False)) < 1e-10
    z = -np.logspace(-3, 4, 40)[:, None] + 1j * np.concatenate(
        [-np.logspace(-3, 4, 40), np.logspace(-3, 4, 40)])[None, :]
    assert np.max(np.abs(np.vectorize(_R)(z))) <= 1 + 1e-12


def test_lu_matches_scipy():
    rng = np.random.default_rng(3)
    for n in (1, 5, 40):
        M = rng.normal(size=(n, n)) + n * np.eye(n) * rng.choice([0, 1])
        b = rng.normal(size=n)
        LU, piv = lu_factor(M.copy())
        np.testing.assert_allclose(lu_solve(LU, piv, b), sla.solve(M, b), rtol=1e-10, atol=1e-12)


def rlc_case(R=0.01, L=1e-3, C=1e-3, G=1e-3):
    raw = {
        "case": {"name": "rlc", "V_n": 48.0},
        "bus": [{"name": "B", "C": C}],
        "dg": [{"name": "G", "bus": "B", "I_rated": 10.0, "R": R, "L": L}],
        "load": [{"name": "D", "bus": "B", "G": G}],
        "communication": {"links": []},
        "scenario": {"t_end": 1.0},
    }
    return case_of(raw)


def rlc_closed_form(t, R, L, C, G, V):
    """Series R-L from a voltage source V into C || G, from rest: Putzer's formula for e^{At}."""
    A = np.array([[-R / L, -1 / L], [1 / C, -G / C]])
    x_ss = np.array([V * G / (1 + R * G), V / (1 + R * G)])
    sig = -np.trace(A) / 2
    om = np.sqrt(np.linalg.det(A) - sig**2)
    x0 = -x_ss
    out = []
    for tt in t:
        E = np.exp(-sig * tt) * (np.cos(om * tt) * np.eye(2) + np.sin(om * tt) / om * (A + sig * np.eye(2)))
        out.append(x_ss + E @ x0)
    return np.array(out), om


@pytest.mark.parametrize("dense_max", [400, 0])
def test_lightly_damped_rlc_closed_form(dense_max):
    R, L, C, G = 0.01, 1e-3, 1e-3, 1e-3
    case = rlc_case(R, L, C, G)
    m = Model(case.network, case.controller, Operating.base(case.network, control_on=False))
    t = np.linspace(0, 0.5, 2001)
    _, Y, stats, status, _ = integrate_window(m, np.zeros(m.layout.n), 0.0, 0.5, t,
                                           Options(rtol=1e-9, atol=1e-9, dense_max=dense_max))
    assert status == 0
    ref, om = rlc_closed_form(t, R, L, C, G, 48.0)
    assert om > 900  # ~160 Hz, damping ratio ~0.005: about 80 lightly damped periods
    lay = m.layout
    err_i = np.max(np.abs(Y[:, lay.I_G][:, 0] - ref[:, 0])) / np.max(np.abs(ref[:, 0]))
    err_v = np.max(np.abs(Y[:, lay.V_N][:, 0] - ref[:, 1])) / np.max(np.abs(ref[:, 1]))
    assert err_i < 1e-5 and err_v < 1e-5
    # the controller is inactive: its states are held at zero
    assert np.all(Y[:, lay.v] == 0) and np.all(Y[:, lay.lam] == 0)


@pytest.mark.parametrize("method,order", [("rodas3", 3), ("rodas4", 4)])
def test_fixed_step_convergence_order(method, order):
    R, L, C, G = 0.5, 1e-3, 1e-3, 0.2
    case = rlc_case(R, L, C, G)
    m = Model(case.network, case.controller, Operating.base(case.network, control_on=False))
    T = 0.02
    ref, _ = rlc_closed_form([T], R, L, C, G, 48.0)
    errs, hs = [], []
    for N in (100, 200, 400, 800):
        h = T / N
        y, _, stats, _, _ = integrate_window(m, np.zeros(m.layout.n), 0.0, T, np.array([T]),
                                          Options(rtol=1e6, atol=1e6, h_max=h, method=method))
        errs.append(abs(y[m.layout.V_N][0] - ref[0, 1]))
        hs.append(h)
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert order - 0.3 < slope < order + 0.4, slope


@pytest.mark.parametrize("method,order", [("rodas3", 3), ("rodas4", 4)])
def test_steps_scale_like_tolerance_to_minus_one_over_order(method, order):
    case = rlc_case(0.3, 1e-3, 1e-3, 0.05)
    m = Model(case.network, case.controller, Operating.base(case.network, control_on=False))
    steps = []
    tols = [1e-5, 1e-7, 1e-9]
    for tol in tols:
        _, _, st, _, _ = integrate_window(m, np.zeros(m.layout.n), 0.0, 0.05, np.array([0.05]),
                                       Options(rtol=tol, atol=tol, method=method))
        steps.append(st[0])
    slope = np.polyfit(np.log(tols), np.log(steps), 1)[0]
    assert -1 / order - 0.09 < slope < -1 / order + 0.08, (steps, slope)
