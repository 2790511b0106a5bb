"""The integrator's options."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Options:
    """Integrator options.

    Parameters
    ----------
    rtol, atol : float
        Relative and absolute tolerances (``atol`` may be per state or, for a grid's model, per
        state group: :func:`dcmg.model.integrate.atol_vector`).
    h_max : float
        Largest step [s] (``inf``: none).
    max_steps : int
        Step limit per event window.
    dense_max : int
        Largest system solved with the dense LU; above it the compiled sparse LU is used.
    method : str
        One of :data:`dcmg.numerics.tableaus.METHOD_NAMES`.
    solver : str
        Linear solver: ``auto`` (:func:`dcmg.numerics.plan.plan`), ``dense``, ``sparse`` (the full
        sparse LU) or ``refined`` (the LU without the system's couplings, refined; ``sparse``
        where there are none).
    """

    rtol: float = 1e-6
    atol: float | np.ndarray = 1e-8
    h_max: float = np.inf
    max_steps: int = 1_000_000
    dense_max: int = 16
    method: str = "auto"
    solver: str = "auto"
