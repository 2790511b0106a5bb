"""The controller's static functions against their definitions and derivatives."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from dcmg import load_case
from dcmg.controllers import nested_functions as C

c = load_case("paper4", scheme="4").controller


def test_band_constants_match_paper():
    assert np.isclose(c.V_max, 50.4) and np.isclose(c.V_min, 45.6)
    assert np.isclose(c.V_star, 48.0) and np.isclose(c.D, 2.4)
    # v_pos = D atanh((V_max - v_tol - V*)/D) with v_tol = 0.1 V
    assert np.isclose(c.v_pos, 2.4 * np.arctanh(2.3 / 2.4))
    assert np.isclose(c.v_neg, -c.v_pos)
    assert np.allclose(c.K_I, 1.0) and np.allclose(c.D_I, 1.0)


@given(st.floats(-1e7, 1e7))
def test_omega1_stays_in_band(v):
    u = C.omega1(v, c.V_star, 2.4)
    assert c.V_min <= u <= c.V_max


@given(st.floats(-50, 50), st.floats(-1e3, 1e3))
def test_u_stays_in_band_with_pi_split(v, x):
    # D1 + D2 = D guarantees containment whatever the two arguments
    u = C.omega1(v, 48.0, 0.7 * 2.4) - C.omega2(0.0, x, 1.0, 0.3 * 2.4, 10.0)
    assert 45.6 - 1e-12 <= u <= 50.4 + 1e-12


def test_sigma_range_and_centre():
    lam = np.linspace(-20, 20, 401)
    s = C.sigma(lam, 1.0, 1.0)
    assert np.all((s > -1e-12) & (s < 2 + 1e-12))
    assert C.sigma(0.0, 1.0, 1.0) == 1.0
    assert np.all(np.diff(s) >= 0)


def test_rho_is_zero_inside_band_and_alpha_outside():
    a = 3.0
    inside = np.array([-2.0, 0.0, 2.0])
    outside = np.array([-20.0, 20.0])
    r_in = C.rho(inside, a, 5.0, c.v_pos, c.v_neg)
    r_out = C.rho(outside, a, 5.0, c.v_pos, c.v_neg)
    assert np.all(r_in < 1e-5 * a)
    assert np.allclose(r_out, a)


def test_gamma_is_monotone():
    v = np.linspace(-30, 30, 6001)
    g = C.gamma(v, 50.4, 5.0, c.v_pos, c.v_neg)
    assert np.all(np.diff(g) >= -1e-12)


def _fd(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_derivatives_against_finite_differences():
    x = np.linspace(-8, 8, 97)
    args = (50.4, 5.0, c.v_pos, c.v_neg)
    assert np.allclose(C.d_omega1(x, 2.4), _fd(lambda v: C.omega1(v, 48.0, 2.4), x), atol=1e-7)
    assert np.allclose(C.d_sigma(x, 1.0), _fd(lambda v: C.sigma(v, 1.0, 1.0), x), atol=1e-7)
    assert np.allclose(C.d_rho(x, *args), _fd(lambda v: C.rho(v, *args), x), atol=1e-5)
    assert np.allclose(C.d_gamma(x, *args), _fd(lambda v: C.gamma(v, *args), x), atol=1e-4)
    Lam = 1 / 8.0
    assert np.allclose(C.d_omega2_dI(0.2, x, Lam, 0.72, 10.0),
                       _fd(lambda i: C.omega2(0.2, i, Lam, 0.72, 10.0), x), atol=1e-7)
