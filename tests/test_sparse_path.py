"""The compiled sparse LU, the refined solves, the error norm over moving states, per-group
tolerances, the status of a window and the scipy cross-check methods."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.casefile import build_case
from dcmg.cli import cli
from dcmg.errors import InputError, SolverError
from dcmg.generate import generate
from dcmg.model import Model
from dcmg.model import integrate as I
from dcmg.model.events import case_windows
from dcmg.model.integrate import Options, integrate_window
from dcmg.numerics import plan as P
from dcmg.numerics import rosenbrock as R
from dcmg.numerics import sparselu as SLU
from dcmg.steady import network_steady_state, with_lambda_star

from .conftest import case_of


def _random_pattern(rng, n, density):
    A = sp.random(n, n, density=density, random_state=rng, format="csc")
    A.data = rng.normal(size=A.nnz)
    return A


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 60), st.floats(0.0, 0.2), st.floats(1e-3, 1e3), st.integers(0, 2**31))
def test_sparse_lu_solves_like_superlu(n, density, d, seed):
    """``W = d I - J`` on random patterns (an asymmetric one: the filled pattern is the
    symmetrized one's); diagonally dominant where the static pivot must be exact."""
    rng = np.random.default_rng(seed)
    J = _random_pattern(rng, n, density)
    J = (J - sp.diags(np.abs(J).sum(1).A1 + 1.0)).tocsc()      # -J diagonally dominant
    sym = SLU.analyse(J.indices, J.indptr, n)
    val = np.empty(sym.nnz)
    SLU.assemble(val, J.data, sym.jmap, sym.diag, d)
    row, rd = SLU.factor_with(sym, val, d)
    assert row == -1
    b = rng.normal(size=n)
    W = (d * sp.identity(n) - J).tocsc()
    x = SLU.solve_with(sym, val, rd, b)
    np.testing.assert_allclose(x, spla.spsolve(W, b), rtol=1e-9, atol=1e-12)


def test_sparse_lu_refuses_a_zero_pivot_and_leaves_out_entries():
    J = sp.csc_matrix(np.array([[1.0, 2.0, 0.0], [3.0, 1.0, 1.0], [0.0, 1.0, 5.0]]))
    sym = SLU.analyse(J.indices, J.indptr, 3, perm=np.arange(3))
    val = np.empty(sym.nnz)
    SLU.assemble(val, J.data, sym.jmap, sym.diag, 1.0)      # W[0, 0] = 1 - 1 = 0
    assert SLU.factor_with(sym, val, 1.0)[0] == 0
    keep = np.ones(J.nnz, bool)
    keep[np.flatnonzero(J.data == 3.0)] = False              # W without J[1, 0]
    sym = SLU.analyse(J.indices, J.indptr, 3, keep=keep)
    val = np.empty(sym.nnz)
    SLU.assemble(val, J.data, sym.jmap, sym.diag, 10.0)
    row, rd = SLU.factor_with(sym, val, 10.0)
    assert row == -1
    Wk = 10.0 * np.eye(3) - J.toarray()
    Wk[1, 0] = 0.0
    b = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(SLU.solve_with(sym, val, rd, b),
                               np.linalg.solve(Wk, b), rtol=1e-12)


def _feeder_window(buses, seed, k=-1):
    case = with_lambda_star(build_case(generate(buses, max(2, buses // 10), seed=seed), "f"))
    wins = case_windows(case)
    m0 = Model(case.network, case.controller, wins[0].op.replace(control_on=False))
    y0 = network_steady_state(m0)
    w = wins[k]
    return Model(case.network, case.controller, w.op), y0, w


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dense_sparse_and_refined_paths_agree(seed):
    """One method, three linear solvers: the same steps and the same trajectory to well within
    the tolerance, on random feeders (the ring of DGs makes the refined path differ from the
    full LU by the couplings it leaves out of W)."""
    m, y0, w = _feeder_window(40, seed)
    assert I.inter_dg_couplings(m).any()
    t = np.linspace(w.start, w.start + 0.5, 21)
    out = {}
    for solver in ("dense", "sparse", "refined"):
        o = Options(rtol=1e-7, atol=1e-7, solver=solver)
        assert I.plan(m, o).kind == {"dense": 0, "sparse": 1, "refined": 2}[solver]
        out[solver] = integrate_window(m, y0, w.start, w.start + 0.5, t, o)
        assert out[solver].status == 0
    scale = np.maximum(np.abs(out["dense"].Y).max(0), 1e-3)
    n_dense = int(out["dense"].stats[0])
    for s in ("sparse", "refined"):
        # rounding differences between the LUs can move the accepted steps of a window with many
        # rejections: the steps agree to 1 %, the trajectories to the global error of rtol 1e-7
        assert abs(int(out[s].stats[0]) - n_dense) <= max(2, n_dense // 100)
        assert np.max(np.abs(out[s].Y - out["dense"].Y) / scale) < 1e-5
    assert out["refined"].stats[6] > 0            # it did refine


def test_refined_path_falls_back_to_the_full_lu_for_huge_steps():
    """With steps of seconds the splitting iteration cannot converge; those steps use the full
    LU, and the end state is the full LU's."""
    m, y0, w = _feeder_window(40, 0)
    o = Options(rtol=1e-3, atol=1e-3, solver="refined")
    r = integrate_window(m, y0, w.start, w.start + 200.0, np.array([w.start + 200.0]), o)
    q = integrate_window(m, y0, w.start, w.start + 200.0, np.array([w.start + 200.0]),
                         Options(rtol=1e-3, atol=1e-3, solver="sparse"))
    assert r.status == 0 and r.stats[7] > 0
    np.testing.assert_allclose(r.y, q.y, rtol=1e-3, atol=1e-2)


def test_error_norm_ignores_held_states():
    e = np.array([1.0, 0.0, 0.0, 1.0])
    y = np.zeros(4)
    atol = np.ones(4)
    assert R._wrms(e, y, y, 0.0, atol, np.ones(4)) == pytest.approx(np.sqrt(0.5))
    assert R._wrms(e, y, y, 0.0, atol, np.array([1.0, 0, 0, 1])) == pytest.approx(1.0)


def _rlc(extra_dgs):
    raw = {"case": {"name": "rlc", "V_n": 48.0}, "bus": [{"name": "B", "C": 1e-3}],
           "dg": [{"name": "G", "bus": "B", "I_rated": 10.0, "R": 0.3, "L": 1e-3}]
           + [{"name": f"X{k}", "bus": "B", "I_rated": 10.0, "R": 0.3, "L": 1e-3}
              for k in range(extra_dgs)],
           "load": [{"name": "D", "bus": "B", "G": 0.05}],
           "communication": {"links": [["G", f"X{k}"] for k in range(extra_dgs)]},
           "scenario": {"t_end": 1.0}}
    if extra_dgs:
        raw["event"] = [{"t": 0.0, "action": "disconnect", "target": f"dg.X{k}"}
                        for k in range(extra_dgs)]
    return case_of(raw)


def test_held_units_do_not_change_the_steps():
    """Disconnected DGs add held states; the steps (and the answer) must not depend on them.
    (Counted in the norm, the 20 held states of 25 would dilute it by sqrt(5): about 20 % fewer
    steps. One step of difference is rounding: the small case runs on the dense LU.)"""
    runs = [dcmg.simulate(_rlc(k), t_end=0.05, t_eval=np.linspace(0, 0.05, 11), rtol=1e-6,
                          atol=1e-6) for k in (0, 5)]
    assert abs(runs[0].stats["steps"] - runs[1].stats["steps"]) <= 1
    np.testing.assert_allclose(runs[1].block("V_N"), runs[0].block("V_N"), rtol=1e-7)


def test_per_group_tolerances():
    m, _, _ = _feeder_window(20, 0)
    lay = m.layout
    a = I.atol_vector(lay, {"A": 1e-3, "V": 1e-5, "lambda": 1e-9}, default=1e-6)
    assert np.all(a[lay.I_G] == 1e-3) and np.all(a[lay.I_E] == 1e-3)
    assert np.all(a[lay.V_N] == 1e-5)
    assert np.all(a[lay.lam] == 1e-9)
    assert np.all(a[lay.v] == 1e-6) and np.all(a[lay.zeta] == 1e-6)      # ctrl not given
    with pytest.raises(ValueError, match="unknown state group 'volts'"):
        I.atol_vector(lay, {"volts": 1e-3})
    case = dcmg.load_case("paper4")
    loose = dcmg.simulate(case, t_end=2.0, atol={"ctrl": 1e-2})
    tight = dcmg.simulate(case, t_end=2.0, atol={"ctrl": 1e-9})
    assert tight.stats["steps"] > loose.stats["steps"]
    with pytest.raises(InputError, match="unknown state group"):
        dcmg.simulate(case, t_end=2.0, atol={"ohm": 1e-3})


def test_cli_method_and_atol(tmp_path):
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--t-end", "2", "--no-figures",
                                 "--out", str(tmp_path / "o"), "--atol", "A=1e-5,V=1e-6",
                                 "--method", "ros34pw2"])
    assert r.exit_code == 0, r.output
    assert "ROS34PW2" in r.output
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--atol", "amps=1e-5",
                                 "--out", str(tmp_path / "p")])
    assert r.exit_code == 2 and "amps=1e-5" in r.output


def test_max_steps_is_a_status_with_a_message():
    case = dcmg.load_case("paper4")
    with pytest.raises(SolverError, match="too many steps"):
        dcmg.simulate(case, max_steps=50)
    assert I.Status(-1).message.startswith("too many steps")


@pytest.mark.parametrize("method", ["bdf", "radau", "ros34pw2"])
def test_cross_check_methods_agree_with_the_default(method):
    """scipy's methods (same windows, events and outputs) and the W-method agree with Rodas3
    to their tolerance on the paper's scenario."""
    case = dcmg.load_case("paper4")
    t = np.linspace(0, 12, 241)
    ref = dcmg.simulate(case, t_end=12.0, t_eval=t, rtol=1e-9, atol=1e-9)
    run = dcmg.simulate(case, t_end=12.0, t_eval=t, rtol=1e-7, atol=1e-7, method=method)
    scale = np.maximum(np.abs(ref.y).max(0), 1e-3)
    assert np.max(np.abs(run.y - ref.y) / scale) < 1e-4
    assert method.upper()[:3] in run.stats["method"].upper()


def test_refined_path_without_a_full_lu_halves_the_step(monkeypatch):
    """Where the full LU is too large to keep, a step whose refinement fails is retried smaller;
    the answer is the full LU's all the same."""
    monkeypatch.setattr(P, "FULL_OPS_MAX", 0)
    m, y0, w = _feeder_window(40, 0)
    o = Options(rtol=1e-3, atol=1e-3, solver="refined")
    assert I.plan(m, o).full is None
    r = integrate_window(m, y0, w.start, w.start + 200.0, np.array([w.start + 200.0]), o)
    q = integrate_window(m, y0, w.start, w.start + 200.0, np.array([w.start + 200.0]),
                         Options(rtol=1e-3, atol=1e-3, solver="sparse"))
    assert r.status == 0 and r.stats[8] > 0 and r.stats[7] == 0
    np.testing.assert_allclose(r.y, q.y, rtol=1e-3, atol=1e-2)
