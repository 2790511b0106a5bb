"""The proof mode of the certificate (dcmg.analysis.proof, dcmg.numerics.branch_bound).

References: constructed maps whose monotonicity is known by hand; the sampled certificate's
quasi-steady states and their sensitivities (damped Newton and a numerical implicit-function solve,
dcmg.steady.quasi_steady), which share no formula with the proof's chart; the rules between the
answers (a refutation's witness is a sampled counterexample, a proof never meets one)."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dcmg import load_case
from dcmg.analysis.certificate import evaluate
from dcmg.analysis.equilibrium import equilibrium
from dcmg.analysis.proof import Chart, prove_fast
from dcmg.analysis.theorem2 import honest_rate
from dcmg.errors import SolverError
from dcmg.model import Model
from dcmg.model.events import normal_operation
from dcmg.numerics.branch_bound import Bounds, branch_and_bound
from dcmg.numerics.intervals import Interval
from dcmg.numerics.verified import min_eig_lower, rayleigh_upper
from dcmg.steady import with_lambda_star
from dcmg.steady.quasi_steady import FastSubsystem

from .conftest import case_of, random_grid

# --- constructed maps: M(x) = A x + c tanh(x), S(x) = sym(A) + c diag(sech^2 x) -----------------

def _map_problem(A, c):
    As = 0.5 * (A + A.T)
    n = A.shape[0]
    ii = np.arange(n)

    def S_of(X: Interval) -> Interval:
        S = Interval(np.broadcast_to(As, X.shape[:1] + (n, n)).copy())
        S[:, ii, ii] = S[:, ii, ii] + c * X.sech2()
        return S

    def enclose(lo, hi):
        S = S_of(Interval(lo, hi))
        mid = np.linalg.eigvalsh(S.mid)[:, 0]
        return Bounds(excluded=np.zeros(lo.shape[0], bool), lower=min_eig_lower(S),
                      estimate=mid, score=np.zeros_like(lo))

    def refute(p):
        S = S_of(Interval(p))
        q = np.linalg.eigh(S.mid)[1][:, :, 0]
        return rayleigh_upper(S, q), np.ones(p.shape[0], bool)

    return enclose, refute, As


def test_a_constructed_monotone_map_is_proved():
    A = np.array([[2.0, 0.5, -0.3], [0.1, 1.5, 0.2], [0.0, -0.4, 1.0]])
    enclose, refute, As = _map_problem(A, c=0.7)
    assert np.linalg.eigvalsh(As)[0] > 0          # monotone by hand: sym(A) > 0, c >= 0
    r = branch_and_bound(enclose, refute, -3 * np.ones(3), 3 * np.ones(3), budget_s=60)
    assert r.verdict == "proved"
    assert 0 < r.lower <= np.linalg.eigvalsh(As)[0] + 0.7 + 1e-12


def test_a_constructed_non_monotone_map_is_refuted_at_a_true_counterexample():
    # sym(A) has eigenvalue -0.5: S(0) = sym(A) + I is positive definite, S(x) for large |x| not
    A = np.array([[-0.5, 0.0], [0.0, 2.0]])
    enclose, refute, As = _map_problem(A, c=1.0)
    r = branch_and_bound(enclose, refute, -4 * np.ones(2), 4 * np.ones(2), budget_s=60)
    assert r.verdict == "refuted"
    x = r.witness
    S = As + np.diag(1.0 / np.cosh(x) ** 2)
    assert np.linalg.eigvalsh(S)[0] < 0                 # checked without intervals
    assert np.linalg.eigvalsh(S)[0] <= r.witness_upper + 1e-12
    # the same map over a box where it is monotone (|x| < artanh-bound: sech^2 > 0.5)
    r = branch_and_bound(enclose, refute, -0.8 * np.ones(2), 0.8 * np.ones(2), budget_s=60)
    assert r.verdict == "proved"


def test_a_map_on_the_edge_stays_undecided_within_its_budget():
    # lambda_min(S) -> 0 only as |x| -> infinity: never refuted, proved only with unbounded work
    A = np.array([[0.0, 0.0], [0.0, 1.0]])
    enclose, refute, _ = _map_problem(A, c=1.0)
    r = branch_and_bound(enclose, refute, -40 * np.ones(2), 40 * np.ones(2), budget_s=1.0,
                         min_width=1e-3)
    assert r.verdict in ("undecided", "proved")
    if r.verdict == "undecided":
        assert r.left_lo.shape[0] > 0 and r.decided_fraction < 1


# --- the chart of the fast subsystem ------------------------------------------------------------

def _fast(case):
    try:
        case = with_lambda_star(case)
        eq = equilibrium(case, loadability=False)
    except SolverError:                # a random grid whose load the DGs cannot carry
        assume(False)
    model = Model(case.network, case.controller, normal_operation(case))
    fs = FastSubsystem(model, start=eq.y)
    return fs, eq.block("lambda")[fs.dgs]


def _check_enclosures(fs, lam_eq, rng, n_boxes=6, per_box=8):
    """Boxes of p around sampled quasi-steady states: each state's S (Newton + numerical implicit
    function theorem) lies in the box's enclosure and its smallest eigenvalue above the bound."""
    ch = Chart(fs, -2.0, 2.0)
    assert not ch.reasons
    m = fs.m
    for _ in range(n_boxes):
        centre = rng.uniform(-2, 2, m)
        h = 10.0 ** rng.uniform(-3, 0)
        lam = np.clip(centre + rng.uniform(-h, h, (per_box, m)), -2, 2)
        r = evaluate(fs, lam, lam_eq, tol=1e-11)
        ok = r["converged"]
        if not ok.any():
            continue
        p = r["sol"].p[ok]
        if ch.pi:                       # the chart's q = k_p (Lambda I_G - lambda)
            sol = r["sol"]
            q = fs.k_p * (sol.I_G / fs.model.net.I_rated[fs.dgs] - sol.lam)[ok]
            p = np.concatenate([p, q], axis=1)
        lo, hi = p.min(0), p.max(0)
        e = ch.enclose(Interval(lo[None], hi[None]))
        assert not e["excluded"][0]
        S = r["S"][ok]
        tol = 1e-7 * (1 + np.abs(S))
        assert np.all(e["S"].lo[0] <= S + tol) and np.all(S - tol <= e["S"].hi[0])
        low = e["lower"][0]
        if np.isfinite(low):
            assert low <= np.min(r["min_eig"][ok]) + 1e-7


@pytest.mark.parametrize("scheme", ["1", "2", "4", "5", "pi"])
def test_chart_encloses_the_sampled_sensitivities_on_paper4(scheme):
    fs, lam_eq = _fast(load_case("paper4", scheme=scheme))
    _check_enclosures(fs, lam_eq, np.random.default_rng(sum(map(ord, scheme))))


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(2, 6), st.integers(0, 2), st.integers(0, 10_000))
def test_chart_encloses_the_sampled_sensitivities_on_random_grids(n_bus, extra, seed):
    raw, _, _ = random_grid(n_bus, extra, seed)
    fs, lam_eq = _fast(case_of(raw))
    _check_enclosures(fs, lam_eq, np.random.default_rng(seed), n_boxes=3, per_box=5)


@settings(max_examples=5, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(2, 4), st.integers(0, 10_000), st.floats(0.0, 3.0))
def test_the_proof_never_contradicts_a_sampled_counterexample(n_bus, seed, B_lambda):
    raw, _, _ = random_grid(n_bus, 1, seed)
    raw["controller"]["B_lambda"] = B_lambda
    fs, lam_eq = _fast(case_of(raw))
    rng = np.random.default_rng(seed)
    r = evaluate(fs, rng.uniform(-2, 2, (300, fs.m)), lam_eq)
    pr = prove_fast(fs, -2.0, 2.0, budget_s=3.0)
    sampled_neg = np.nanmin(np.where(r["converged"], r["min_eig"], np.nan)) < -1e-9
    if sampled_neg:
        assert pr.verdict != "proved"
    if pr.verdict == "refuted":           # the witness is a true counterexample
        w = evaluate(fs, np.array([pr.witness["lambda"]]), lam_eq)
        assert w["converged"][0] and w["min_eig"][0] < 0
        assert w["min_eig"][0] <= pr.witness["min_eig_upper"] + 1e-7
    if pr.verdict == "proved":
        assert pr.gamma_lower > 0
        ok = r["converged"]
        assert np.all(r["min_eig"][ok] >= pr.gamma_lower - 1e-9)


def test_paper4_scheme4_is_refuted_with_a_verified_witness(paper4_cases):
    fs, lam_eq = _fast(paper4_cases["4"])
    pr = prove_fast(fs, -2.0, 2.0, budget_s=60.0)
    assert pr.verdict == "refuted"
    w = evaluate(fs, np.array([pr.witness["lambda"]]), lam_eq)
    assert w["min_eig"][0] <= pr.witness["min_eig_upper"] + 1e-9 < 0
    assert np.all(np.array(pr.witness["lambda_lo"]) >= -2) and \
        np.all(np.array(pr.witness["lambda_hi"]) <= 2)


def test_the_pi_variant_is_refuted_at_a_true_counterexample():
    fs, lam_eq = _fast(load_case("paper4", scheme="pi"))
    r = evaluate(fs, np.random.default_rng(5).uniform(-2, 2, (200, fs.m)), lam_eq)
    start = r["lam"][np.nanargmin(np.where(r["converged"], r["min_eig"], np.nan))]
    pr = prove_fast(fs, budget_s=30.0, start_points=[start])
    assert pr.verdict == "refuted"
    w = evaluate(fs, np.array([pr.witness["lambda"]]), lam_eq)
    assert w["min_eig"][0] <= pr.witness["min_eig_upper"] + 1e-9 < 0


def test_proof_mode_scope_is_stated():
    from dcmg import with_constant_power

    fs, _ = _fast(with_constant_power(load_case("paper4", scheme="4"), 0.3))
    pr = prove_fast(fs, budget_s=5.0)
    assert pr.verdict == "not applicable" and any("constant-power" in r for r in pr.reasons)


# --- honest rates ------------------------------------------------------------------------------

def test_a_rate_bound_is_shown_only_where_it_bounds(paper4_cases):
    case = with_lambda_star(paper4_cases["4"])
    eq = equilibrium(case, loadability=False)
    model = Model(case.network, case.controller, normal_operation(case))
    A = model.jac(0.0, eq.y).toarray()[np.ix_(~model.held, ~model.held)]
    ev = np.linalg.eigvals(A)
    ev = np.delete(ev, np.argsort(np.abs(ev))[:len(model.invariants)])
    slow = -ev.real.max()
    for rate, passed, shown in [(0.5 * slow, True, True), (2 * slow, True, False),
                                (0.5 * slow, False, False)]:
        b = {"at_equilibrium": {"rate": rate}}
        honest_rate(b, model, eq.y, passed)
        assert b["slowest_mode_rate"] == pytest.approx(slow, rel=1e-6)
        assert b["rate_bound"]["shown"] is shown
        assert (b["rate_bound"]["value"] is None) is (not shown)


def test_certify_cli_prove(tmp_path):
    from click.testing import CliRunner

    from dcmg.cli import cli as main

    r = CliRunner().invoke(main, ["certify", "paper4", "--scheme", "4", "--prove", "--points",
                                  "21", "--samples", "50", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    a4 = d["assumption4"]
    # the rule: a sampled counterexample is never proved away; a refutation has its witness
    assert a4["verdict"] == "fails" and a4["decided"] in ("refuted", "undecided")
    if a4["decided"] == "refuted":
        assert a4["passed"] is False and a4["proof"]["witness"]["min_eig_upper"] < 0
    rb = d["bounds"]["rate_bound"]
    assert rb["shown"] is False and rb["value"] is None
    r = CliRunner().invoke(main, ["certify", "paper4", "--scheme", "4", "--prove", "--points",
                                  "21", "--samples", "50", "--budget", "-1"])
    assert r.exit_code == 2 and "budget" in r.output


@pytest.mark.parametrize("scheme", ["2", "pi"])
def test_no_box_around_a_true_state_is_excluded(scheme):
    """Boxes of several widths around quasi-steady states (boundary ones included): none is
    excluded and each encloses the state's S (a review found PI boxes wrongly excluded)."""
    fs, _ = _fast(load_case("paper4", scheme=scheme))
    ch = Chart(fs, -2.0, 2.0)
    rng = np.random.default_rng(11)
    lam = rng.uniform(-2, 2, (150, fs.m))
    edge = rng.random(lam.shape) < 0.4
    lam = np.where(edge, np.sign(lam) * (2 - 10.0 ** rng.uniform(-10, -1, lam.shape)), lam)
    r = evaluate(fs, lam, np.zeros(fs.m))
    ok = r["converged"]
    sol = r["sol"]
    x = sol.p
    if ch.pi:
        x = np.concatenate([x, fs.k_p * (sol.I_G / fs.model.net.I_rated[fs.dgs] - sol.lam)], 1)
    x, S = x[ok], r["S"][ok]
    span = ch.box[1] - ch.box[0]
    for w in (1e-9, 1e-6, 1e-3, 3e-2):
        lo = x - w * span * rng.random(x.shape)
        hi = x + w * span * rng.random(x.shape)
        e = ch.enclose(Interval(lo, hi))
        assert not e["excluded"].any(), w
        tol = 1e-7 * (1 + np.abs(S))
        assert np.all((e["S"].lo <= S + tol) & (S - tol <= e["S"].hi)), w
