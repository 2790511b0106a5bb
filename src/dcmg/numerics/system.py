"""What the integrator needs of a system ``y' = f(y)`` (time enters only through events, packets
and delayed terms): :class:`System`. A grid's model makes one (:func:`dcmg.model.integrate.system_of`);
nothing here knows a grid."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


def no_couplings() -> np.ndarray:
    """No Jacobian entry may be left out of the LU (an empty mask)."""
    return np.zeros(0, bool)


@dataclass(frozen=True)
class System:
    """A system of ordinary differential equations as the integrator takes it.

    Attributes
    ----------
    n : int
        Number of states.
    rhs_args, jac_args : tuple
        The argument tuples, after the state, of the compiled right-hand side and Jacobian values
        (:func:`dcmg.model.kernels.rhs`, :func:`dcmg.model.kernels.jac_data`; passed on as one
        argument each, never read).
    jac_indices, jac_indptr : ndarray
        The Jacobian's compressed-column pattern (its values come in this order).
    fun, jac : callable
        ``fun(t, y)`` and ``jac(t, y)`` (scipy sparse) for the cross-check methods.
    held : ndarray of bool
        States that do not move in the window, left out of the error norm.
    atol : ndarray
        Absolute tolerance per state.
    couplings : callable
        Returns the mask (Jacobian data order) of the entries the refined linear solver may
        leave out of its LU (:func:`dcmg.numerics.plan.plan`); called only when a sparse plan is
        considered.
    delayed : tuple of ndarray
        ``(copy, source, delay)``: states that are another state ``delay`` earlier (continuous
        delayed terms, the method of steps); empty arrays for none.
    """

    n: int
    rhs_args: tuple
    jac_args: tuple
    jac_indices: np.ndarray
    jac_indptr: np.ndarray
    fun: Callable
    jac: Callable
    held: np.ndarray
    atol: np.ndarray
    couplings: Callable[[], np.ndarray] = no_couplings
    delayed: tuple = field(default_factory=lambda: (np.zeros(0, np.int64), np.zeros(0, np.int64),
                                                    np.zeros(0)))
