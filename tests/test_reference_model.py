"""The model against an independent implementation written straight from docs/model.md (Equations).

The reference below uses dense matrices built from the case's tables and the paper's formulas, and
shares no code with dcmg's model (only the parsed case data). It pins every sign and gain of the
physical and the cyber layer, which a finite-difference check of dcmg's own right-hand side cannot.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dcmg
from dcmg.model import Model
from dcmg.model.events import windows

from .conftest import SCHEMES


def reference_rhs(case, op, y):
    net, c = case.network, case.controller
    ni, nj, nk = net.n_dg, net.n_line, net.n_bus
    IG, IE, V = y[:ni], y[ni:ni + nj], y[ni + nj:ni + nj + nk]
    v, lam, zeta = (y[ni + nj + nk + q * ni: ni + nj + nk + (q + 1) * ni] for q in range(3))
    dg_on, line_on, bus_on = op.dg_on, op.line_on, op.bus_on
    bE = np.zeros((nj, nk))
    for j in range(nj):
        if line_on[j]:
            bE[j, net.line_from[j]] = -1.0
            bE[j, net.line_to[j]] = 1.0
    bG = np.zeros((ni, nk))
    for i in range(ni):
        if dg_on[i]:
            bG[i, net.dg_bus[i]] = 1.0
    adj = np.zeros((ni, ni))
    for (a, b), w, on in zip(net.links, net.link_weight, op.link_on, strict=True):
        if on:
            adj[a, b] = adj[b, a] = w
    Lap = np.diag(adj.sum(1)) - adj
    G = np.zeros(nk)
    Icte = np.zeros(nk)
    for ld in range(net.n_load):
        if op.load_on[ld]:
            G[net.load_bus[ld]] += op.G_load[ld]
            Icte[net.load_bus[ld]] += op.I_load[ld]
    Vmax, Vmin = (1 + c.mu) * net.V_n, (1 - c.mu) * net.V_n
    Vs, D = (Vmax + Vmin) / 2, (Vmax - Vmin) / 2
    Lam = 1.0 / net.I_rated
    if op.control_on:
        u = Vs + c.D1 * np.tanh(v / c.D1) - c.D2 * np.tanh(c.k_p * (Lam * IG - lam))
    else:
        u = np.full(ni, Vs)
    dIG = (u - bG @ V - net.R_dg * IG) / net.L_dg * dg_on
    dIE = (-bE @ V - net.R_line * IE) / net.L_line * line_on
    dV = (bE.T @ IE + bG.T @ IG - G * V - Icte) / net.C * bus_on
    vpos = D * np.arctanh((Vmax - c.v_tol - Vs) / D)
    vneg = D * np.arctanh((Vmin + c.v_tol - Vs) / D)
    rho = c.alpha * (1 + 0.5 * (np.tanh(c.b * (v - vpos)) - np.tanh(c.b * (v - vneg))))
    sig = 1.0 + c.phi * np.tanh(lam / c.phi)
    act = dg_on & op.control_on
    dv = (-rho * v + c.K_v * (sig - Lam * IG) - c.B_v * v) / c.tau * act
    dlam = (Lam * IG - sig - Lap @ zeta - c.k * Lap @ lam
            - c.B_lambda * (lam - c.lambda_star)) / c.tau_p * act
    dzeta = (Lap @ lam - c.B_zeta * zeta) / c.tau_d * act
    return np.concatenate([dIG, dIE, dV, dv, dlam, dzeta])


DISTINCT = {"controller.tau": "[0.8, 1.1, 1.3, 0.9]", "controller.tau_p": "[5, 7, 11, 13]",
            "controller.tau_d": "[3, 17, 19, 23]", "controller.k": "4.0",
            "controller.B_zeta": "[1e-3, 2e-3, 3e-3, 4e-3]", "controller.B_v": "[1e-5, 2e-5, 3e-5, 4e-5]",
            "communication.weights": "[1.0, 2.0, 0.5, 3.0]"}


@pytest.mark.parametrize("scheme", SCHEMES)
def test_rhs_matches_independent_implementation(scheme):
    case = dcmg.load_case("paper4", scheme=scheme, overrides=DISTINCT)
    c = case.controller
    case = case.replace(controller=c.replace(lambda_star=np.array([-0.3, -0.2, -0.25, -0.35])))
    rng = np.random.default_rng(SCHEMES.index(scheme))
    for w in windows(case.network, case.scenario):
        m = Model(case.network, case.controller, w.op)
        for _ in range(3):
            y = rng.normal(size=m.layout.n) * 3
            y[m.layout.V_N] += 48
            ref = reference_rhs(case, w.op, y)
            np.testing.assert_allclose(m.rhs(0, y), ref, rtol=1e-12, atol=1e-9 * np.abs(ref).max())


def test_trajectory_matches_independent_integration():
    """dcmg.simulate against scipy's Radau on the reference right-hand side, with events applied
    here independently (activation, load step, DG disconnection with zeroed current)."""
    overrides = {**DISTINCT, "scenario.t_end": "40"}
    raw_events = [{"t": 5.0, "action": "activate"},
                  {"t": 15.0, "action": "scale", "target": "load.Load2.I_cte", "factor": 2.0},
                  {"t": 25.0, "until": 35.0, "action": "disconnect", "target": "dg.DG3"}]
    from dcmg.casefile import build_case
    from dcmg.cases import builtin_raw

    raw = builtin_raw("paper4")
    raw["event"] = raw_events
    case = build_case(raw, "paper4", variant="pi", overrides={k: dcmg.casefile.parse_cli_value(v)
                                                               for k, v in overrides.items()})
    t_eval = np.linspace(0, 40, 401)
    traj = dcmg.simulate(case, t_eval=t_eval, rtol=1e-9, atol=1e-9)

    net = case.network
    op = dcmg.model.operating.Operating.base(net, control_on=False)
    ni, nj, nk = net.n_dg, net.n_line, net.n_bus
    # initial state: network steady state under u = V*, by a long relaxation of the reference model
    y = np.zeros(traj.y.shape[1])
    y[ni + nj:ni + nj + nk] = 48.0
    y = solve_ivp(lambda t, x: reference_rhs(case, op, x), (0, 5.0), y, method="Radau",
                  rtol=1e-11, atol=1e-11).y[:, -1]
    out = []
    bounds = [0, 5, 15, 25, 35, 40]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if a == 5:
            op = op.replace(control_on=True)
        if a == 15:
            I = op.I_load.copy()
            I[1] *= 2.0
            op = op.replace(I_load=I)
        if a in (25, 35):
            off = op.dg_off.copy()
            off[2] = a == 25
            op = op.replace(dg_off=off)
            if a == 25:
                y[2] = 0.0
        sel = (t_eval >= a) & ((t_eval < b) if b < 40 else (t_eval <= b))
        sol = solve_ivp(lambda t, x, o=op: reference_rhs(case, o, x), (a, b), y, method="Radau",
                        rtol=1e-10, atol=1e-10, dense_output=True)
        out.append(sol.sol(t_eval[sel]).T)
        y = sol.y[:, -1]
    Y = np.concatenate(out)
    lay = traj.layout
    for blk, tol in (("I_G", 1e-5), ("V_N", 1e-5), ("lambda", 1e-7), ("zeta", 1e-7), ("v", 1e-5)):
        s = lay.slice(blk)
        assert np.max(np.abs(traj.y[:, s] - Y[:, s])) < tol * max(1.0, np.abs(Y[:, s]).max()), blk
    # the consensus layer really moves in this run
    assert np.abs(Y[:, lay.slice("zeta")]).max() > 1e-3
