"""The static functions of the paper's nested controller (paper eq. Control-Layer).

Every function returns its value together with its derivative(s), so the model's analytic Jacobian
uses exactly the expressions of the right-hand side. Names follow the paper:

- ``omega1(v) = V* + D1 tanh(v / D1)``
- ``omega2(lambda, I_G) = D2 tanh(k_p (Lambda I_G - lambda))``
- ``sigma(lambda) = K_I + D_I tanh(lambda / D_I)`` with ``K_I = 1``, ``D_I = phi`` (p.u.)
- ``rho(v) = alpha (1 + 0.5 [tanh(b (v - v_pos)) - tanh(b (v - v_neg))])``
- ``gamma(v) = rho(v) v`` (the anti-windup leakage)
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from .. import numba_cache  # noqa: F401  (sets numba's cache directory before anything is compiled)

__all__ = [
    "d_gamma", "d_omega1", "d_omega2_dI", "d_rho", "d_sigma", "gamma", "omega1", "omega1_unit",
    "omega2", "rho", "sigma",
]

# The static functions below take plain numbers/arrays so that the same source runs on numpy arrays
# (post-processing) and, through ``register_jitable``, inside the compiled kernels of
# :mod:`dcmg.model.kernels`.


@register_jitable
def omega1_unit(v, D1):
    """The normalized ``omega1``: ``(omega1(v) - V*) / D1 = tanh(v / D1)``."""
    return np.tanh(v / D1)


@register_jitable
def omega1(v, V_star, D1):
    """``omega1(v) = V* + D1 tanh(v / D1)``."""
    return V_star + D1 * omega1_unit(v, D1)


@register_jitable
def d_omega1(v, D1):
    """``d omega1 / dv = sech^2(v / D1)``."""
    t = omega1_unit(v, D1)
    return 1.0 - t * t


@register_jitable
def omega2(lam, IG, Lam, D2, k_p):
    """``omega2(lambda, I_G) = D2 tanh(k_p (Lambda I_G - lambda))``."""
    return D2 * np.tanh(k_p * (Lam * IG - lam))


@register_jitable
def d_omega2_dI(lam, IG, Lam, D2, k_p):
    """``d omega2 / d I_G``; the derivative in lambda is ``-d_omega2_dI / Lam``."""
    t = np.tanh(k_p * (Lam * IG - lam))
    return D2 * k_p * (1.0 - t * t) * Lam


@register_jitable
def sigma(lam, K_I, D_I):
    """``sigma(lambda) = K_I + D_I tanh(lambda / D_I)``."""
    return K_I + D_I * np.tanh(lam / D_I)


@register_jitable
def d_sigma(lam, D_I):
    """``d sigma / d lambda = sech^2(lambda / D_I)``."""
    t = np.tanh(lam / D_I)
    return 1.0 - t * t


@register_jitable
def rho(v, alpha, b, v_pos, v_neg):
    """``rho(v) = alpha (1 + 0.5 [tanh(b (v - v_pos)) - tanh(b (v - v_neg))])``."""
    return alpha * (1.0 + 0.5 * (np.tanh(b * (v - v_pos)) - np.tanh(b * (v - v_neg))))


@register_jitable
def d_rho(v, alpha, b, v_pos, v_neg):
    """``d rho / dv``."""
    tp = np.tanh(b * (v - v_pos))
    tn = np.tanh(b * (v - v_neg))
    return alpha * 0.5 * b * (tn * tn - tp * tp)


@register_jitable
def gamma(v, alpha, b, v_pos, v_neg):
    """Anti-windup term ``gamma(v) = rho(v) v``."""
    return rho(v, alpha, b, v_pos, v_neg) * v


@register_jitable
def d_gamma(v, alpha, b, v_pos, v_neg):
    """``d gamma / dv = rho(v) + rho'(v) v``."""
    return rho(v, alpha, b, v_pos, v_neg) + d_rho(v, alpha, b, v_pos, v_neg) * v
