"""The controller settings of a grid: which controller each DG runs and every parameter's value.

One :class:`Controller` holds, for every DG, the name of its controller and the resolved values of
every registry parameter (:data:`dcmg.controllers.registry.PARAMS`): per-DG parameters as arrays with
one entry per DG, global ones as floats, all in SI units. Parameters are read as attributes
(``ctrl.tau_p``); a parameter a DG's controller does not read is carried but unused. Parameters a
controller fixes (the predecessor has no omega2 and no leakages) are set to their fixed values for
its DGs when the settings are made (:func:`make_controller`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from . import nested
from .params import Band
from .registry import CONTROLLERS, PARAMS


@dataclass(frozen=True, eq=False)
class Controller:
    """Controller settings of every DG (SI units, seconds).

    Attributes
    ----------
    V_n : float
        Nominal voltage [V]; with ``mu`` it sets the band (:class:`~dcmg.controllers.registry.Band`).
    types : tuple of str
        The controller of each DG (names of :data:`dcmg.controllers.CONTROLLERS`).
    values : dict
        Every registry parameter: per-DG ones as arrays, global ones as floats.
    lambda_star : ndarray
        Normal-operation consensus value of lambda used by the ``B_lambda`` leakage (computed by
        :func:`dcmg.steady.with_lambda_star`, never asked from the user).
    """

    V_n: float
    types: tuple[str, ...]
    values: dict[str, Any] = field(repr=False)
    lambda_star: np.ndarray = field(repr=False)
    #: the values as given, before the controllers' fixed parameters were applied (so that a DG
    #: switched to another controller gets the parameters the case gave it)
    given: dict[str, Any] = field(default_factory=dict, repr=False)

    def __getattr__(self, name: str):
        values = self.__dict__.get("values")
        if values is not None and name in values:
            return values[name]
        raise AttributeError(f"{type(self).__name__} has no attribute or parameter {name!r}")

    @property
    def n_dg(self) -> int:
        return len(self.types)

    # --- the band -----------------------------------------------------------------------------
    @cached_property
    def band(self) -> Band:
        return Band(self.V_n, float(self.values["mu"]))

    @property
    def V_max(self) -> float:
        return self.band.V_max

    @property
    def V_min(self) -> float:
        return self.band.V_min

    @property
    def V_star(self) -> float:
        return self.band.V_star

    @property
    def D(self) -> float:
        return self.band.D

    # --- derived constants of the nested family (their rules: dcmg.controllers.nested) ---------
    @cached_property
    def K_I(self) -> np.ndarray:
        """Centre of sigma per DG (:func:`dcmg.controllers.nested.sigma_centre`)."""
        return nested.sigma_centre(self)

    @cached_property
    def D_I(self) -> np.ndarray:
        """Half-width of sigma per DG (:func:`dcmg.controllers.nested.sigma_width`)."""
        return nested.sigma_width(self)

    @cached_property
    def saturates(self) -> np.ndarray:
        """Per DG: lambda enters through ``sigma`` (nested) rather than directly (predecessor)."""
        return np.array([CONTROLLERS[t].saturates for t in self.types], bool)

    @cached_property
    def v_pos(self) -> float:
        """Upper knee of the leakage (:func:`dcmg.controllers.nested.leakage_knees`)."""
        return nested.leakage_knees(self)[0]

    @cached_property
    def v_neg(self) -> float:
        """Lower knee of the leakage (:func:`dcmg.controllers.nested.leakage_knees`)."""
        return nested.leakage_knees(self)[1]

    # --- the fleet ----------------------------------------------------------------------------
    def mask(self, *names: str) -> np.ndarray:
        """DGs whose controller is one of ``names`` (``"nested_family"``: the controllers that
        run in the nested family's kernel)."""
        if names == ("nested_family",):
            return self.nested_family
        want = set(names)
        return np.array([t in want for t in self.types], bool)

    @cached_property
    def nested_family(self) -> np.ndarray:
        """DGs on the nested controller or its predecessor (v, lambda, zeta states)."""
        return np.array([CONTROLLERS[t].nested_kernel for t in self.types], bool)

    @property
    def reported_lambda_star(self) -> float | None:
        """lambda* of the nested DGs when their ``B_lambda`` leakage is on (what a result reports),
        else None."""
        nested = self.mask("nested")
        return float(self.lambda_star[nested][0]) if np.any(self.B_lambda[nested] > 0) else None

    @cached_property
    def groups(self) -> dict[str, np.ndarray]:
        """Controller name -> indices of its DGs, in the order of first appearance."""
        out: dict[str, list[int]] = {}
        for i, t in enumerate(self.types):
            out.setdefault(t, []).append(i)
        return {t: np.array(ix, int) for t, ix in out.items()}

    @property
    def uniform(self) -> str | None:
        """The controller's name when every DG runs the same one, else None."""
        return self.types[0] if len(set(self.types)) == 1 else None

    def comm_groups(self) -> list[np.ndarray]:
        """Boolean DG masks of the controllers that communicate, one per controller: each uses the
        links of the communication graph between its own DGs, which must stay connected."""
        return [self.mask(t) for t in self.groups if CONTROLLERS[t].communicates]

    def replace(self, **kw) -> Controller:
        """A copy with fields (``V_n``, ``types``, ``lambda_star``) or parameters replaced; per-DG
        parameters given as a number apply to every DG. Fixed parameters are re-applied."""
        fields = {k: kw.pop(k) for k in ("V_n", "types", "lambda_star") if k in kw}
        unknown = [k for k in kw if k not in PARAMS]
        if unknown:
            raise KeyError(f"unknown controller parameter(s) {', '.join(unknown)} (known: "
                           f"{', '.join(PARAMS)})")
        values = dict(self.given or self.values)
        n = len(fields.get("types", self.types))
        for k, v in kw.items():
            values[k] = (np.broadcast_to(np.asarray(v, float), (n,)).copy() if PARAMS[k].per_dg
                         else float(v))
        return make_controller(fields.get("V_n", self.V_n), tuple(fields.get("types", self.types)),
                               values, fields.get("lambda_star", self.lambda_star))


def make_controller(V_n: float, types: tuple[str, ...], values: dict[str, Any],
                    lambda_star: np.ndarray | None = None) -> Controller:
    """Settings with each controller's fixed parameters applied to its DGs (pure).

    ``values`` holds the registry's parameters (per-DG ones broadcastable to the DG count); one
    registered after ``values`` were made (a plug-in's) takes its default."""
    n = len(types)
    if "mu" not in values:
        raise KeyError("controller values missing: mu")
    values = {**{k: p.default_for(Band(V_n, float(values["mu"]))) for k, p in PARAMS.items()
                 if k not in values}, **values}
    unknown = sorted(set(types) - set(CONTROLLERS))
    if unknown:
        raise KeyError(f"unknown controller(s) {', '.join(unknown)} (known: {', '.join(CONTROLLERS)})")
    vals: dict[str, Any] = {}
    for k, p in PARAMS.items():
        vals[k] = (np.broadcast_to(np.asarray(values[k], float), (n,)).copy() if p.per_dg
                   else float(values[k]))
    given = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vals.items()}
    band = Band(V_n, vals["mu"])
    sym = band.symbols()
    for t in set(types):
        sel = np.array([x == t for x in types])
        for k, v in CONTROLLERS[t].fixed.items():
            vals[k][sel] = sym[v] if isinstance(v, str) else v
    for v in (*vals.values(), *given.values()):
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    ls = np.zeros(n) if lambda_star is None else np.asarray(lambda_star, float)
    return Controller(V_n=float(V_n), types=tuple(types), values=vals, lambda_star=ls,
                      given=given)
