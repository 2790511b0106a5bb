"""The public equilibrium analysis: :func:`equilibrium` returns an :class:`Equilibrium`.

The solve itself is part of the numerical core (:mod:`dcmg.steady`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from pydantic import Field

from .. import metrics
from ..arguments import Flag, Instance, Real, checked
from ..components import converter
from ..controllers import CONTROLLERS
from ..errors import InputError, ModelError
from ..io import save, to_json, write_frame, write_text
from ..model import Layout, Model
from ..model.case import Case, case_rule
from ..model.events import normal_operation, operating_at
from ..model.operating import Operating
from ..steady import LOADABILITY_MAX, equilibrium_of, with_lambda_star
from ..threads import dense_threads
from .protocol import Options, StudyAnalysis, number


@checked(case=case_rule(), at=Real(0.0, 1e7, none=True, unit="s"),
         op=Instance(Operating, "an Operating state", none=True), tol=Real(0.0, 1e-2, lo_open=True),
         loadability=Flag())
@dense_threads
def equilibrium(case: Case, at: float | None = None, op: Operating | None = None,
                tol: float = 1e-9, loadability: bool = True):
    """Equilibrium of ``case`` under normal operation (default), at the scenario's operating state
    at time ``at`` (control active), or under an explicit :class:`Operating` state.

    With constant-power loads the equilibrium is the one continued from the loads' equivalent
    conductance at V_n (the high-voltage branch; other equilibria generally exist too), and with
    ``loadability`` the result carries the loadability limit: the factor on every load's constant
    power at which that branch ends (:func:`dcmg.steady.solve_equilibrium_cpl`).

    Raises :class:`~dcmg.errors.NonUniqueEquilibrium` when the equilibrium is not isolated and
    :class:`~dcmg.errors.SolverError` when the scaled residual stays above ``tol`` (or, with
    constant-power loads, when no equilibrium branch reaches the loads' nominal power).

    Returns
    -------
    Equilibrium

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> eq = dcmg.equilibrium(case)                 # normal operation
    >>> eq.residual < 1e-8, eq.voltage_ok           # a steady state, u inside the band
    (True, True)
    >>> net, V = case.network, eq.block("V_N")      # KCL: the DGs feed exactly the loads
    >>> load = net.G_load * V[net.load_bus] + net.I_load
    >>> bool(abs(eq.block("I_G").sum() - load.sum()) < 1e-8)
    True
    >>> out = dcmg.equilibrium(case, at=160.0)      # the scenario's state at 160 s: DG1 out
    >>> out.to_dict()["connected_dgs"]
    ['DG2', 'DG3', 'DG4']
    """

    case = with_lambda_star(case)
    if op is None:
        try:
            op = normal_operation(case) if at is None else operating_at(case, at)
        except ModelError as e:
            raise InputError(f"{case.source}: at = {at!r}: {e}") from None
    m = Model(case.network, case.controller, op)
    sol = equilibrium_of(m, tol=tol, margin=loadability)
    return Equilibrium(case=case, op=op, y=sol["y"], residual=sol["residual"],
                       residual_scaled=sol["residual_scaled"], method=sol["method"],
                       nfev=sol["nfev"], sigma_min=sol["sigma_min"],
                       conditioning=sol["conditioning"], loadability=sol.get("loadability"),
                       loadability_end=sol.get("loadability_end"), branch=sol.get("branch"),
                       constant_power=sol.get("constant_power"))


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class EquilibriumOptions(Options):
    at: float | None = Field(None, ge=0)


#: the scalar metrics of an equilibrium in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "sharing_spread": ("float", "sharing spread [p.u.]"),
    "lambda_spread": ("float", "consensus spread of lambda [p.u.]"),
    "voltage_ok": ("bool", "DG voltages within the band"),
    "bus_voltage_ok": ("bool", "bus voltages within the band"),
    "saturated": ("int", "DGs saturated"),
    "bus_min": ("float", "lowest bus voltage [V]"),
    "bus_max": ("float", "highest bus voltage [V]"),
    "u_min": ("float", "lowest DG output voltage [V]"),
    "u_max": ("float", "highest DG output voltage [V]"),
    "residual_scaled": ("float", "scaled residual of the solve"),
    "constant_power_served": ("bool", "every constant-power load served as constant power "
                              "(its bus at or above its threshold V_P; empty without)"),
    "loadability": ("float", "factor on the constant power where the constant-power branch "
                    "ends (below 1: the demand cannot be served as constant power; NaN "
                    "without)"),
    "loadability_end": ("str", "what ends the constant-power branch: threshold, fold, "
                        "set-point range or solver stall (empty without)"),
}


def study_point(case: Case, o: EquilibriumOptions) -> dict:
    """One study point: the equilibrium's figures as :data:`METRICS`."""
    eq = equilibrium(case, at=o.at)
    d = eq.to_dict()
    V = np.asarray(d["V_N"])[np.asarray(eq.op.bus_on, bool)]
    u = np.asarray(d["u"])
    return {"sharing_spread": number(d["sharing_spread"]),
            "lambda_spread": number(d["lambda_spread"]),
            "voltage_ok": bool(d["voltage_ok"]), "bus_voltage_ok": bool(d["bus_voltage_ok"]),
            "saturated": int(np.sum(d["saturated"])), "bus_min": float(V.min()),
            "bus_max": float(V.max()), "u_min": float(u.min()), "u_max": float(u.max()),
            "residual_scaled": number(d["residual_scaled"]),
            "constant_power_served": (None if d["constant_power"] is None
                                      else bool(d["constant_power"]["served"])),
            "loadability": number(d["loadability"]),
            "loadability_end": (d["loadability_end"] or "").split(":")[0]}


STUDY = StudyAnalysis("equilibrium", 1, equilibrium, "dcmg.equilibrium", EquilibriumOptions,
                      METRICS, study_point)


@dataclass(eq=False)
class Equilibrium:
    """An equilibrium of the closed loop for one operating state.

    ``residual`` is the max abs of the right-hand side at ``y`` (SI units per second);
    ``sigma_min`` the smallest singular value of the scaled Jacobian relative to the largest.
    With constant-power loads, ``constant_power`` says whether the demand is served as constant
    power (``served``: every such load's bus at or above its threshold ``V_P``), the power
    demanded and drawn, and the loads below their threshold; ``loadability`` is the factor on
    every load's constant power at which the constant-power branch ends (``inf`` beyond the search
    range, None when not computed; below 1 when the demand cannot be served as constant power),
    ``loadability_end`` what ends the branch there (``threshold``, ``fold``, ``set-point range``,
    or a ``solver stall`` that makes the value a lower bound: the label before the colon) and
    ``branch`` says which equilibrium ``y`` is.

    Examples
    --------
    >>> import dcmg
    >>> eq = dcmg.equilibrium(dcmg.load_case("paper4", scheme="4"))
    >>> eq.u.shape, eq.block("lambda").shape        # per DG
    ((4,), (4,))
    >>> df = eq.to_frame()                          # one row per DG
    >>> df.index.tolist(), "I_G_pu" in df.columns
    (['DG1', 'DG2', 'DG3', 'DG4'], True)
    >>> eq.constant_power is None                   # paper4's loads have no constant-power part
    True
    >>> sorted(p.name for p in eq.save("out/eq"))
    ['equilibrium.csv', 'equilibrium.json', 'manifest.json']
    """

    case: Case
    op: Operating
    y: np.ndarray
    residual: float
    residual_scaled: float
    method: str
    nfev: int
    sigma_min: float
    conditioning: str | None = None
    loadability: float | None = None
    loadability_end: str | None = None
    branch: str | None = None
    constant_power: dict | None = None

    @cached_property
    def layout(self) -> Layout:
        return Layout.of(self.case.network, self.case.controller)

    def block(self, name: str) -> np.ndarray:
        return self.y[self.layout.slice(name)]

    @property
    def u(self) -> np.ndarray:
        return Model(self.case.network, self.case.controller, self.op).u(self.y)

    @property
    def saturated(self) -> np.ndarray:
        """Connected DGs of the nested family whose leakage is active."""
        c = self.case.controller
        return (self.op.dg_on & c.nested_family
                & metrics.saturated(self.layout.state(self.y, "v"), c.v_pos, c.v_neg))

    @property
    def sharing_spread(self) -> float:
        return metrics.sharing_spread(self.block("I_G"), self.case.network.I_rated, self.op.dg_on)

    @property
    def lambda_spread(self) -> float:
        """Spread of lambda over the connected DGs of the nested family (NaN without any)."""
        return metrics.consensus_spread(self.layout.state(self.y, "lambda"),
                                        self.op.dg_on & self.case.controller.nested_family)

    @property
    def voltage_ok(self) -> bool:
        """Every connected DG voltage u in [V_min, V_max]."""
        c = self.case.controller
        u = self.u[self.op.dg_on]
        return bool(np.all((u >= c.V_min) & (u <= c.V_max)))

    @property
    def bus_voltage_ok(self) -> bool:
        """Every energized bus voltage in [V_min, V_max] (u is bounded by the controller by
        construction; the buses are not)."""
        c = self.case.controller
        V = self.block("V_N")[self.op.bus_on]
        return bool(np.all((V >= c.V_min) & (V <= c.V_max)))

    def to_dict(self) -> dict:
        """The JSON form (lists in SI units)."""
        net = self.case.network
        lay = self.layout
        y = self.y
        return {
            "case": self.case.name, "scheme": self.case.variant,
            "connected_dgs": [net.dgs[i] for i in np.flatnonzero(self.op.dg_on)],
            "dgs": list(net.dgs), "lines": list(net.lines), "buses": list(net.buses),
            **{b: lay.state(y, b).tolist() for b in ("lambda", "zeta", "v")},
            "u": self.u.tolist(), "I_G": y[lay.I_G].tolist(), "I_E": y[lay.I_E].tolist(),
            "V_N": y[lay.V_N].tolist(),
            "I_G_pu": (y[lay.I_G] / net.I_rated).tolist(),
            "residual": self.residual, "residual_scaled": self.residual_scaled,
            "sharing_spread": self.sharing_spread, "lambda_spread": self.lambda_spread,
            "saturated": self.saturated.tolist(), "voltage_ok": self.voltage_ok,
            "bus_voltage_ok": self.bus_voltage_ok,
            "unique": True, "sigma_min_rel": self.sigma_min, "conditioning": self.conditioning,
            "solver": {"method": self.method, "nfev": self.nfev},
            "controllers": list(self.case.controller.types),
            "states": {d: {b: float(y[lay.offsets[b] + i])
                               for b in CONTROLLERS[self.case.controller.types[i]].state_names}
                       for i, d in enumerate(net.dgs)},
            "lambda_star": self.case.controller.reported_lambda_star,
            "constant_power_W": float(np.sum(self.op.P_on)),
            "loadability": self.loadability, "loadability_end": self.loadability_end,
            "branch": self.branch, "constant_power": self.constant_power,
            "converters": self._converters(),
        }

    def constant_power_lines(self) -> list[str]:
        """Plain-language lines on the constant-power loads (none without them): whether the
        demand is served as constant power, the loadability limit and what ends it, and which
        equilibrium this is."""
        cp = self.constant_power
        if cp is None:
            return []
        out = []
        if cp["served"]:
            out.append(f"constant-power loads: {cp['demand_W']:.6g} W, served as constant power "
                       "(every such load's bus at or above its threshold V_P)")
        else:
            worst = min(cp["below_threshold"], key=lambda r: r["V"] - r["V_P"])
            out.append(
                f"constant-power loads: the demand of {cp['demand_W']:.6g} W cannot be served as "
                f"constant power: {', '.join(r['load'] for r in cp['below_threshold'])} below "
                f"the threshold V_P (e.g. {worst['load']}'s bus at {worst['V']:.4g} V < V_P = "
                f"{worst['V_P']:.4g} V), where a load draws the conductance P / V_P^2; the loads "
                f"draw {cp['drawn_W']:.6g} W")
        lim, end = self.loadability, self.loadability_end or ""
        drawn = cp.get("limit_drawn_W")
        there = (f", of which the loads draw {drawn:.6g} W there" if drawn is not None
                 and abs(drawn - (lim or 0) * cp["demand_W"]) > 1e-6 * cp["demand_W"] else "")
        bound = "at least" if end.startswith("solver stall") else "at most"
        if lim is None:
            out.append(f"loadability limit: {end or 'not computed'}")
        elif lim == float("inf"):
            out.append(f"loadability limit: beyond {LOADABILITY_MAX:g}x the constant power")
        elif lim < 1.0:
            out.append(f"as constant power the grid can serve {bound} {lim:.4g}x the demand "
                       f"({lim * cp['demand_W']:.6g} W demanded{there}): {end}")
        else:
            out.append(f"loadability limit {lim:.4g}x the constant power ({lim * cp['demand_W']:.6g}"
                       f" W demanded{there}; margin {100 * (lim - 1):.3g} %): {end}")
        out.append(f"equilibrium: {self.branch}")
        return out

    def _converters(self) -> dict | None:
        """The averaged converters' output voltages and duty cycles (None when all zero-order)."""
        net = self.case.network
        cv = net.converter.idx
        if not cv.size:
            return None
        d = Model(net, self.case.controller, self.op).duty(self.y)
        v_out = converter.output_voltage({b: self.y[self.layout.slice(b)]
                                          for b in converter.STATES})
        return {"dgs": [net.dgs[i] for i in cv], "v_C": v_out.tolist(), "duty": d.tolist()}

    def to_frame(self):
        """Per-DG table: connection, current (A and p.u.), u, v, lambda, zeta, saturation (and,
        with averaged converters, their output voltage v_C and duty cycle)."""
        import pandas as pd

        net, lay, y, c = self.case.network, self.layout, self.y, self.case.controller
        df = pd.DataFrame({
            "controller": list(c.types),
            "connected": self.op.dg_on, "I_G": y[lay.I_G], "I_G_pu": y[lay.I_G] / net.I_rated,
            "u": self.u, **{b: y[lay.slice(b)] for b in lay.states},
            "saturated": self.saturated,
        }, index=pd.Index(net.dgs, name="dg"))
        cv = self._converters()
        if cv:
            idx = net.converter.idx
            for k, v in (("v_C", cv["v_C"]), ("duty", cv["duty"])):
                col = np.full(net.n_dg, np.nan)
                col[idx] = v
                df[k] = col
        return df

    def save(self, out: str | Path) -> list[Path]:
        """Write ``equilibrium.json`` and ``equilibrium.csv`` into ``out``."""
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        return [write_text(out / "equilibrium.json", to_json(self.to_dict())),
                write_frame(self.to_frame(), out / "equilibrium.csv")]

    def plot(self):
        """Bar chart of per-unit DG currents and DG voltages."""
        from ..plotting import plot_equilibrium

        return plot_equilibrium(self)
