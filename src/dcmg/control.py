"""The nested nonlinear controller: parameters and its static functions (paper eq. Control-Layer).

Every function returns its value together with its derivative(s), so the model's analytic Jacobian
uses exactly the expressions of the right-hand side. Names follow the paper:

- ``omega1(v) = V* + D1 tanh(v / D1)``
- ``omega2(lambda, I_G) = D2 tanh(k_p (Lambda I_G - lambda))``
- ``sigma(lambda) = K_I + D_I tanh(lambda / D_I)`` with ``K_I = 1``, ``D_I = phi`` (p.u.)
- ``rho(v) = alpha (1 + 0.5 [tanh(b (v - v_pos)) - tanh(b (v - v_neg))])``
- ``gamma(v) = rho(v) v`` (the anti-windup leakage)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numba.extending import register_jitable


@dataclass(frozen=True)
class Controller:
    """Controller parameters, one entry per DG for the per-unit ones (SI units, seconds).

    ``V_n`` and ``mu`` set the band ``[V_min, V_max] = [(1 - mu) V_n, (1 + mu) V_n]``; ``D1 + D2 = D``.
    ``lambda_star`` is the normal-operation consensus value of lambda used by the ``B_lambda`` leakage
    (computed by :func:`dcmg.analysis.equilibrium.with_lambda_star`, never asked from the user).
    """

    V_n: float
    mu: float
    tau: np.ndarray
    tau_p: np.ndarray
    tau_d: np.ndarray
    K_v: np.ndarray
    alpha: np.ndarray
    k_p: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    phi: np.ndarray
    B_v: np.ndarray
    B_zeta: np.ndarray
    B_lambda: np.ndarray
    lambda_star: np.ndarray
    k: float
    b: float
    v_tol: float

    @cached_property
    def V_max(self) -> float:
        return (1.0 + self.mu) * self.V_n

    @cached_property
    def V_min(self) -> float:
        return (1.0 - self.mu) * self.V_n

    @cached_property
    def V_star(self) -> float:
        return 0.5 * (self.V_max + self.V_min)

    @cached_property
    def D(self) -> float:
        return 0.5 * (self.V_max - self.V_min)

    @cached_property
    def K_I(self) -> np.ndarray:
        return np.ones_like(self.phi)

    @cached_property
    def D_I(self) -> np.ndarray:
        return self.phi

    @cached_property
    def v_pos(self) -> float:
        """Upper knee of the leakage, ``D atanh((V_max - v_tol - V*) / D)`` (uses D, not D1)."""
        return float(self.D * np.arctanh((self.V_max - self.v_tol - self.V_star) / self.D))

    @cached_property
    def v_neg(self) -> float:
        return float(self.D * np.arctanh((self.V_min + self.v_tol - self.V_star) / self.D))

    def replace(self, **kw) -> Controller:
        return replace(self, **kw)


# The static functions below take plain numbers/arrays so that the same source runs on numpy arrays
# (post-processing) and, through ``register_jitable``, inside the compiled kernels of
# :mod:`dcmg.kernels`.


@register_jitable
def omega1(v, V_star, D1):
    """``omega1(v) = V* + D1 tanh(v / D1)``."""
    return V_star + D1 * np.tanh(v / D1)


@register_jitable
def d_omega1(v, D1):
    """``d omega1 / dv = sech^2(v / D1)``."""
    t = np.tanh(v / D1)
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
