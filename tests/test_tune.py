"""Tuning to a certificate (dcmg.tune): its knob rules, its Pareto filter against the definition,
and its search against a brute force over the same knob (the certificate and the scenario's
metrics recomputed through the public API)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dcmg import certify, load_case, simulate, tune
from dcmg.analysis.compare import window_metrics
from dcmg.analysis.tune import pareto_front, parse_knobs
from dcmg.cli import cli
from dcmg.errors import InputError


def test_knob_rules():
    k = parse_knobs("controller.B_lambda,controller.alpha,dg.DG1.I_rated:5:20")
    assert [x.path for x in k] == ["controller.B_lambda", "controller.alpha", "dg.DG1.I_rated"]
    assert k[1].log and not k[0].log and (k[2].lo, k[2].hi) == (5.0, 20.0)
    assert k[1].value(k[1].bounds[0]) == pytest.approx(k[1].lo)
    # one scale rule for strings and tuples: the path's default unless :log or :lin is given
    assert parse_knobs([("controller.B_lambda", 0.01, 3)])[0].log is False
    assert parse_knobs("controller.K_v:1:5")[0].log and not parse_knobs("controller.K_v:1:5:lin")[0].log
    for bad, words in [("dg.DG1.I_rated", "no default range"), ("controller.k:3:1", "LO < HI"),
                       ("controller.B_v:0:5", "LO > 0"), ("controller.k,controller.k", "twice"),
                       ("controller.k:a:b", "numbers"), ("", "no knob"),
                       ([("controller.k", "a", 2)], "numbers"), ([("x",)], "tuple")]:
        with pytest.raises(InputError, match=words):
            parse_knobs(bad)


@settings(max_examples=60, deadline=None)
@given(arrays(float, st.tuples(st.integers(1, 25), st.integers(1, 3)),
              elements=st.integers(0, 4).map(float)))
def test_pareto_front_is_the_set_of_non_dominated_rows(F):
    keep = pareto_front(F)
    for i in range(F.shape[0]):
        dominated = any(np.all(F[j] <= F[i]) and np.any(F[j] < F[i]) for j in range(F.shape[0]))
        assert keep[i] == (not dominated)


def _brute(case, B):
    """Margin (sampled certificate, fixed samples) and sharing under the scenario's events."""
    ck = case.with_overrides({"controller.B_lambda": float(B)})
    m = certify(ck, points=21, samples=100, search=False).assumption4["min_eig"]
    w = [r for r in window_metrics(simulate(ck)) if r["control_on"]]
    return m, max(r["sharing_spread_end"] for r in w), all(r["u_outside_s"] == 0 for r in w)


def test_tune_recovers_the_brute_force_optimum():
    case = load_case("paper4", scheme="1")
    grid = np.linspace(0.0, 3.0, 7)
    brute = [_brute(case, B) for B in grid]
    feas = [(s, B) for B, (m, s, ok) in zip(grid, brute, strict=True) if m >= 0 and ok]
    best_grid = min(feas)[0]
    r = tune(case, "controller.B_lambda", objective="events", maxiter=2, popsize=3,
             points=21, samples=100, search=False)
    assert r.best_feasible
    B = r.best["controller.B_lambda"]
    m, s, ok = _brute(case, B)            # the design found, rechecked independently
    assert m >= 0 and ok
    assert s == pytest.approx(r.best_objective, rel=1e-6)
    assert s <= best_grid + 1e-9          # at least as good as the grid's best
    front = r.front
    assert front["front"].all() and len(front) >= 2
    assert set(front["verdict"]) <= {"unrefuted (sampled)", "fails (sampled)"}


def test_tune_cli(tmp_path):
    res = CliRunner().invoke(cli, ["tune", "paper4", "--scheme", "1", "--no-events", "--no-search",
                                   "--maxiter", "0", "--popsize", "2", "--json",
                                   "--out", str(tmp_path / "t")])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["objective"] == "nominal" and d["evaluations"] >= 2
    assert {p.name for p in (tmp_path / "t").iterdir()} >= {"tune.json", "candidates.csv",
                                                            "front.csv", "front.png"}
    res = CliRunner().invoke(cli, ["tune", "paper4", "--knobs", "dg.DG1.I_rated"])
    assert res.exit_code == 2 and "no default range" in res.output
    res = CliRunner().invoke(cli, ["tune", "paper4", "--no-events", "--objective", "events"])
    assert res.exit_code == 2 and "needs the scenario" in res.output
