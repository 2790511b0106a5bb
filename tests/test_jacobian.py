"""The analytic sparse Jacobian against central finite differences of the right-hand side."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcmg.model import Model
from dcmg.model.events import windows
from dcmg.model.operating import Operating

from .conftest import SCHEMES, case_of, grid_raw


def fd_jacobian(m, y):
    n = y.size
    J = np.zeros((n, n))
    for k in range(n):
        h = 1e-6 * max(1.0, abs(y[k]))
        e = np.zeros(n)
        e[k] = h
        J[:, k] = (m.rhs(0, y + e) - m.rhs(0, y - e)) / (2 * h)
    return J


def random_state(m, rng, saturated=False):
    lay, net = m.layout, m.net
    y = np.zeros(lay.n)
    y[lay.I_G] = rng.uniform(0, 1.5, net.n_dg) * net.I_rated
    y[lay.I_E] = rng.normal(0, 3, net.n_line)
    y[lay.V_N] = net.V_n * rng.uniform(0.9, 1.1, net.n_bus)
    y[lay.v] = rng.normal(0, 3, net.n_dg)
    if saturated:  # some DGs deep in saturation, some at the leakage knee
        y[lay.v] = rng.choice([-1.0, 1.0], net.n_dg) * rng.choice(
            [m.ctrl.v_pos + 0.05, 30.0, 400.0, 3e4], net.n_dg)
    y[lay.lam] = rng.normal(0, 0.7, net.n_dg)
    y[lay.zeta] = rng.normal(0, 0.3, net.n_dg)
    return y


def assert_jac_close(m, y):
    J = m.jac(0, y).toarray()
    Jn = fd_jacobian(m, y)
    scale = np.abs(J).max()
    np.testing.assert_allclose(J, Jn, rtol=0, atol=2e-7 * scale)
    # the pattern covers every nonzero of the finite-difference Jacobian
    pat = m.jac_sparsity.toarray() != 0
    assert np.all(np.abs(Jn[~pat]) <= 1e-9 * scale)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("saturated", [False, True])
def test_paper4_jacobian_every_scheme(paper4_cases, scheme, saturated):
    case = paper4_cases[scheme]
    m = Model(case.network, case.controller, Operating.base(case.network))
    rng = np.random.default_rng(10 * SCHEMES.index(scheme) + int(saturated))
    for _ in range(3):
        assert_jac_close(m, random_state(m, rng, saturated))


@pytest.mark.parametrize("scheme", ["4", "pi"])
def test_jacobian_in_every_event_window(paper4_cases, scheme):
    case = paper4_cases[scheme]
    rng = np.random.default_rng(7)
    for w in windows(case.network, case.scenario):
        m = Model(case.network, case.controller, w.op)
        y = random_state(m, rng)
        assert_jac_close(m, y)
        # held states have zero rows
        J = m.jac(0, y).toarray()
        assert np.all(J[m.held] == 0) and np.all(m.rhs(0, y)[m.held] == 0)


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 7), st.integers(0, 3), st.integers(0, 10_000), st.booleans())
def test_random_grids(n_bus, extra, seed, pi):
    rng = np.random.default_rng(seed)
    lines = [(k, int(rng.integers(0, k))) for k in range(1, n_bus)]
    for _ in range(extra):
        a, b = rng.choice(n_bus, 2, replace=False)
        lines.append((int(a), int(b)))
    dg_buses = sorted(rng.choice(n_bus, int(rng.integers(1, n_bus + 1)), replace=False).tolist())
    ctrl = {"k_p": 10.0, "D1": "0.7 D", "D2": "0.3 D"} if pi else {}
    case = case_of(grid_raw(n_bus, lines, dg_buses, seed=seed, controller=ctrl))
    m = Model(case.network, case.controller, Operating.base(case.network))
    assert_jac_close(m, random_state(m, rng, saturated=bool(seed % 2)))
