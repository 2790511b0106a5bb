"""Result objects: they carry data and offer ``.summary()``, ``.to_frame()``, ``.save()``, ``.plot()``.

Computing happens in the core (:mod:`dcmg.simulate`, :mod:`dcmg.analysis`); writing and drawing are
delegated to :mod:`dcmg.io` and :mod:`dcmg.plotting` (imported lazily).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from . import metrics
from .case import Case
from .controllers import CONTROLLERS, integration_error
from .events import Window
from .model import Layout
from .operating import Operating
from .steady import LOADABILITY_MAX


def _lambda_star(c) -> float | None:
    """lambda* of the nested DGs when their B_lambda leakage is on, else None."""
    nested = c.mask("nested")
    return float(c.lambda_star[nested][0]) if np.any(c.B_lambda[nested] > 0) else None


#: groups of time-series columns that :meth:`Trajectory.to_frame` (``select=``) and
#: ``dcmg simulate --save`` may name, besides the single quantities: ``u`` and
#: ``integration_error`` (per DG) and the state blocks (``I_G``, ``I_E``, ``V_N``, the named
#: states of the controllers present, e.g. ``v``, ``lambda``, ``zeta``; ``i_L``, ``v_C``, ``x_v``,
#: ``x_c`` of averaged converters; ``rx`` of the receivers' copies of sampled links); ``all`` is
#: every column. ``controllers`` is every controller state of the case.
OUTPUT_GROUPS = {
    "dg": ("u", "integration_error", "I_G"),
    "lines": ("I_E",),
    "buses": ("V_N",),
    "controllers": (),
    "converters": ("i_L", "v_C", "x_v", "x_c"),
    "links": ("rx",),
}


def output_quantities(case, select=None) -> list[str]:
    """The time-series quantities of ``case``'s runs that ``select`` names, in the table's
    order: ``None`` or ``"all"`` for every one, else names of quantities or of
    :data:`OUTPUT_GROUPS` (a comma-separated string or a list). A group the grid lacks
    (``converters`` without averaged converters) is empty; an unknown name, or a quantity the
    grid lacks, is a one-line InputError."""
    from .errors import InputError

    lay = Layout.of(case.network, case.controller)
    have = ["u", "integration_error", *lay.blocks]
    groups = {**OUTPUT_GROUPS, "controllers": lay.states}
    if select is None:
        return have
    names = ([p.strip() for p in select.split(",")] if isinstance(select, str)
             else list(select) if isinstance(select, list | tuple) else None)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise InputError(f"output selection {select!r:.80}: give quantity or group names "
                         f"(one of: all, {', '.join(OUTPUT_GROUPS)}, {', '.join(have)})")
    want: set[str] = set()
    for n in names:
        if n == "all":
            want.update(have)
        elif n in groups:
            want.update(q for q in groups[n] if q in have)
        elif n in have:
            want.add(n)
        else:
            lacking = n in OUTPUT_GROUPS["converters"] + OUTPUT_GROUPS["links"]
            why = (f"this case has no {n} states (no averaged converters or sampled links)"
                   if lacking else "not a quantity or group")
            raise InputError(f"output selection {n!r}: {why} (one of: all, "
                             f"{', '.join(OUTPUT_GROUPS)}, {', '.join(have)})")
    if not want:
        raise InputError(f"output selection {select!r:.80}: this case has none of these "
                         f"quantities (it has: {', '.join(have)})")
    return [q for q in have if q in want]


@dataclass(eq=False)
class Trajectory:
    """A simulated run.

    Attributes
    ----------
    case : Case
    t : ndarray (T,)
        Output times [s].
    y : ndarray (T, n)
        States (layout :class:`~dcmg.model.Layout`, SI units).
    u : ndarray (T, n_dg)
        DG output voltages [V].
    window_index : ndarray (T,)
        Event window of each output time.
    windows : list of Window
    window_end_states : ndarray (n_windows, n)
        State at the end of each window (before the next event).
    stats : dict
        Integrator statistics (``steps``, ``rhs_evals``, ``jac_evals``, ``wall_s``, ...).
    """

    case: Case
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    window_index: np.ndarray
    windows: list[Window]
    window_end_states: np.ndarray
    stats: dict = field(default_factory=dict)

    @cached_property
    def layout(self) -> Layout:
        return Layout.of(self.case.network, self.case.controller)

    @property
    def names(self) -> list[str]:
        return self.layout.names(self.case.network, self.case.controller)

    def block(self, name: str) -> np.ndarray:
        """States of one block (``I_G``, ``I_E``, ``V_N``, a controller state such as ``lambda``
        or ``eta``), (T, size)."""
        return self.y[:, self.layout.slice(name)]

    @property
    def I_G(self) -> np.ndarray:
        return self.block("I_G")

    @property
    def V_N(self) -> np.ndarray:
        return self.block("V_N")

    @property
    def lam(self) -> np.ndarray:
        """The nested family's lambda, (T, n_dg) (zeros without such a DG)."""
        return self.layout.state(self.y, "lambda")

    @cached_property
    def dg_on(self) -> np.ndarray:
        """(T, n_dg) connection mask."""
        per_win = np.array([w.op.dg_on for w in self.windows])
        return per_win[self.window_index]

    @cached_property
    def saturated(self) -> np.ndarray:
        """(T, n_dg) the DGs saturated at each output time: connected, on the nested controller
        or its predecessor, with the anti-windup leakage active (``v`` beyond a knee ``v_pos``
        or ``v_neg``; :func:`dcmg.metrics.saturated`, the one definition dcmg uses)."""
        c = self.case.controller
        return self.dg_on & c.nested_family & metrics.saturated(self.layout.state(self.y, "v"),
                                                                c.v_pos, c.v_neg)

    @property
    def integration_error(self) -> np.ndarray:
        """``Lambda I_G - sigma(lambda)`` per DG, (T, n_dg) (NaN outside the nested family)."""
        return integration_error(self.case.controller, self.I_G, self.case.network.I_rated,
                                 self.lam)

    @cached_property
    def output_voltage(self) -> np.ndarray:
        """(T, n_dg) each converter's output voltage [V]: ``u`` for a zero-order DG, the filter
        capacitor voltage ``v_C`` for an averaged converter (which tracks ``u`` through its inner
        loops)."""
        out = np.array(self.u, copy=True)
        cv = self.case.network.converter.idx
        if cv.size:
            out[:, cv] = self.block("v_C")
        return out

    def _converter_summary(self) -> dict | None:
        """Containment of the averaged converters' output voltages and their duty-cycle range."""
        net, c = self.case.network, self.case.controller
        cv = net.converter.idx
        if not cv.size:
            return None
        from .model import Model

        on = self.dg_on[:, cv]
        ok, lo, hi = metrics.voltage_containment(self.output_voltage[:, cv], on, c.V_min, c.V_max)
        duty = np.full((self.t.size, cv.size), np.nan)
        for k, w in enumerate(self.windows):
            sel = self.window_index == k
            if sel.any():
                duty[sel] = Model(net, c, w.op).duty(self.y[sel])
        duty = np.where(on, duty, np.nan)
        fin = np.isfinite(duty)
        return {"dgs": [net.dgs[i] for i in cv], "voltage_containment": ok, "v_C_min": lo,
                "v_C_max": hi, "duty_min": float(np.min(duty[fin])) if fin.any() else None,
                "duty_max": float(np.max(duty[fin])) if fin.any() else None}

    def summary(self) -> dict:
        """Voltage containment, per-window sharing and consensus at the window ends, statistics."""
        c, net = self.case.controller, self.case.network
        ok, lo, hi = metrics.voltage_containment(self.u, self.dg_on, c.V_min, c.V_max)
        lay = self.layout
        wins = []
        sat = self.saturated
        for k, (w, ye) in enumerate(zip(self.windows, self.window_end_states, strict=True)):
            on = w.op.dg_on
            IG = ye[lay.I_G]
            lam = lay.state(ye, "lambda")
            err = integration_error(c, IG, net.I_rated, lam)
            fam = on & c.nested_family
            wins.append({
                "start": w.start, "end": w.end,
                "events": [e.describe() for e in w.events],
                "control_on": bool(w.op.control_on),
                "connected_dgs": [net.dgs[i] for i in np.flatnonzero(on)],
                "sharing_spread_end": metrics.sharing_spread(IG, net.I_rated, on),
                "lambda_spread_end": metrics.consensus_spread(lam, fam),
                "max_abs_integration_error_end": (float(np.max(np.abs(err[fam]))) if fam.any()
                                                  else None),
                "saturated_end": [net.dgs[i] for i in np.flatnonzero(
                    fam & metrics.saturated(lay.state(ye, "v"), c.v_pos, c.v_neg))],
                "saturated_during": [net.dgs[i] for i in np.flatnonzero(
                    sat[self.window_index == k].any(axis=0))],
            })
        bus_on = np.array([w.op.bus_on for w in self.windows])[self.window_index]
        bands = metrics.band_report(self.t, self.V_N, bus_on, c.V_min, c.V_max)
        return {
            "case": self.case.name, "scheme": self.case.variant, "source": self.case.source,
            "t_end": float(self.case.scenario.t_end),
            "voltage_containment": ok, "u_min": lo, "u_max": hi,
            "V_min": c.V_min, "V_max": c.V_max,
            "bus_voltages": {
                "within_band": bands["within"], "band": [c.V_min, c.V_max],
                "min": float(np.nanmin(bands["min"])), "max": float(np.nanmax(bands["max"])),
                "time_outside_s": float(np.max(bands["time_outside"])),
                "per_bus": {b: {"min": float(bands["min"][k]), "max": float(bands["max"][k]),
                                "time_outside_s": float(bands["time_outside"][k])}
                            for k, b in enumerate(net.buses)}},
            "windows": wins,
            "controllers": dict(zip(net.dgs, c.types, strict=True)),
            "converters": self._converter_summary(),
            "lambda_star": _lambda_star(c),
            "stats": dict(self.stats),
        }

    def output_quantities(self, select=None) -> list[str]:
        """The quantities that ``select`` names (:func:`output_quantities`)."""
        return output_quantities(self.case, select)

    def output_shape(self, select=None, every: int | None = None,
                     dt: float | None = None) -> tuple[int, int]:
        """Rows and columns (the window column included) of :meth:`to_frame` with these
        arguments, without building it."""
        lay, n_dg = self.layout, self.case.network.n_dg
        qs = self.output_quantities(select)
        cols = 1 + sum(n_dg for q in qs if q in ("u", "integration_error")) + sum(
            lay.sizes[lay.blocks.index(q)] for q in qs if q in lay.blocks)
        return int(self.output_rows(every, dt).size), int(cols)

    def output_rows(self, every: int | None = None, dt: float | None = None) -> np.ndarray:
        """Indices of the output times a thinned table keeps: every ``every``-th time of each
        event window counted from its first, or (``dt`` [s]) the first time in each interval
        ``[k dt, (k + 1) dt)``; the first and last time of every window (the event instants and
        the window ends) are always kept. Neither: every time."""
        from .errors import InputError

        n = self.t.size
        if every is not None and dt is not None:
            raise InputError("thinning: give every or dt, not both")
        if every is None and dt is None:
            return np.arange(n)
        if every is not None and (isinstance(every, bool) or not isinstance(every, int | np.integer)
                                  or every < 1):
            raise InputError(f"thinning: every = {every!r}: must be an integer >= 1")
        if dt is not None and not (isinstance(dt, int | float | np.number)
                                   and not isinstance(dt, bool) and np.isfinite(dt) and dt > 0):
            raise InputError(f"thinning: dt = {dt!r}: must be a positive number of seconds")
        keep = np.zeros(n, bool)
        if n == 0:
            return np.flatnonzero(keep)
        wi = np.asarray(self.window_index)
        first = np.flatnonzero(np.r_[True, wi[1:] != wi[:-1]])
        last = np.r_[first[1:] - 1, n - 1]
        keep[first] = keep[last] = True
        if every is not None:
            for a, b in zip(first, last, strict=True):
                keep[a:b + 1:int(every)] = True
        else:
            k = np.floor(self.t / float(dt))
            keep |= np.r_[True, k[1:] != k[:-1]]
        return np.flatnonzero(keep)

    def to_frame(self, select=None, every: int | None = None, dt: float | None = None):
        """pandas DataFrame indexed by time: the event window, DG voltages ``u``, integration
        errors and every state; ``select`` keeps some quantities (:meth:`output_quantities`),
        ``every`` or ``dt`` thins the times (:meth:`output_rows`)."""
        import pandas as pd

        net = self.case.network
        qs = self.output_quantities(select)
        rows = self.output_rows(every, dt)
        names = self.names
        parts, cols = [], []
        if "u" in qs:
            parts.append(self.u[rows])
            cols += [f"u[{d}]" for d in net.dgs]
        if "integration_error" in qs:
            parts.append(integration_error(self.case.controller, self.I_G[rows], net.I_rated,
                                           self.lam[rows]))
            cols += [f"integration_error[{d}]" for d in net.dgs]
        idx = np.concatenate([np.arange(self.layout.n)[self.layout.slice(b)]
                              for b in self.layout.blocks if b in qs] or [np.zeros(0, int)])
        parts.append(self.y[np.ix_(rows, idx)])
        cols += [names[k] for k in idx]
        df = pd.DataFrame(np.hstack(parts) if parts else np.zeros((rows.size, 0)), columns=cols,
                          index=pd.Index(self.t[rows], name="t"))
        df.insert(0, "window", np.asarray(self.window_index)[rows])
        return df

    def save(self, out: str | Path, fmt: str = "csv", figures: bool = True, select=None,
             every: int | None = None, dt: float | None = None) -> list[Path]:
        """Write ``timeseries.<csv|parquet>``, ``summary.json`` and (optionally) the PNG panels.
        ``select``, ``every`` and ``dt`` choose the table's columns and times
        (:meth:`to_frame`); ``summary.json`` and the figures always come from every output time
        and state."""
        from .io import save, write_trajectory

        self.output_quantities(select)          # bad arguments fail before anything is written
        self.output_rows(every, dt)
        return save(out, lambda d: write_trajectory(self, d, fmt=fmt, figures=figures,
                                                    select=select, every=every, dt=dt))

    def plot(self, which: str = "all"):
        """Matplotlib figure of the paper's panels: DG voltages, DG currents, integration errors."""
        from .plotting import plot_trajectory

        return plot_trajectory(self, which=which)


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
        from .model import Model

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
            "lambda_star": _lambda_star(self.case.controller),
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
        from .model import Model

        d = Model(net, self.case.controller, self.op).duty(self.y)
        return {"dgs": [net.dgs[i] for i in cv], "v_C": self.y[self.layout.slice("v_C")].tolist(),
                "duty": d.tolist()}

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
        from .io import save, write_equilibrium

        return save(out, lambda d: write_equilibrium(self, d))

    def plot(self):
        """Bar chart of per-unit DG currents and DG voltages."""
        from .plotting import plot_equilibrium

        return plot_equilibrium(self)


@dataclass(eq=False)
class ConstantPowerSweep:
    """Result of :func:`dcmg.cpl_sweep`: one row per constant-power share (equilibrium,
    loadability limit, rightmost mode, damping, and the scenario's containment and sharing) and
    the share where stability or the equilibrium is lost (``limit``, or None)."""

    case: Case
    rows: list
    limit: dict | None = None

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame(self.rows).set_index("share")

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, float | np.floating):
                return None if not np.isfinite(v) else float(v)
            return v.item() if isinstance(v, np.generic) else v

        return {"case": self.case.name, "scheme": self.case.variant,
                "points": [{k: clean(v) for k, v in r.items()} for r in self.rows],
                "limit": None if self.limit is None else {k: clean(v) for k, v in
                                                          self.limit.items()}}

    def save(self, out: str | Path) -> list[Path]:
        """``cpl_sweep.csv``, ``cpl_sweep.json`` and ``cpl_sweep.png``."""
        from .io import save, write_cpl_sweep

        return save(out, lambda d: write_cpl_sweep(self, d))

    def plot(self):
        """Rightmost eigenvalue, loadability limit and (when simulated) the lowest bus voltage
        against the constant-power share."""
        from .plotting import plot_cpl_sweep

        return plot_cpl_sweep(self)


@dataclass(eq=False)
class ConverterSweep:
    """Result of :func:`dcmg.converter_sweep`: one row per voltage-loop bandwidth ``f_v``
    (rightmost mode, the fast subsystem's slowest time constant ``epsilon_s`` at the equilibrium,
    ``ratio = min(tau_p, tau_d) / epsilon``, ``slowdown`` against the zero-order model), the
    zero-order reference row, the separation limit [Hz] (or None) and the scenario with each
    converter model (or None)."""

    case: Case
    rows: list
    zero_order: dict
    separation_limit_hz: float | None = None
    scenario: dict | None = None

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame(self.rows).set_index("f_v")

    def scenario_frame(self):
        """One row per converter model: the scenario's containment, duty cycles and sharing."""
        import pandas as pd

        return pd.DataFrame(self.scenario or {}).T.rename_axis("converter")

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, float | np.floating):
                return None if not np.isfinite(v) else float(v)
            return v.item() if isinstance(v, np.generic) else v

        def row(r):
            return {k: clean(v) for k, v in r.items()}

        return {"case": self.case.name, "scheme": self.case.variant,
                "points": [row(r) for r in self.rows], "zero_order": row(self.zero_order),
                "separation_limit_hz": self.separation_limit_hz,
                "slowdown_threshold": 1.1,
                "scenario": None if self.scenario is None else
                {k: row(v) for k, v in self.scenario.items()}}

    def save(self, out: str | Path) -> list[Path]:
        """``converter_sweep.csv``, ``converter_scenario.csv``, ``converter_sweep.json`` and
        ``converter_sweep.png``."""
        from .io import save, write_converter_sweep

        return save(out, lambda d: write_converter_sweep(self, d))

    def plot(self):
        """epsilon (with the zero-order value and the separation limit) and the rightmost
        eigenvalue against the voltage-loop bandwidth."""
        from .plotting import plot_converter_sweep

        return plot_converter_sweep(self)


@dataclass(eq=False)
class DelayModes:
    """Result of :func:`dcmg.delay_eig`: the rightmost characteristic roots of the linearization
    with every link delayed by ``delay`` [s] (refined, with their relative residuals), the
    verdict without the conserved modes, and whether they are trusted (``converged``): the
    argument principle counted as many roots right of a line left of them as the discretization
    found (``verified``; ``check`` has the line ``abscissa``, the ``count``, the ``found`` and the
    eigen-``solver``), or, when no count could be made, the rightmost root with ``2 N`` nodes
    (``rightmost_2N``) agrees to 1e-6."""

    case: Case
    delay: float
    roots: np.ndarray
    residuals: np.ndarray
    max_real: float
    stable: bool
    converged: bool
    N: int
    rightmost_2N: complex | None
    verified: bool | None = None
    check: dict = field(default_factory=dict)

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"re": self.roots.real, "im": self.roots.imag,
                             "freq_hz": np.abs(self.roots.imag) / (2 * np.pi),
                             "residual": self.residuals})

    def to_dict(self) -> dict:
        return {"case": self.case.name, "scheme": self.case.variant, "delay_s": self.delay,
                "stable": self.stable, "max_real": self.max_real, "converged": self.converged,
                "N": self.N, "verified": self.verified, "check": dict(self.check),
                "rightmost_2N": (None if self.rightmost_2N is None else
                                 [self.rightmost_2N.real, self.rightmost_2N.imag]),
                "roots": [[float(z.real), float(z.imag)] for z in self.roots],
                "residuals": self.residuals.tolist()}

    def save(self, out: str | Path) -> list[Path]:
        """``delay_modes.csv``, ``delay_modes.json`` and ``delay_modes.png``."""
        from .io import save, save_figures, to_json, write_frame, write_text

        return save(out, lambda d: [write_frame(self.to_frame(), d / "delay_modes.csv"),
                                    write_text(d / "delay_modes.json", to_json(self.to_dict())),
                                    *save_figures(self.plot(), d / "delay_modes.png",
                                                  d / "delay_modes.pdf")])

    def plot(self):
        """The roots in the complex plane."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
        ax.plot(self.roots.real, self.roots.imag, "x")
        ax.axvline(0.0, color="k", lw=0.7)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.grid(alpha=0.3)
        ax.set_title(f"Rightmost roots, link delay {self.delay:g} s: {self.case.label}",
                     fontsize=9)
        return fig


@dataclass(eq=False)
class DelayMargin:
    """Result of :func:`dcmg.delay_margin`: ``result`` (``margin_s`` or None, the rightmost root
    just past it and its frequency), the scanned delays with the rightmost non-conserved real part
    at each and whether the spectral discretization converged there, and the simulation checks
    at 0.9 and 1.1 times the margin."""

    case: Case
    result: dict
    delays: np.ndarray
    max_real: np.ndarray
    converged: np.ndarray
    checks: list

    @property
    def margin_s(self) -> float | None:
        return self.result["margin_s"]

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"delay_s": self.delays, "max_real": self.max_real,
                             "stable": self.max_real < 0, "converged": self.converged}
                            ).set_index("delay_s")

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, complex | np.complexfloating):
                return [float(v.real), float(v.imag)]
            if isinstance(v, float | np.floating):
                return float(v) if np.isfinite(v) else None
            return v.item() if isinstance(v, np.generic) else v

        return {"case": self.case.name, "scheme": self.case.variant,
                **{k: clean(v) for k, v in self.result.items()},
                "scan": [{"delay_s": float(d), "max_real": float(r), "converged": bool(c)}
                         for d, r, c in zip(self.delays, self.max_real, self.converged,
                                            strict=True)],
                "simulation_checks": [{k: clean(v) for k, v in c.items()} for c in self.checks]}

    def save(self, out: str | Path) -> list[Path]:
        """``delay_margin.csv``, ``delay_margin.json`` and ``delay_margin.png``."""
        from .io import save, save_figures, to_json, write_frame, write_text

        return save(out, lambda d: [write_frame(self.to_frame(), d / "delay_margin.csv"),
                                    write_text(d / "delay_margin.json", to_json(self.to_dict())),
                                    *save_figures(self.plot(), d / "delay_margin.png",
                                                  d / "delay_margin.pdf")])

    def plot(self):
        """The rightmost non-conserved real part against the common link delay."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7.0, 3.4), layout="constrained")
        ax.semilogx(self.delays, self.max_real, "o-", ms=3, lw=1.1)
        ax.axhline(0.0, color="k", lw=0.7)
        if self.margin_s is not None:
            ax.axvline(self.margin_s, color="tab:red", ls="--", lw=0.9)
            ax.annotate(f"delay margin {self.margin_s:.4g} s", (self.margin_s, 0.0),
                        xytext=(4, 6), textcoords="offset points", color="tab:red", fontsize=8)
        ax.set_xlabel("delay of every link [s]")
        ax.set_ylabel("rightmost root, Re [1/s]")
        ax.grid(alpha=0.3, which="both")
        ax.set_title(f"Delay margin: {self.case.label}", fontsize=10)
        return fig


@dataclass(eq=False)
class NotApplicable:
    """Result of :func:`dcmg.certify` for a case the paper's certificate does not cover (a DG on
    another controller than the paper's): ``reason`` says why."""

    case: Case
    reason: str
    applicable = False
    passed = False

    def to_dict(self) -> dict:
        return {"case": self.case.name, "scheme": self.case.variant, "applicable": False,
                "passed": False, "reason": self.reason,
                "controllers": dict(zip(self.case.network.dgs, self.case.controller.types,
                                        strict=True))}

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"set": [], "reason": []})

    def save(self, out: str | Path) -> list[Path]:
        """``certificate.json`` into ``out``."""
        from .io import save, to_json, write_text

        return save(out, lambda d: [write_text(d / "certificate.json", to_json(self.to_dict()))])

    def plot(self, ax=None):
        """A panel that states the reason (nothing to draw)."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 1.6)) if ax is None else (ax.figure, ax)
        ax.axis("off")
        ax.text(0.01, 0.5, f"certificate not applicable: {self.reason}", wrap=True, fontsize=9,
                va="center")
        return fig


@dataclass(eq=False)
class Certificate:
    """Result of :func:`dcmg.certify`: Assumptions 1, 2, 4 and the bounds of Theorem 2.

    ``results`` maps each lambda set (``consensus``, ``sweeps``, ``random``, ``worst_case``) to its
    points: ``lam`` (N, m), ``S`` (N, m, m) the symmetric part of dM/dlambda, ``min_eig``,
    ``dd_margin``, ``converged``, ``residual``.
    """

    case: Case
    results: dict
    lam_eq: np.ndarray
    dgs: list
    assumption1: dict
    assumption2: dict
    assumption4: dict
    bounds: dict
    line_time_constants: np.ndarray
    line_s: np.ndarray
    #: with averaged converters: what the certificate still states (None when all zero-order)
    converter: dict | None = None

    applicable = True

    @property
    def passed(self) -> bool:
        return bool(self.assumption1["passed"] and self.assumption2["passed"]
                    and self.assumption4["passed"])

    def to_dict(self) -> dict:
        a1 = {k: v for k, v in self.assumption1.items()}
        return {"case": self.case.name, "scheme": self.case.variant, "dgs": self.dgs,
                "lambda_equilibrium": self.lam_eq.tolist(),
                "assumption1": a1, "assumption2": self.assumption2,
                "assumption4": self.assumption4, "bounds": self.bounds, "passed": self.passed,
                "converter": self.converter}

    def to_frame(self):
        """One row per evaluated lambda point: set, lambda, smallest eigenvalue, margin, S entries."""
        import pandas as pd

        rows = []
        m = len(self.dgs)
        for name, r in self.results.items():
            df = pd.DataFrame(r["lam"], columns=[f"lambda[{d}]" for d in self.dgs])
            df.insert(0, "set", name)
            df["converged"] = r["converged"]
            df["residual"] = r["residual"]
            df["min_eig"] = r["min_eig"]
            df["dd_margin"] = r["dd_margin"]
            for i in range(m):
                for j in range(i, m):
                    df[f"S[{self.dgs[i]},{self.dgs[j]}]"] = r["S"][:, i, j]
            rows.append(df)
        return pd.concat(rows, ignore_index=True)

    def save(self, out: str | Path) -> list[Path]:
        """``certificate.json``, ``points.csv`` and ``monotonicity.png`` into ``out``."""
        from .io import save, write_certificate

        return save(out, lambda d: write_certificate(self, d))

    def plot(self, ax=None):
        """Selected entries of dM/dlambda|sym on the consensus line (the Case Study 1 panel)."""
        from .plotting import plot_certificate

        return plot_certificate(self, ax=ax)


def _agreement(ours: bool, paper: str | None) -> str:
    if not paper:
        return "no statement"
    if paper == "inconclusive":
        return "paper inconclusive"
    paper_holds = paper in ("holds", "likely holds")
    return "agrees" if paper_holds == ours else "differs"


@dataclass(eq=False)
class CaseStudy1:
    """Certificates of several schemes of one case (the paper's Case Study 1)."""

    certificates: dict

    def to_frame(self):
        """Verdict table: one row per scheme, ours beside the paper's."""
        import pandas as pd

        rows = []
        for s, c in self.certificates.items():
            a4, a2 = c.assumption4, c.assumption2
            meta = c.case.params.get("variant_meta", {})
            rows.append({
                "scheme": s, "assumption4": a4["verdict"],
                "min_eig": a4["min_eig"], "diag_dominance_margin": a4["diag_dominance_margin"],
                "witness_lambda": a4["witness_lambda"], "not_converged": a4["not_converged"],
                "consensus_min_eig": a4["sets"]["consensus"].get("min_eig"),
                "assumption2": "holds" if a2["passed"] else "fails", "epsilon_s": a2["epsilon_s"],
                "epsilon_at_equilibrium_s": a2["epsilon_at_equilibrium_s"],
                "paper_assumption4": meta.get("paper_assumption4"),
                "agreement": (_agreement(a4["passed"], meta.get("paper_assumption4"))
                              if a4["verdict"] != "not evaluated" else "not evaluated"),
                "paper_says": meta.get("paper_says"),
            })
        return pd.DataFrame(rows).set_index("scheme")

    def to_dict(self) -> dict:
        return {"schemes": {s: c.to_dict() for s, c in self.certificates.items()},
                "table": self.to_frame().reset_index().to_dict(orient="records")}

    def plot(self):
        """One panel per scheme (a grid of three columns): entries of dM/dlambda|sym on the
        consensus line, the smallest eigenvalue there and over the whole box."""
        from .plotting import plot_monotonicity_grid

        return plot_monotonicity_grid(self.certificates, titles={
            s: f"Scheme {s}: Assumption 4 {c.assumption4['verdict']} (box min "
               f"{c.assumption4['min_eig']:.2f})" for s, c in self.certificates.items()})

    def save(self, out: str | Path) -> list[Path]:
        from .io import save, write_case_study_1

        return save(out, lambda d: write_case_study_1(self, d))


@dataclass(eq=False)
class EigenResult:
    """Linearization of a case at an equilibrium and its modes (held states removed).

    ``A`` is the state matrix over ``names``; ``right``/``left`` the eigenvectors (``w_i^H v_i = 1``);
    ``participation_complex[k, i] = v_ki conj(w_ki)``; ``B`` maps the per-bus constant-current loads
    (``input_names``) into the states.
    """

    case: Case
    op: Operating
    operating_point: str
    y: np.ndarray
    A: np.ndarray
    names: list
    eigenvalues: np.ndarray
    right: np.ndarray
    left: np.ndarray
    participation_complex: np.ndarray
    residual: float
    keep: np.ndarray
    B: np.ndarray
    input_names: list
    equilibrium: bool = True
    #: number of conserved linear sums of the controllers' states (docs/controllers.md): each is
    #: an exact zero eigenvalue, the direction along the manifold of equilibria the sum labels
    conserved: int = 0

    @cached_property
    def conserved_modes(self) -> np.ndarray:
        """Mask of the modes of the conserved sums: the ``conserved`` eigenvalues nearest zero."""
        mask = np.zeros(self.eigenvalues.size, bool)
        if self.conserved:
            mask[np.argsort(np.abs(self.eigenvalues))[:self.conserved]] = True
        return mask

    @property
    def max_real(self) -> float:
        """Largest real part over the modes, the conserved sums' zero modes left out."""
        ev = self.eigenvalues[~self.conserved_modes]
        return float(ev.real.max()) if ev.size else float("-inf")

    @property
    def stable(self) -> bool:
        """Every mode but the conserved sums' decays (those are exact zeros: each sum keeps the
        value it has, and the rest of the state converges)."""
        return self.max_real < 0

    @property
    def freq_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalues.imag) / (2 * np.pi)

    @property
    def damping(self) -> np.ndarray:
        a = np.abs(self.eigenvalues)
        return np.where(a > 0, -self.eigenvalues.real / np.where(a > 0, a, 1.0), 1.0)

    @property
    def participation(self) -> np.ndarray:
        """Magnitudes of the participation factors normalized per mode (columns sum to one)."""
        P = np.abs(self.participation_complex)
        return P / P.sum(axis=0, keepdims=True)

    @property
    def slowest(self) -> int:
        """Index of the mode closest to the imaginary axis (the conserved sums' left out)."""
        re = np.where(self.conserved_modes, -np.inf, self.eigenvalues.real)
        return int(np.argmax(re))

    @property
    def least_damped(self) -> int | None:
        """Index of the oscillatory mode with the smallest damping ratio (None if none)."""
        osc = np.flatnonzero(np.abs(self.eigenvalues.imag) > 1e-9 * np.abs(self.eigenvalues))
        return None if osc.size == 0 else int(osc[np.argmin(self.damping[osc])])

    def modes(self, top: int = 5) -> list[dict]:
        P = self.participation
        out = []
        for i, ev in enumerate(self.eigenvalues):
            idx = np.argsort(-P[:, i])[:top]
            out.append({"re": float(ev.real), "im": float(ev.imag), "freq_hz": float(self.freq_hz[i]),
                        "damping": float(self.damping[i]),
                        "participation": {self.names[k]: float(P[k, i]) for k in idx}})
        return out

    @property
    def equilibrium_table(self) -> dict:
        """lambda and zeta at the equilibrium (the paper's Table "Equilibrium")."""
        lay = Layout.of(self.case.network, self.case.controller)
        dgs = self.case.network.dgs
        return {b: dict(zip(dgs, lay.state(self.y, b).tolist(), strict=True))
                for b in ("lambda", "zeta")}

    def to_dict(self) -> dict:
        ld = self.least_damped
        return {"case": self.case.name, "scheme": self.case.variant,
                "operating_point": self.operating_point, "n_states": len(self.names),
                "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
                "max_real": self.max_real, "stable": self.stable,
                "conserved_sums": self.conserved,
                "conserved_eigenvalues": [[float(e.real), float(e.imag)]
                                          for e in self.eigenvalues[self.conserved_modes]],
                "slowest_mode": self.slowest, "least_damped_mode": ld,
                "equilibrium": self.equilibrium_table, "is_equilibrium": self.equilibrium,
                "equilibrium_residual" if self.equilibrium else "drift": self.residual,
                "modes": self.modes()}

    def to_frame(self):
        """One row per mode: eigenvalue, frequency, damping, the most participating state."""
        import pandas as pd

        P = self.participation
        top = [self.names[k] for k in np.argmax(P, axis=0)]
        return pd.DataFrame({"re": self.eigenvalues.real, "im": self.eigenvalues.imag,
                             "freq_hz": self.freq_hz, "damping": self.damping,
                             "time_constant_s": np.where(self.eigenvalues.real < 0,
                                                         -1 / self.eigenvalues.real, np.inf),
                             "dominant_state": top, "dominant_participation": P.max(axis=0),
                             "conserved_sum": self.conserved_modes})

    def participation_frame(self):
        """States x modes table of normalized participation factors."""
        import pandas as pd

        return pd.DataFrame(self.participation, index=self.names,
                            columns=[f"mode{i}" for i in range(len(self.eigenvalues))])

    def to_statespace(self):
        """A python-control ``StateSpace``: inputs the per-bus load currents, outputs all states."""
        try:
            import control
        except ImportError:
            from .errors import InputError

            raise InputError("to_statespace needs python-control: pip install 'dcmg[control]'") from None
        n = len(self.names)
        return control.ss(self.A, self.B, np.eye(n), np.zeros((n, self.B.shape[1])),
                          states=list(self.names), inputs=list(self.input_names),
                          outputs=list(self.names))

    def save(self, out: str | Path) -> list[Path]:
        """``eigen.json``, ``modes.csv``, ``participation.csv``, ``linear_model.npz`` and ``.mat``,
        ``eigenvalues.png``."""
        from .io import save, write_eigen

        return save(out, lambda d: write_eigen(self, d))

    def plot(self, zoom: float | None = None):
        """Eigenvalue map: all modes and a zoom near the imaginary axis (half-width ``zoom``)."""
        from .plotting import plot_eigen

        return plot_eigen(self, zoom=zoom)


@dataclass(eq=False)
class SweepResult:
    """Eigenvalues along a parameter sweep (``paths`` all set to each of ``values``)."""

    case: Case
    paths: list
    values: np.ndarray
    eigenvalues: np.ndarray   # (n_points, n_states) complex
    max_real: np.ndarray
    lam: np.ndarray
    zeta: np.ndarray
    residual: np.ndarray
    newton: np.ndarray        # whether a Newton solve was needed at the point
    operating_point: str = "normal"

    @property
    def stable(self) -> np.ndarray:
        return self.max_real < 0

    def to_dict(self, eigenvalues: bool = True) -> dict:
        pts = []
        for k, v in enumerate(self.values):
            d = {"value": float(v), "max_real": float(self.max_real[k]),
                 "stable": bool(self.stable[k]), "equilibrium_residual": float(self.residual[k])}
            if eigenvalues:
                d["eigenvalues"] = [[float(e.real), float(e.imag)] for e in self.eigenvalues[k]]
            pts.append(d)
        return {"case": self.case.name, "scheme": self.case.variant, "paths": self.paths,
                "operating_point": self.operating_point, "all_stable": bool(self.stable.all()),
                "sweep": pts}

    def to_frame(self):
        """One row per (point, mode)."""
        import pandas as pd

        n, m = self.eigenvalues.shape
        return pd.DataFrame({"value": np.repeat(self.values, m), "mode": np.tile(np.arange(m), n),
                             "re": self.eigenvalues.real.ravel(), "im": self.eigenvalues.imag.ravel()})

    def save(self, out: str | Path) -> list[Path]:
        """``sweep.json``, ``sweep.csv`` and the loci ``sweep_loci.png``."""
        from .io import save, write_sweep

        return save(out, lambda d: write_sweep(self, d))

    def plot(self, zoom: float | None = None):
        """Eigenvalue loci coloured by the swept value: full view and a zoom near the imaginary axis."""
        from .plotting import plot_sweep

        return plot_sweep(self, zoom=zoom)


@dataclass(eq=False)
class Comparison:
    """Result of :func:`dcmg.compare`: one run per controller spec, measured alike.

    ``runs`` maps each spec to its :class:`Trajectory` (partial when the run failed, see
    ``errors``); ``wall_s`` the wall time of each run (compilation excluded after the first).
    """

    case: Case
    specs: list
    runs: dict
    errors: dict
    wall_s: dict

    def windows_frame(self):
        """One row per (controller, event window): the metrics of
        :func:`dcmg.analysis.compare.window_metrics`."""
        import pandas as pd

        from .analysis.compare import window_metrics

        rows = []
        for spec in self.specs:
            if spec in self.runs:
                for r in window_metrics(self.runs[spec]):
                    rows.append({"controller": spec, **r})
        return pd.DataFrame(rows)

    def to_frame(self):
        """One row per controller: containment over the whole run, and the worst of each window
        metric over the windows with the controller active. Containment of a run that did not
        complete is False when its partial trajectory left the band and None (not established)
        when it did not: what a run would have done after it stopped is unknown."""
        import pandas as pd

        from .analysis.certificate import not_applicable

        W = self.windows_frame()
        rows = []
        for spec in self.specs:
            run = self.runs.get(spec)
            c = (run.case if run is not None else self.case).controller
            row = {"controller": spec, "completed": spec not in self.errors,
                   "V_min": c.V_min, "V_max": c.V_max}
            if run is not None and not W.empty:
                w = W[(W.controller == spec) & W.control_on]
                u_in = bool((w.u_min >= c.V_min).all() and (w.u_max <= c.V_max).all())
                bus_in = bool((w.bus_min >= c.V_min).all() and (w.bus_max <= c.V_max).all())
                complete = spec not in self.errors
                row.update({
                    "u_min": w.u_min.min(), "u_max": w.u_max.max(),
                    "u_contained": u_in if complete or not u_in else None,
                    "u_outside_s": w.u_outside_s.sum(),
                    "bus_min": w.bus_min.min(), "bus_max": w.bus_max.max(),
                    "bus_contained": bus_in if complete or not bus_in else None,
                    "bus_outside_s": w.bus_outside_s.sum(),
                    "sharing_spread_max": w.sharing_spread_end.max(),
                    "settling_max_s": w.settling_s.max(),
                    "windows_not_settled": int(w.settling_s.isna().sum()),
                    "current_peak_pu": w.current_peak_pu.max(),
                    "current_overshoot_pu": w.current_overshoot_pu.max(),
                    "avg_voltage_error_max": w.avg_voltage_error_end.abs().max(),
                    "steps": run.stats.get("steps"), "wall_s": self.wall_s.get(spec),
                })
            cert = not_applicable(run.case if run is not None else self.case)
            row["certificate"] = "applies" if not cert else "not applicable"
            row["error"] = self.errors.get(spec, "")
            rows.append(row)
        return pd.DataFrame(rows).set_index("controller")

    def to_dict(self) -> dict:
        return {"case": self.case.name, "scheme": self.case.variant, "controllers": self.specs,
                "summary": self.to_frame().reset_index().to_dict(orient="records"),
                "windows": self.windows_frame().to_dict(orient="records"),
                "errors": self.errors}

    def save(self, out: str | Path, figures: bool = True) -> list[Path]:
        """``comparison.csv`` (per controller), ``comparison_windows.csv``, ``comparison.json`` and
        one figure per quantity (``compare_<quantity>.png``)."""
        from .io import save, write_comparison

        return save(out, lambda d: write_comparison(self, d, figures=figures))

    def plot(self, quantity: str = "dg_voltages"):
        """One figure of ``quantity`` (:data:`dcmg.plotting.COMPARE_QUANTITIES`) with every
        controller: a panel per controller, or overlaid for the grid-wide signals."""
        from .plotting import plot_comparison

        return plot_comparison(self, quantity)


@dataclass(eq=False)
class Probe:
    """Result of :func:`dcmg.probe`: random initial states around the equilibrium, simulated.

    ``distance[k, i]`` is sample k's scaled RMS distance from the equilibrium at ``t[i]`` (NaN after
    a failed run stopped); ``rate[k]`` its fitted exponential rate [1/s]; ``reached[k]`` whether
    its final distance is below ``reach_tol``. ``eig_rate`` is the linearization's slowest rate,
    ``certificate`` the case's :class:`Certificate` (None when not computed or not applicable).
    ``peaks[block][k]`` is sample k's largest deviation from the equilibrium in that state block
    over its run, in units of the states' scales (NaN for a failed run).
    """

    case: Case
    t: np.ndarray
    distance: np.ndarray
    initial: np.ndarray
    reached: np.ndarray
    rate: np.ndarray
    status: list
    errors: list
    box: dict
    seed: int
    reach_tol: float
    rtol: float
    eig_rate: float
    certificate: Certificate | None
    y_eq: np.ndarray
    peaks: dict = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return int(self.reached.size)

    @property
    def fraction_reached(self) -> float:
        return float(np.mean(self.reached)) if self.reached.size else float("nan")

    @property
    def overshoot(self) -> np.ndarray:
        """Largest distance over the run divided by the initial distance, per sample."""
        with np.errstate(all="ignore"):
            return np.nanmax(self.distance, axis=1) / self.distance[:, 0]

    def metrics(self) -> dict:
        """The scalar summary (also the study metrics of the ``probe`` analysis)."""
        r = self.rate[np.isfinite(self.rate)]
        cert = self.certificate
        rate_cert = cert.bounds.get("rate") if cert is not None else None
        at_eq = (cert.bounds.get("at_equilibrium") or {}).get("rate") if cert is not None else None
        med = float(np.median(r)) if r.size else float("nan")
        return {
            "samples": self.samples, "reached": int(self.reached.sum()),
            "fraction_reached": self.fraction_reached,
            "failed": int(sum(s != "ok" for s in self.status)),
            "rate_min": float(r.min()) if r.size else float("nan"), "rate_median": med,
            "rate_max": float(r.max()) if r.size else float("nan"),
            "eig_rate": self.eig_rate,
            "rate_over_eig": med / self.eig_rate if self.eig_rate > 0 else float("nan"),
            "overshoot_max": float(np.nanmax(self.overshoot)),
            "distance_end_max": float(np.nanmax(self.distance[:, -1])),
            "t_end": float(self.t[-1]),
            "certificate_passed": None if cert is None else cert.passed,
            "assumption4": None if cert is None else cert.assumption4.get("verdict"),
            "certificate_rate": rate_cert, "certificate_rate_at_equilibrium": at_eq,
        }

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, float | np.floating):
                return float(v) if np.isfinite(v) else None
            return v.item() if isinstance(v, np.generic) else v

        return {"case": self.case.name, "scheme": self.case.variant, "box": self.box,
                "seed": self.seed, "reach_tol": self.reach_tol, "rtol": self.rtol,
                **{k: clean(v) for k, v in self.metrics().items()},
                "samples_table": [{k: clean(v) for k, v in row.items()}
                                  for row in self.to_frame().reset_index().to_dict("records")]}

    def to_frame(self):
        """One row per sample: status, initial, peak and final distance, reached, fitted rate,
        and each state block's peak deviation (``peak_<block>``, in units of its scale)."""
        import pandas as pd

        return pd.DataFrame({"sample": np.arange(self.samples), "status": self.status,
                             "distance_start": self.distance[:, 0],
                             "distance_peak": np.nanmax(self.distance, axis=1),
                             "distance_end": self.distance[:, -1], "reached": self.reached,
                             "rate": self.rate,
                             **{f"peak_{b}": v for b, v in self.peaks.items()},
                             "error": self.errors}).set_index("sample")

    def save(self, out: str | Path) -> list[Path]:
        """``probe.json``, ``samples.csv``, ``distance.csv`` and ``probe.png``."""
        import pandas as pd

        from .io import save, save_figures, to_json, write_frame, write_text

        dist = pd.DataFrame(self.distance.T, index=pd.Index(self.t, name="t"),
                            columns=[f"sample{k}" for k in range(self.samples)])
        return save(out, lambda d: [write_text(d / "probe.json", to_json(self.to_dict())),
                                    write_frame(self.to_frame(), d / "samples.csv"),
                                    write_frame(dist, d / "distance.csv"),
                                    *save_figures(self.plot(), d / "probe.png")])

    def plot(self):
        """Every sample's distance to the equilibrium against time, with the linearization's
        slowest rate drawn through the median tail."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7.0, 3.6), layout="constrained")
        t = np.maximum(self.t, self.t[self.t > 0][0] if np.any(self.t > 0) else 1e-6)
        for k in range(self.samples):
            ax.loglog(t, self.distance[k], lw=0.8, alpha=0.6,
                      color="tab:blue" if self.reached[k] else "tab:red")
        ax.axhline(self.reach_tol, color="k", ls=":", lw=0.8)
        m = self.metrics()
        if self.eig_rate > 0 and np.isfinite(m["rate_median"]):
            tt = np.geomspace(max(t[0], 0.05 / self.eig_rate), t[-1], 50)
            d_ref = np.nanmedian(self.distance[:, -1])
            ax.loglog(tt, d_ref * np.exp(self.eig_rate * (t[-1] - tt)), "k--", lw=0.9,
                      label=f"slowest mode exp(-{self.eig_rate:.3g} t)")
            ax.legend(fontsize=8, loc="lower left")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("scaled RMS distance to equilibrium")
        ax.grid(alpha=0.3, which="both")
        ax.set_title(f"Global-stability probe: {self.case.label}: {m['reached']}/{m['samples']} "
                     "reached", fontsize=10)
        return fig
