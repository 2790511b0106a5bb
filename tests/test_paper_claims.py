"""The claim builders of the case studies on constructed inputs: runs and certificates made to
behave exactly as the paper describes must reproduce, and each planted departure must be caught
(with a reason that names it)."""

import types

import numpy as np
import pytest

import dcmg
from dcmg import Trajectory
from dcmg.controllers.nested_functions import omega2, sigma
from dcmg.model import Layout
from dcmg.model.events import windows
from dcmg.paper import cs1, cs2
from dcmg.paper.claims import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED
from dcmg.paper.context import Context
from dcmg.paper.measure import window_stats

EVENTS = (10.0, 50.0, 75.0, 100.0, 150.0, 220.0, 300.0, 370.0)


def _run(scheme, onset=1.0, lam_out=0.0, err_out=(0.0, 0.0), spike=0.3, carry=False,
         pi_edge=False):
    """A Scheme run as the paper tells it: voltages at a saturation level only in the DG1-out
    (DG2 from 150 + onset s) and Load4-out (DG4 from 300 + onset s) windows, zero integration
    errors at the window ends except ``err_out`` in the two outages, lambda = 0 except ``lam_out``
    in the outages, and a current spike of ``spike`` ratings right after each breaker event."""
    case = dcmg.load_case("paper4", scheme=scheme)
    c, net = case.controller, case.network
    wins = windows(net, case.scenario)
    dense = np.concatenate([e + np.linspace(0.0, 3.0, 3001) for e in EVENTS])
    t = np.unique(np.concatenate([np.linspace(0, 400, 4001), dense]))
    idx = np.searchsorted([w.start for w in wins], t, side="right") - 1
    lay = Layout.of(net, c)
    out1 = (t >= 150) & (t < 220)
    out4 = (t >= 300) & (t < 370)
    u = np.full((t.size, 4), c.V_star)
    lo, hi = c.V_min + c.v_tol, c.V_max - c.v_tol
    if not pi_edge:
        u[out1, 1] = np.maximum(lo - 0.05, lo + 1.0 - (t[out1] - 150.0) / onset)
        u[out4, 3] = np.minimum(hi + 0.05, hi - 1.0 + (t[out4] - 300.0) / onset)
    else:
        u[out1, 1] = lo - 0.01                          # the PI run at the lower band edge
    if carry:
        u[(t >= 220) & (t < 260), 1] = lo - 0.05       # DG2 stays saturated after DG1 returns
    lam = np.zeros((t.size, 4))
    lam[out1 | out4] = lam_out
    ctrl_on = t >= 10.0
    err = np.zeros((t.size, 4))
    err[out1] = err_out[0]
    err[out4] = err_out[1]
    I = (sigma(lam, c.K_I, c.D_I) + err) * net.I_rated
    I[~ctrl_on] = 0.7 * net.I_rated
    for e in (150.0, 220.0, 300.0, 370.0):
        I[:, 2] += spike * net.I_rated[2] * np.exp(-((t - e - 0.02) / 0.005) ** 2)
    I[out1, 0] = 0.0
    y = np.zeros((t.size, lay.n))
    y[:, lay.I_G], y[:, lay.lam] = I, lam
    ends = np.array([y[np.flatnonzero(idx == k)[-1]] for k in range(len(wins))])
    return Trajectory(case=case, t=t, y=y, u=u, window_index=idx, windows=wins,
                      window_end_states=ends)


def _with_v(tr):
    """Set each DG's inner state v to the value that gives its voltage u (u = V* + D1 tanh(v / D1)
    - omega2): "saturated" is defined on v (docs/model.md), and these runs are told in u."""
    c, net, lay = tr.case.controller, tr.case.network, tr.layout
    w2 = c.D2 * omega2(tr.y[:, lay.lam], tr.y[:, lay.I_G], 1.0 / net.I_rated, 1.0, c.k_p)
    x = np.clip((tr.u - c.V_star + w2) / c.D1, -1 + 1e-15, 1 - 1e-15)
    tr.y[:, lay.v] = c.D1 * np.arctanh(x)
    for k in range(len(tr.windows)):
        tr.window_end_states[k] = tr.y[np.flatnonzero(tr.window_index == k)[-1]]
    return tr


def _cs2(**over):
    base = {"4": {}, "5": {"onset": 0.5, "lam_out": 0.1, "err_out": (0.16, 0.30)},
            "pi": {"spike": 0.15}}
    trajs = {k: _run(k, **{**kw, **over.get(k, {})}) for k, kw in base.items()}
    if "pi_edge" not in over.get("pi", {}):   # the PI run stays away from the band edges
        trajs["pi"].u[:] = np.clip(trajs["pi"].u, 46.5, 49.5)
    trajs = {k: _with_v(tr) for k, tr in trajs.items()}
    data = {"trajs": trajs, "stats": {s: window_stats(tr) for s, tr in trajs.items()}}
    return {c.id: c for c in cs2.claims(data, Context())}


def test_a_run_as_the_paper_describes_reproduces_every_cs2_claim():
    v = {k: c.verdict for k, c in _cs2().items()}
    assert set(v.values()) == {REPRODUCED}, {k: x for k, x in v.items() if x != REPRODUCED}


def test_planted_departures_are_caught():
    c = _cs2(**{"4": {"carry": True}})
    s = c["cs2_s4_saturation"]
    assert s.verdict == NOT_REPRODUCED and "220-300 s: carried over" in s.reason
    c = _cs2(**{"pi": {"spike": 0.27}})                    # only 10 % lower than Scheme 4
    assert c["cs2_pi_peaks"].verdict == NOT_REPRODUCED and c["cs2_pi_peaks"].finding
    c = _cs2(**{"5": {"onset": 2.0}})                      # Scheme 5 slower
    assert c["cs2_s5_faster"].verdict == NOT_REPRODUCED
    c = _cs2(**{"5": {"err_out": (0.02, 0.30)}})           # shares within 5 % in the DG1 outage
    assert c["cs2_s5_deviation"].verdict == NOT_REPRODUCED
    assert c["cs2_s5_practical"].verdict == NOT_REPRODUCED
    c = _cs2(**{"pi": {"pi_edge": True}})                  # the PI run at the lower band edge
    assert c["cs2_pi_vmax"].verdict == REPRODUCED          # the lower edge is not V_max
    c = _cs2(**{"4": {"spike": 0.0}, "pi": {"spike": 0.0}})
    assert c["cs2_peaks_emerge"].verdict == NOT_REPRODUCED


def test_an_event_where_no_dg_can_newly_saturate_is_not_counted():
    trajs = {s: _run(s, onset=0.5 if s == "5" else 1.0) for s in ("4", "5", "pi")}
    c = trajs["4"].case.controller
    for s in ("4", "5"):                   # DG4 already at the level when Load 4 goes at 300 s
        tr = trajs[s]
        tr.u[(tr.t >= 290) & (tr.t < 370), 3] = c.V_max - c.v_tol + 0.05
    trajs = {k: _with_v(tr) for k, tr in trajs.items()}
    data = {"trajs": trajs, "stats": {s: window_stats(tr) for s, tr in trajs.items()}}
    claim = {k.id: k for k in cs2.claims(data, Context())}["cs2_s5_faster"]
    by = {ch.label.split(" (")[0]: ch for ch in claim.checks}
    assert by["t = 150 s"].counts and by["t = 150 s"].ok
    assert not by["t = 300 s"].counts and claim.verdict == REPRODUCED


# --- Case Study 1 on constructed certificates ----------------------------------------------------

def _cert(diag, off, verdict="fails", min_eig=-1.0):
    """A certificate whose consensus line has the given diagonal and off-diagonal entries."""
    s = np.linspace(-2, 2, 41)
    S = np.zeros((s.size, 4, 4))
    for i in range(4):
        S[:, i, i] = diag
    S[:, 0, 1] = S[:, 1, 0] = off
    r = {"S": S, "lam": np.repeat(s[:, None], 4, axis=1), "converged": np.ones(s.size, bool),
         "min_eig": np.linalg.eigvalsh(S)[:, 0]}
    a4 = {"verdict": verdict, "passed": verdict == "holds", "min_eig": min_eig,
          "witness_lambda": None, "points": s.size, "worst_case_search": None,
          "not_converged": 0, "sets": {"consensus": {"min_eig": float(r["min_eig"].min())}}}
    return types.SimpleNamespace(results={"consensus": r, "sweeps": r}, assumption4=a4,
                                 dgs=["DG1", "DG2", "DG3", "DG4"], lam_eq=np.zeros(4))


@pytest.mark.parametrize("set_name", ["consensus", "sweeps"])
def test_cs1_figure_claims_read_constructed_curves(set_name):
    s = np.linspace(-2, 2, 41)
    bump = 0.4 + 0.5 * np.exp(-s ** 2)
    certs = {"2": _cert(bump, 0.02 * bump), "3": _cert(1.2 * bump, 0.3 * bump)}
    ctx = Context()
    ctx.alternative = None
    if set_name == "sweeps":
        ctx.alternative = types.SimpleNamespace(fig3_set="sweeps", id="x")
    got = {c.id: c for c in cs1.claims({"certs": certs}, ctx)}
    assert got["cs1_s2_offdiag"].verdict == REPRODUCED          # 2 % of the diagonal
    assert got["cs1_s2_a4"].verdict == REPRODUCED               # fails, as the paper says
    assert got["cs1_s3_fig"].verdict == REPRODUCED              # positive, above the off-diagonal
    assert got["cs1_s3_vs_s2"].verdict == REPRODUCED            # both larger under Scheme 3
    assert got["cs1_s3_a4"].verdict == NOT_CHECKABLE
    # a diagonal that touches zero reads as zero, not positive; an off-diagonal at 10 % is not
    # negligible
    zero = bump.copy()
    zero[20] = 4e-7
    certs = {"2": _cert(bump, 0.1 * bump), "3": _cert(zero, 0.01 * bump)}
    got = {c.id: c for c in cs1.claims({"certs": certs}, ctx)}
    assert got["cs1_s2_offdiag"].verdict == NOT_REPRODUCED and "10%" in got["cs1_s2_offdiag"].reason
    assert got["cs1_s3_fig"].verdict == NOT_REPRODUCED and "4e-07" in got["cs1_s3_fig"].reason
    assert got["cs1_s3_vs_s2"].verdict == NOT_REPRODUCED
