"""A feeder read from a power-flow tool (:class:`Feeder`) and its DG filters sized per unit."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: controller of the paper's case study 4 (docs/model.md, Completion of the IEEE 33-bus case), the
#: default for imported feeders
FEEDER_CONTROLLER = {"mu": 0.05, "phi": 1.0, "tau": 0.1, "tau_p": 1.0, "tau_d": 1.0, "K_v": "V*",
                     "k": 10.0, "b": 5.0, "alpha": 1e-11, "k_p": 0.0, "D1": "D", "D2": 0.0,
                     "B_v": 1e-5, "B_zeta": 1e-3, "B_lambda": 0.0}


#: each DG's output filter when none is given: R as a fraction of its base impedance
#: V_n / I_rated, and L / R [s] (the IEEE 33-bus case's 0.5 ohm and 1 mH have the same L / R)
DG_FILTER_R_PU, DG_FILTER_L_OVER_R = 0.005, 2e-3


def dg_filter(V_n: float, I_rated, R: float | None = None, L: float | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Each DG's output filter ``(R [ohm], L [H])``.

    ``R`` defaults to :data:`DG_FILTER_R_PU` of each DG's base impedance ``V_n / I_rated`` (at its
    rated current the filter drops 0.5 % of V_n, whatever the voltage level or the DG's size);
    ``L`` defaults to ``R`` times :data:`DG_FILTER_L_OVER_R`. A value given is used for every DG.
    """
    I_rated = np.asarray(I_rated, float)
    r = DG_FILTER_R_PU * V_n / I_rated if R is None else np.full(I_rated.shape, float(R))
    ell = r * DG_FILTER_L_OVER_R if L is None else np.full(I_rated.shape, float(L))
    return r, ell


@dataclass
class Feeder:
    """An AC network's tables in engineering units, ready for the DC conversion.

    ``bus_ids`` are the source's own bus identifiers (bus ``B{id}`` of the case), and ``id_rule``
    says what they are, for error messages.
    """

    name: str
    V_n: float                       # [V]
    bus_ids: list[int]
    P: np.ndarray                    # [W]
    Q: np.ndarray                    # [var]
    branches: list[tuple[int, int]]  # in service, bus ids
    R: np.ndarray                    # [ohm]
    X: np.ndarray                    # [ohm]
    source: str = ""
    open_branches: int = 0
    notes: list[str] = field(default_factory=list)
    id_rule: str = "the feeder's bus numbers"


def id_summary(ids) -> str:
    """The identifiers ``ids`` in a few characters: ``1-33`` when consecutive, else the first few
    and the count."""
    u = sorted(set(int(i) for i in ids))
    if not u:
        return "none"
    if u[-1] - u[0] == len(u) - 1:
        return f"{u[0]}-{u[-1]}" if len(u) > 1 else f"{u[0]}"
    head = ", ".join(str(i) for i in u[:6])
    return f"{head}, ... ({len(u)} in all)" if len(u) > 6 else head
