"""Quasi-steady state h(lambda), its sensitivity, Assumptions 1/2/4 and the certificate."""

import json

import numpy as np
import pytest
import scipy.optimize as so
from click.testing import CliRunner

import dcmg
from dcmg.analysis import certificate as cert
from dcmg.cli import cli
from dcmg.controllers import nested_functions as C
from dcmg.model import Model
from dcmg.model.events import normal_operation
from dcmg.steady.quasi_steady import FastSubsystem

from .conftest import SCHEMES, case_of


def fast_of(case):
    m = Model(case.network, case.controller, normal_operation(case))
    return m, FastSubsystem(m)


def fast_rows_residual(m, y):
    """Fast equations of the full model, scaled to volts / amperes / p.u."""
    lay, net, c = m.layout, m.net, m.ctrl
    f = m.rhs(0, y)
    return np.concatenate([f[lay.I_G] * net.L_dg, f[lay.I_E] * net.L_line, f[lay.V_N] * net.C,
                           f[lay.v] * c.tau / c.K_v])


@pytest.mark.parametrize("scheme", SCHEMES)
def test_h_satisfies_the_fast_equations(paper4_cases, scheme):
    m, fs = fast_of(paper4_cases[scheme])
    rng = np.random.default_rng(SCHEMES.index(scheme))
    lam = rng.uniform(-2, 2, (40, 4))
    sol = fs.solve(lam, continuation_from=np.full(4, -0.3))
    assert sol.converged.all()
    for k in range(lam.shape[0]):
        assert np.max(np.abs(fast_rows_residual(m, fs.full_state(sol, k)))) < 1e-9
    if scheme != "1":  # the numerical warning of the issue: deep saturation, v ~ 1e5-1e7
        assert np.max(np.abs(sol.v)) > 1e5


@pytest.mark.parametrize("scheme", ["1", "4", "pi"])
def test_dh_dlambda_matches_finite_differences(paper4_cases, scheme):
    _, fs = fast_of(paper4_cases[scheme])
    rng = np.random.default_rng(5)
    for lam in rng.uniform(-1.5, 1.0, (4, 4)):
        J = fs.solve(lam[None], tol=1e-13).dI_dlam[0]
        h = 1e-6
        Jn = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            Jn[:, j] = (fs.solve((lam + e)[None], tol=1e-13).I_G[0]
                        - fs.solve((lam - e)[None], tol=1e-13).I_G[0]) / (2 * h)
        np.testing.assert_allclose(J, Jn, atol=1e-6 * max(1, np.abs(Jn).max()))


def test_dM_against_an_independent_full_model_solve(paper4_cases):
    """dM/dlambda from h(lambda) computed independently: the reference right-hand side of
    test_reference_model (no dcmg model code), its fast part integrated by scipy's BDF from the
    network's steady state under u = V* with lambda frozen (an independent start, not dcmg's
    solution), then polished by fsolve; finite differences in lambda. At this point DG2 is
    saturated (lambda_2 = -2) and the others regulate, so the rows of the regulating DGs vanish
    (their integrators pin Lambda I = sigma(lambda)) and dM has the arrow structure of partial
    saturation, whose symmetric part has the closed-form smallest eigenvalue below."""
    from scipy.integrate import solve_ivp

    from dcmg.steady import network_steady_state

    from .test_reference_model import reference_rhs

    case = paper4_cases["4"]
    m, fs = fast_of(case)
    op = m.op
    n_fast = 4 + 5 + 4 + 4
    y_net = network_steady_state(Model(case.network, case.controller, op.replace(control_on=False)))
    lam0 = np.array([-0.167, -1.998, -0.272, -0.273])

    def full(lam, z):
        return np.concatenate([z, lam, np.zeros(4)])

    def f(z, lam):
        return reference_rhs(case, op, full(lam, z))[:n_fast]

    def M_full(lam):
        sol = solve_ivp(lambda t, z: f(z, lam), (0.0, 200.0), y_net[:n_fast], method="BDF",
                        rtol=1e-10, atol=1e-10)
        z = so.fsolve(f, sol.y[:, -1], args=(lam,), xtol=1e-14, full_output=True)[0]
        r = f(z, lam)
        assert np.max(np.abs(r[:13])) < 1e-8 and np.max(np.abs(r[13:])) < 1e-8   # at rest
        c = case.controller
        return C.sigma(lam, c.K_I, c.D_I) - z[:4] / case.network.I_rated

    h = 1e-5
    D = np.column_stack([(M_full(lam0 + h * e) - M_full(lam0 - h * e)) / (2 * h) for e in np.eye(4)])
    S = cert.dM_sym(fs, fs.solve(lam0[None], tol=1e-12))[0]
    np.testing.assert_allclose(S, 0.5 * (D + D.T), atol=1e-5)
    regulating = [0, 2, 3]
    assert np.max(np.abs(D[regulating])) < 1e-3                # rows of the regulating DGs vanish
    a = D[1, regulating]
    d = D[1, 1]
    closed = d / 2 - np.sqrt((d / 2) ** 2 + np.sum((a / 2) ** 2))
    assert np.isclose(np.linalg.eigvalsh(S)[0], closed, atol=1e-3)
    assert closed < 0                                          # so Assumption 4 fails there


def one_dg_case(**ctrl):
    raw = {
        "case": {"name": "one", "V_n": 48.0},
        "bus": [{"name": "B", "C": 2e-3}],
        "dg": [{"name": "G", "bus": "B", "I_rated": 10.0, "R": 0.1, "L": 2e-4}],
        "load": [{"name": "D", "bus": "B", "G": 0.15, "I_cte": 1.0}],
        "communication": {"links": []},
        "controller": {"alpha": 1e-11, "B_v": 1e-5, **ctrl},
    }
    return case_of(raw)


def test_one_dg_closed_forms():
    case = one_dg_case()
    _, fs = fast_of(case)
    c = case.controller
    R, G, Ic, Lam = 0.1, 0.15, 1.0, 0.1
    lam = np.array([[-1.5], [-0.21], [-0.18], [1.5]])  # band: lambda in [-0.23, -0.16]
    sol = fs.solve(lam, tol=1e-13)
    S = cert.dM_sym(fs, sol)[:, 0, 0]
    sig = C.sigma(lam[:, 0], 1.0, 1.0)
    dsig = C.d_sigma(lam[:, 0], 1.0)
    for k in range(lam.shape[0]):
        v = sol.v[k, 0]
        if abs(v) > 1e3:  # deep saturation: u = V* +- D1 exactly, h^I closed form, dM = sigma'
            u = c.V_star + np.sign(v) * c.D1[0]
            assert np.isclose(sol.I_G[k, 0], (G * u + Ic) / (1 + R * G), rtol=1e-12)
            assert np.isclose(S[k], dsig[k], rtol=1e-9)
        else:  # in the band: v from the scalar steady-state equation, dM from its derivative

            def f(x, k=k):
                u = c.V_star + c.D1[0] * np.tanh(x / c.D1[0])
                g = (C.rho(x, 1e-11, c.b, c.v_pos, c.v_neg) + 1e-5) * x
                return g / c.K_v[0] - (sig[k] - Lam * (G * u + Ic) / (1 + R * G))

            vb = so.brentq(f, -50, 50, xtol=1e-14)
            assert np.isclose(v, vb, rtol=1e-8, atol=1e-10)
            w1 = C.d_omega1(vb, c.D1[0])
            gp = C.d_gamma(vb, 1e-11, c.b, c.v_pos, c.v_neg) + 1e-5
            dM = dsig[k] * (gp / c.K_v[0]) / (Lam * G * w1 / (1 + R * G) + gp / c.K_v[0])
            assert np.isclose(S[k], dM, rtol=1e-7)
    assert np.any(np.abs(sol.v) > 1e3) and np.any(np.abs(sol.v) < 10)


@pytest.mark.parametrize("A,ok", [
    (np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]]), True),                    # path
    (np.array([[0, 1, 1], [1, 0, 1], [1, 1, 0]]), True),                    # ring / complete
    (np.array([[0, 1, 1, 1], [1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]]), True),  # star
    (np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]), False),  # 2 components
    (np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]]), False),                   # directed cycle
    (np.array([[0.0]]), True),                                              # one DG
])
def test_graph_checks(A, ok):
    r = cert.graph_check(A)
    assert r["passed"] is ok
    if np.allclose(A, A.T) and A.shape[0] == 3 and ok:
        assert r["algebraic_connectivity"] > 0


def test_path_graph_algebraic_connectivity():
    n = 5
    A = np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)
    assert np.isclose(cert.graph_check(A)["algebraic_connectivity"], 2 - 2 * np.cos(np.pi / n))


def test_worst_case_search_finds_a_planted_failure():
    x0 = np.array([0.7, -1.3, 0.4])
    w = 0.05

    def f(X):  # a smooth bowl that is negative only in a narrow well at its bottom
        d2 = np.sum((X - x0[:, None]) ** 2, axis=0)
        return 0.3 + 0.1 * d2 - 0.5 * np.exp(-d2 / (2 * w * w))

    rng = np.random.default_rng(0)
    assert np.min(f(rng.uniform(-2, 2, (3, 2000)))) > 0  # plain sampling misses it
    x, fx, nfev = cert.worst_case(f, [(-2, 2)] * 3, seed=0, maxiter=200, popsize=30)
    assert fx < 0 and np.linalg.norm(x - x0) < 3 * w


def test_certificate_keys_and_consistency(paper4_cases):
    c = cert.certify(paper4_cases["4"], points=41, samples=100, maxiter=15)
    d = c.to_dict()
    assert set(d) >= {"assumption1", "assumption2", "assumption4", "bounds", "passed"}
    assert set(d["assumption2"]) >= {"passed", "epsilon_s", "ratio"}
    assert set(d["assumption4"]) >= {"passed", "min_eig", "witness_lambda", "points"}
    assert set(d["bounds"]) >= {"nu", "Phi", "gamma", "rate"}
    assert d["assumption1"]["passed"]
    a4 = d["assumption4"]
    assert a4["passed"] == (a4["min_eig"] > 0 and a4["not_converged"] == 0)
    if a4["verdict"] == "fails":  # the witness is a real failure: recompute S there
        _, fs = fast_of(paper4_cases["4"])
        S = cert.dM_sym(fs, fs.solve(np.array(a4["witness_lambda"])[None]))[0]
        assert np.isclose(np.linalg.eigvalsh(S)[0], a4["min_eig"], rtol=1e-6)
        assert a4["min_eig"] <= 0 and len(a4["witness_lambda"]) == 4
    # saturation makes the inner integrator slow: alpha + B_v = 1e-5 per tau = 1 s
    assert np.isclose(d["assumption2"]["epsilon_s"], 1 / (1e-11 + 1e-5), rtol=1e-3)
    assert d["bounds"]["nu"] == 0.0  # D2 = 0: no proportional channel
    df = c.to_frame()
    assert {"set", "min_eig", "dd_margin"} <= set(df.columns) and len(df) == 41 + 4 * 41 + 100 + 1


def test_not_converged_points_are_never_a_pass(paper4_cases, monkeypatch):
    case = paper4_cases["5"]
    real = FastSubsystem.solve

    def flaky(self, lam, *a, **kw):
        out = real(self, lam, *a, **kw)
        out.converged = out.converged.copy()
        out.converged[::7] = False
        return out

    monkeypatch.setattr(FastSubsystem, "solve", flaky)
    c = cert.certify(case.replace(controller=case.controller.replace(
        B_lambda=np.full(4, 50.0))), points=21, samples=20, search=False)
    a4 = c.assumption4
    assert a4["not_converged"] > 0 and not a4["passed"] and "not evaluated" in a4["note"]
    # B_lambda = 50 makes every evaluated point pass: only the unevaluated ones block the verdict
    assert a4["min_eig"] > 0 and a4["verdict"] == "not evaluated" and a4["witness_lambda"] is not None
    a2 = c.assumption2
    assert a2["not_converged"] > 0 and not a2["passed"] and "not evaluated" in a2["note"]
    assert c.bounds["not_converged"] > 0 and not c.passed


def test_strong_virtual_leakage_makes_M_monotone(paper4_cases):
    """Remark 4: a large enough B_lambda dominates the inter-dependencies."""
    case = dcmg.load_case("paper4", scheme="5", overrides={"controller.B_lambda": 3.0})
    c = cert.certify(case, points=41, samples=200, maxiter=15)
    assert c.assumption4["passed"] and c.assumption4["min_eig"] > 0


def test_cli_certify(tmp_path):
    r = CliRunner().invoke(cli, ["certify", "paper4", "-s", "2", "--points", "21", "--samples",
                                 "50", "--no-search", "--json", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["passed"] is False and d["assumption4"]["points"] == 21 + 4 * 21 + 50
    for f in ("certificate.json", "points.csv", "monotonicity.png"):
        assert (tmp_path / f).stat().st_size > 0
    for bad in (["--lambda-min", "1", "--lambda-max", "0"], ["--seed", "-1"],
                ["--threshold", "nan"], ["--threshold", "-1"], ["--points", "1"]):
        r = CliRunner().invoke(cli, ["certify", "paper4", *bad])
        assert r.exit_code == 2, (bad, r.output)
        assert "Traceback" not in r.output


def test_case_study_1_table(tmp_path):
    cs = dcmg.case_study_1("paper4", schemes=["1", "5"], points=21, samples=20, search=False)
    df = cs.to_frame()
    assert list(df.index) == ["1", "5"]
    assert df.loc["1", "paper_assumption4"] == "fails" and df.loc["5", "paper_assumption4"] == "holds"
    for s in ("1", "5"):  # agreement follows from the two verdicts
        ours = cs.certificates[s].assumption4["passed"]
        paper = df.loc[s, "paper_assumption4"] in ("holds", "likely holds")
        assert df.loc[s, "agreement"] == ("agrees" if ours == paper else "differs")
    cs.save(tmp_path)
    assert (tmp_path / "case_study_1.png").exists() and (tmp_path / "scheme-5" / "points.csv").exists()
