"""Small-signal analysis: linearization, modes, participation factors, sweeps, export, CLI."""

import json

import numpy as np
import pytest
import scipy.io
from click.testing import CliRunner

import dcmg
from dcmg.analysis.eigen import eig, linear_model, modes_of, sweep
from dcmg.cli import cli, sweep_values
from dcmg.errors import InputError
from dcmg.model import Model
from dcmg.model.operating import Operating

from .conftest import case_of
from .test_jacobian import fd_jacobian


def test_rlc_eigenvalues_closed_form():
    R, L, C, G = 0.05, 1e-3, 2e-3, 0.01
    raw = {"case": {"name": "rlc", "V_n": 48.0}, "bus": [{"name": "B", "C": C}],
           "dg": [{"name": "G", "bus": "B", "I_rated": 10.0, "R": R, "L": L}],
           "load": [{"name": "D", "bus": "B", "G": G}], "communication": {"links": []}}
    case = case_of(raw)
    m = Model(case.network, case.controller, Operating.base(case.network, control_on=False))
    A, names, _ = linear_model(m, np.zeros(m.layout.n))
    assert names == ["I_G[G]", "V_N[B]"]
    lam, *_ = modes_of(A)
    expect = np.roots([1, R / L + G / C, (1 + R * G) / (L * C)])
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(expect), rtol=1e-12)


def test_laplacian_zero_eigenvalue_is_moved_by_the_leakages(paper4_cases):
    er = eig(paper4_cases["4"])
    y = er.y
    case = paper4_cases["4"]
    # without leakages the consensus layer keeps a zero eigenvalue (the zeta common mode)
    bare = case.controller.replace(B_v=np.zeros(4), B_zeta=np.zeros(4))
    A0, _, _ = linear_model(Model(case.network, bare, er.op), y)
    lam0 = np.linalg.eigvals(A0)
    assert np.min(np.abs(lam0)) < 1e-10
    # B_zeta moves it to -B_zeta / tau_d, B_v leaves only slow but stable modes
    lam = er.eigenvalues
    assert np.min(np.abs(lam + 1e-3 / 10.0)) < 1e-10
    assert er.stable and er.max_real < 0 and er.max_real > -1e-4


@pytest.mark.parametrize("opname", ["normal", "outage"])
def test_linearization_against_finite_differences(paper4_cases, opname):
    er = eig(paper4_cases["pi"], operating_point=opname)
    m = Model(er.case.network, er.case.controller, er.op)
    J = fd_jacobian(m, er.y)[np.ix_(er.keep, er.keep)]
    np.testing.assert_allclose(er.A, J, atol=2e-7 * np.abs(J).max())
    if opname == "outage":
        assert len(er.names) == 25 - 4  # DG1's current and controller states are held
        assert not any("[DG1]" in n for n in er.names)


def test_participation_factors(paper4_cases):
    er = eig(paper4_cases["4"])
    P = er.participation_complex
    np.testing.assert_allclose(P.sum(axis=0), 1.0, atol=1e-9)  # complex factors sum to one
    np.testing.assert_allclose(er.participation.sum(axis=0), 1.0, atol=1e-12)
    # p_ki = d lambda_i / d a_kk: check on a few well-separated modes
    A = er.A
    h = 1e-7
    for i in (0, er.least_damped, 10):
        k = int(np.argmax(np.abs(P[:, i])))
        Ap = A.copy()
        Ap[k, k] += h
        lp = np.linalg.eigvals(Ap)
        j = np.argmin(np.abs(lp - er.eigenvalues[i]))
        assert abs((lp[j] - er.eigenvalues[i]) / h - P[k, i]) < 1e-4 * max(1, abs(P[k, i]))


def test_slowest_and_least_damped(paper4_cases):
    er = eig(paper4_cases["4"])
    assert er.slowest == int(np.argmax(er.eigenvalues.real))
    ld = er.least_damped
    osc = np.abs(er.eigenvalues.imag) > 1e-6
    assert osc[ld] and er.damping[ld] == er.damping[osc].min()
    d = er.to_dict()
    assert {"eigenvalues", "max_real", "stable", "modes"} <= set(d)
    assert {"re", "im", "freq_hz", "damping", "participation"} <= set(d["modes"][0])
    assert np.allclose(list(d["equilibrium"]["lambda"].values()), -0.31, atol=5e-4)


def test_sweep_continuation_and_consistency(paper4_cases):
    case = paper4_cases["4"]
    vals = np.geomspace(0.1, 100, 12)
    sw = sweep(case, "controller.tau_p", vals, tie=["controller.tau_d"])
    assert sw.newton.sum() == 1  # time constants do not move the equilibrium: no re-solve
    assert sw.stable.all()
    k = 5
    ref = eig(dcmg.load_case("paper4", scheme="4", overrides={
        "controller.tau_p": vals[k], "controller.tau_d": vals[k]}))
    np.testing.assert_allclose(np.sort_complex(sw.eigenvalues[k]), np.sort_complex(ref.eigenvalues),
                               rtol=1e-7, atol=1e-9)
    # a parameter that moves the equilibrium is re-solved by continuation
    sk = sweep(case, "scale.G", [4.0, 5.0, 6.0])
    assert sk.newton.all()
    assert np.all(sk.residual < 1e-8)
    assert np.ptp(sk.lam[:, 0]) > 0.05  # the consensus value moves with the load


def test_alpha_invariance_at_the_normal_equilibrium(paper4_cases):
    sw = sweep(paper4_cases["4"], "controller.alpha", np.geomspace(1e-11, 50, 8))
    ev = np.sort(sw.eigenvalues.real, axis=1)
    assert np.max(np.ptp(ev, axis=0)) < 1e-6


def test_sweep_spec_parsing():
    p, v = sweep_values("controller.tau_p=0.1:100:4:log")
    assert p == "controller.tau_p" and np.allclose(v, [0.1, 1, 10, 100])
    p, v = sweep_values("controller.alpha=0:1:3")
    assert np.allclose(v, [0, 0.5, 1])
    for bad in ("controller.tau_p", "x=1:2", "x=a:2:3", "x=0:1:3:log", "x=1:2:0"):
        with pytest.raises(InputError):
            sweep_values(bad)


def test_export(tmp_path, paper4_cases):
    er = eig(paper4_cases["4"])
    er.save(tmp_path)
    z = np.load(tmp_path / "linear_model.npz")
    np.testing.assert_allclose(z["A"], er.A)
    assert list(z["states"]) == er.names
    mat = scipy.io.loadmat(tmp_path / "linear_model.mat")
    np.testing.assert_allclose(mat["A"], er.A)
    ss = er.to_statespace()
    np.testing.assert_allclose(np.sort_complex(ss.poles()), np.sort_complex(er.eigenvalues),
                               rtol=1e-8, atol=1e-10)
    assert ss.ninputs == 4 and ss.noutputs == len(er.names)


def test_cli_eig(tmp_path):
    r = CliRunner().invoke(cli, ["eig", "paper4", "--scheme", "4", "--json"])
    assert r.exit_code == 0
    d = json.loads(r.output)
    assert d["stable"] is True and len(d["eigenvalues"]) == 25
    r = CliRunner().invoke(cli, ["eig", "paper4", "--sweep", "controller.tau_p=1:10:3:log", "--tie",
                                 "controller.tau_d", "--json", "--out", str(tmp_path)])
    assert r.exit_code == 0
    d = json.loads(r.output)
    assert [round(p["value"], 6) for p in d["sweep"]] == [1.0, 3.162278, 10.0]
    assert {"value", "max_real", "stable", "eigenvalues"} <= set(d["sweep"][0])
    assert (tmp_path / "sweep_loci.png").exists() and (tmp_path / "eigenvalues.png").exists()
    r = CliRunner().invoke(cli, ["eig", "paper4", "--text"])
    assert r.exit_code == 2
    for bad in (["--sweep", "controller.tua=1:2:3"], ["--operating-point", "nope"],
                ["--sweep", "controller.tau_p=-1:2:3"]):
        r = CliRunner().invoke(cli, ["eig", "paper4", *bad])
        assert r.exit_code == 2, (bad, r.output)


def _overloaded_one_dg(alpha=1e-11):
    """One DG rated 1 A feeding a 1 S load: the load needs ~45 I_rated, sigma tops out at 2, so the
    integrator winds v deep below v_neg within a second (u pinned at V_min)."""
    raw = {"case": {"name": "overload", "V_n": 48.0}, "bus": [{"name": "B", "C": 2e-3}],
           "dg": [{"name": "G", "bus": "B", "I_rated": 1.0, "R": 0.05, "L": 1e-3}],
           "load": [{"name": "D", "bus": "B", "G": 1.0}], "communication": {"links": []},
           "controller": {"alpha": alpha, "B_v": 1e-5}, "scenario": {"t_end": 5.0}}
    return case_of(raw)


@pytest.mark.parametrize("alpha", [1e-11, 0.5, 50.0])
def test_frozen_state_linearization_closed_form(alpha):
    """At a state deep in saturation omega1' = 0 and rho' = 0, so v decouples and the frozen
    Jacobian has the eigenvalue -(alpha + B_v) / tau exactly; the state is not an equilibrium."""
    case = _overloaded_one_dg(alpha)
    er = eig(case, state_at=5.0)
    c = case.controller
    lay = er.case.network
    v = er.y[er.names.index("v[G]")]
    assert v < c.v_neg - 10 * c.D and not er.equilibrium          # deep below the lower knee
    target = -(alpha + 1e-5) / c.tau[0]
    assert np.min(np.abs(er.eigenvalues - target)) <= 1e-9 * max(1.0, abs(target))
    m = Model(er.case.network, er.case.controller, er.op)
    np.testing.assert_allclose(er.A, fd_jacobian(m, er.y)[np.ix_(er.keep, er.keep)],
                               atol=1e-6 * np.abs(er.A).max())
    assert np.isclose(er.residual, np.max(np.abs(m.rhs(0.0, er.y))), rtol=1e-12) and er.residual > 0
    assert "not an equilibrium" in er.operating_point and lay.n_dg == 1


def test_frozen_state_sweep_keeps_the_state():
    case = _overloaded_one_dg()
    alphas = np.array([1e-11, 1.0, 10.0])
    sw = sweep(case, "controller.alpha", alphas, state_at=5.0)
    assert not sw.newton.any()
    assert np.allclose(sw.lam, sw.lam[0]) and "not an equilibrium" in sw.operating_point
    for a, ev in zip(alphas, sw.eigenvalues, strict=True):
        assert np.min(np.abs(ev + (a + 1e-5))) <= 1e-9 * max(1.0, a)
    with pytest.raises(InputError, match="state_at"):
        eig(case, state_at=5.0, at=1.0)
    with pytest.raises(InputError, match="state_at"):
        eig(case, state_at=50.0)
