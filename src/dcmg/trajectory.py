"""A simulated run, :class:`Trajectory`, and the time-series quantities its tables may hold.

:func:`dcmg.simulate` builds it; it offers ``.summary()``, ``.to_frame()``, ``.save()`` and
``.plot()`` (drawing in :mod:`dcmg.plotting`, atomic writing in :mod:`dcmg.io`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from . import metrics
from .components import converter
from .controllers import integration_error
from .errors import InputError
from .io import save, save_figures, to_json, write_frame, write_text
from .model import Layout, Model
from .model.case import Case
from .model.events import Window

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
    "converters": converter.STATES,
    "links": ("rx",),
}


def output_quantities(case, select=None) -> list[str]:
    """The time-series quantities of ``case``'s runs that ``select`` names, in the table's
    order: ``None`` or ``"all"`` for every one, else names of quantities or of
    :data:`OUTPUT_GROUPS` (a comma-separated string or a list). A group the grid lacks
    (``converters`` without averaged converters) is empty; an unknown name, or a quantity the
    grid lacks, is a one-line InputError."""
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

    Examples
    --------
    >>> import dcmg
    >>> traj = dcmg.simulate(dcmg.load_case("paper4", scheme="4"), t_end=20.0)
    >>> traj.y.shape[1] == len(traj.names), traj.names[:2]
    (True, ['I_G[DG1]', 'I_G[DG2]'])
    >>> traj.block("lambda").shape == traj.u.shape          # one column per DG
    True
    >>> df = traj.to_frame(select="u")                      # pandas, indexed by time [s]
    >>> df.index.name, list(df.columns)
    ('t', ['window', 'u[DG1]', 'u[DG2]', 'u[DG3]', 'u[DG4]'])
    >>> paths = traj.save("out/run", figures=False, select="dg", every=10)
    >>> sorted(p.name for p in paths)
    ['manifest.json', 'summary.json', 'timeseries.csv']
    >>> fig = traj.plot("dg_voltages")                      # a matplotlib figure
    >>> ifig = traj.plot(interactive=True)                  # a plotly figure, every panel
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
            out[:, cv] = converter.output_voltage({b: self.block(b) for b in converter.STATES})
        return out

    def _converter_summary(self) -> dict | None:
        """Containment of the averaged converters' output voltages and their duty-cycle range."""
        net, c = self.case.network, self.case.controller
        cv = net.converter.idx
        if not cv.size:
            return None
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
            "lambda_star": c.reported_lambda_star,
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
             every: int | None = None, dt: float | None = None,
             interactive: bool = False) -> list[Path]:
        """Write ``timeseries.<csv|parquet>``, ``summary.json``, (optionally) the PNG panels and
        (``interactive``) ``trajectory.html``, the panels as one interactive page.
        ``select``, ``every`` and ``dt`` choose the table's columns and times
        (:meth:`to_frame`); ``summary.json`` and the figures always come from every output time
        and state."""
        self.output_quantities(select)          # bad arguments fail before anything is written
        self.output_rows(every, dt)
        return save(out, lambda d: self.write(d, fmt=fmt, figures=figures, select=select,
                                              every=every, dt=dt, interactive=interactive))

    def write(self, out: Path, fmt: str = "csv", figures: bool = True, select=None,
              every: int | None = None, dt: float | None = None,
              interactive: bool = False) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out`` (not as one atomic unit:
        :meth:`save` wraps this)."""
        frame = self.to_frame(select=select, every=every, dt=dt)
        if fmt == "csv":  # times at full precision (the data columns keep 10 digits)
            frame.index = [repr(float(t)) for t in frame.index]
            frame.index.name = "t"
        paths = [write_frame(frame, out / f"timeseries.{fmt}", fmt),
                 write_text(out / "summary.json", to_json(self.summary()))]
        if figures:
            from .plotting import PANELS

            for key in PANELS:
                paths += save_figures(self.plot(which=key), out / f"{key}.png")
        if interactive:
            from .plotting import write_page

            paths.append(write_page(out / "trajectory.html", [self.plot(interactive=True)],
                                    f"dcmg simulate: {self.case.label}",
                                    _interactive_note(self.t.size)))
        return paths

    def plot(self, which: str | list = "all", interactive: bool = False):
        """Matplotlib figure of the paper's panels: DG voltages, DG currents, integration errors
        (``which``: one panel of :data:`dcmg.plotting.PANELS`). With ``interactive``, a plotly
        figure of every panel the case has (or of ``which``: a panel or a list of them) on one
        time axis, each series decimated to the extremes of :data:`dcmg.plotting.BINS` time
        bins."""
        if interactive:
            from .plotting import trajectory_figure

            return trajectory_figure(self, panels=None if which == "all" else
                                     [which] if isinstance(which, str) else list(which))
        from .plotting import plot_trajectory

        return plot_trajectory(self, which=which)



def _interactive_note(n: int) -> str:
    from .plotting import BINS

    return (f"{n} output times; each series is drawn from the first, last, lowest and highest "
            f"sample of each of {BINS} equal time bins (every sample when there are at most "
            f"{4 * BINS}), so every peak is kept. Drag to zoom, double-click to reset; a legend "
            "entry toggles a unit in every panel.")
