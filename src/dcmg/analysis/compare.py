"""Controllers side by side: the same grid and scenario simulated under each controller.

A controller *spec* is a controller name (every DG runs it), ``case`` (the case's own assignment,
possibly mixed) or one name per DG joined by ``/`` (``nested/droop/nested/droop``). The case is
varied as a function of the case (its controller settings, :meth:`Controller.replace`), never
rebuilt from its file: every DG keeps the parameters the case gave it.

The metrics (docs/controllers.md, Comparing controllers) are computed per event window on the
output samples of each run: DG output (``u``) and bus-voltage containment in the band, the sharing
spread ``max - min`` of ``I_G / I_rated`` at the window's end, the settling time after the event,
the current peak and overshoot, and the average-voltage error at the window's end: the mean of
the connected DGs' bus voltages minus the band centre ``V*``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import Field

from .. import metrics
from ..arguments import AnyOf, Callback, Items, Real, Text, checked
from ..controllers import CONTROLLERS
from ..controllers.registry import SHIPPED
from ..errors import InputError, InputTypeError, SolverError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model.case import Case, case_rule
from ..simulate import ATOL_RULE, RTOL_RANGE, T_END_MAX
from ..threads import dense_threads
from .protocol import Options, StudyAnalysis

#: what a comparison runs when no controllers are named: every shipped controller, in the
#: registry's order (a shipped controller added to the registry is compared by default)
DEFAULT = tuple(ct.name for ct in SHIPPED)
#: settling bands: p.u. of the ratings for the currents, a fraction of D for the DG voltages
SETTLE_I_PU = 0.02
SETTLE_U_D = 0.02


def fleet(case: Case, spec: str) -> Case:
    """``case`` with the controllers of ``spec`` (see the module docstring)."""
    if not isinstance(spec, str):
        raise InputTypeError(f"compare: controller {spec!r:.60}: must be a name, 'case' or one "
                             "name per DG joined by '/'")
    n = case.network.n_dg
    if spec == "case":
        return case
    names = spec.split("/") if "/" in spec else [spec] * n
    if len(names) != n:
        raise InputError(f"{case.source}: controllers = {spec!r}: a per-DG assignment needs {n} "
                         f"names joined by '/', got {len(names)}")
    bad = [x for x in names if x not in CONTROLLERS]
    if bad:
        raise InputError(f"{case.source}: controllers = {spec!r}: unknown controller {bad[0]!r} "
                         f"(known: {', '.join(CONTROLLERS)}, or 'case')")
    ctrl = case.controller.replace(types=tuple(names))
    if any(CONTROLLERS[x].communicates for x in names) and case.network.n_link == 0:
        raise InputError(f"{case.source}: controllers = {spec!r}: the case has no communication "
                         "links for the controllers that communicate")
    from ..errors import ModelError
    from ..model.events import case_windows

    out = case.replace(controller=ctrl)
    try:
        case_windows(out)
    except ModelError as e:
        raise InputError(f"{case.source}: controllers = {spec!r}: {e}") from None
    return out


def rule_problem(case: Case) -> str | None:
    """The first rule between parameters that the controllers of ``case`` break (their
    :meth:`~dcmg.ControllerType.check`, as a case file is checked); None when every rule holds.
    A fleet made by :func:`fleet` may break one the case's own controllers did not (the secondary
    control's common ``V_ref`` on a case with per-DG references)."""
    c = case.controller
    for t, idx in c.groups.items():
        why = CONTROLLERS[t].check(c.values, idx, c.band, list(case.network.dgs))
        if why is not None:
            return why
    return None


def window_metrics(traj) -> list[dict]:
    """Per event window of one run: the comparison's metrics (see the module docstring)."""
    c, net = traj.case.controller, traj.case.network
    lay = traj.layout
    gb = net.dg_bus
    Ipu = traj.I_G / net.I_rated
    Vdg = traj.V_N[:, gb]
    avg = metrics.average_voltage(Vdg, traj.dg_on)
    dt = np.diff(traj.t, append=traj.t[-1]) if traj.t.size else np.zeros(0)
    rows = []
    for k, (w, ye) in enumerate(zip(traj.windows, traj.window_end_states, strict=True)):
        sel = np.flatnonzero(traj.window_index == k)
        if not sel.size:
            continue
        on = w.op.dg_on
        t = traj.t[sel]
        u = traj.u[sel][:, on]
        V = traj.V_N[sel][:, w.op.bus_on]
        out_u = ((u < c.V_min) | (u > c.V_max)).any(axis=1)
        out_V = ((V < c.V_min) | (V > c.V_max)).any(axis=1) if V.size else np.zeros(t.size, bool)
        Ie = ye[lay.I_G] / net.I_rated
        Ve = ye[lay.V_N][gb]
        avg_end = float(np.mean(Ve[on])) if on.any() else float("nan")
        s_i = metrics.settling_time(t, Ipu[sel], on, SETTLE_I_PU)
        s_u = metrics.settling_time(t, traj.u[sel], on, SETTLE_U_D * c.D)
        settle = float("nan") if np.isnan(s_i) or np.isnan(s_u) else max(s_i, s_u)
        rows.append({
            "window": k, "start": w.start, "end": w.end,
            "events": "; ".join(e.describe() for e in w.events) or "start of the run",
            "control_on": bool(w.op.control_on),
            "u_min": float(u.min()) if u.size else float("nan"),
            "u_max": float(u.max()) if u.size else float("nan"),
            "u_outside_s": float(np.sum(dt[sel] * out_u)),
            "bus_min": float(V.min()) if V.size else float("nan"),
            "bus_max": float(V.max()) if V.size else float("nan"),
            "bus_outside_s": float(np.sum(dt[sel] * out_V)),
            "sharing_spread_end": metrics.sharing_spread(ye[lay.I_G], net.I_rated, on),
            "settling_s": settle,
            "current_peak_pu": float(np.max(np.abs(Ipu[sel][:, on]))) if on.any() else float("nan"),
            "current_overshoot_pu": (float(np.max(np.abs(Ipu[sel][:, on] - Ie[on])))
                                     if on.any() else float("nan")),
            "avg_voltage_end": avg_end,
            "avg_voltage_error_end": avg_end - c.V_star,
            "avg_voltage_error_max": float(np.nanmax(np.abs(avg[sel] - c.V_star))),
        })
    return rows


@checked(case=case_rule(),
         controllers=AnyOf(Text(), Items(Text(), min_len=1, max_len=100)),
         t_end=Real(0.0, T_END_MAX, lo_open=True, none=True, unit="s"),
         rtol=Real(*RTOL_RANGE),
         atol=ATOL_RULE,
         progress=Callback())
@dense_threads
def compare(case: Case, controllers: Sequence[str] = DEFAULT, t_end: float | None = None,
            rtol: float = 1e-6, atol: float = 1e-6,
            progress: Callable[[int, int], None] | None = None):
    """Simulate ``case`` under each controller spec and measure every run alike.

    Parameters
    ----------
    case : Case
    controllers : sequence of str
        Controller specs (module docstring); default every shipped controller.
    t_end, rtol, atol
        As in :func:`dcmg.simulate`.
    progress : callable, optional
        ``progress(k, n)`` after each run.

    Returns
    -------
    Comparison
        A failed run (the integrator stopped) is kept with its error and partial trajectory; a
        controller whose parameter rules the case breaks (:func:`rule_problem`) is not run and
        kept with that error.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> cmp = dcmg.compare(case, ["nested", "secondary", "nested/nested/droop/droop"], t_end=60.0)
    >>> df = cmp.to_frame()                          # one row per controller spec
    >>> df.index.tolist()
    ['nested', 'secondary', 'nested/nested/droop/droop']
    >>> bool(df.loc["nested", "u_contained"])        # the nested controller's band containment
    True
    >>> df["certificate"].tolist()                   # the paper's certificate: nested only
    ['applies', 'not applicable', 'not applicable']
    >>> cmp.runs["nested/nested/droop/droop"].case.controller.types
    ('nested', 'nested', 'droop', 'droop')
    """
    from ..simulate import simulate

    if isinstance(controllers, str):
        controllers = [x.strip() for x in controllers.split(",") if x.strip()]
    controllers = list(controllers)
    if not controllers:
        raise InputError(f"{case.source}: controllers: name at least one controller")
    if len(set(controllers)) != len(controllers):
        raise InputError(f"{case.source}: controllers = {','.join(controllers)}: each controller "
                         "once")
    cases = {spec: fleet(case, spec) for spec in controllers}
    runs, errors, walls = {}, {}, {}
    for k, (spec, ck) in enumerate(cases.items()):
        t0 = time.perf_counter()
        why = rule_problem(ck)
        if why is not None:                     # not run: the case breaks this controller's rule
            errors[spec] = f"not run: {why}"
            walls[spec] = 0.0
            if progress is not None:
                progress(k + 1, len(cases))
            continue
        try:
            runs[spec] = simulate(ck, t_end=t_end, rtol=rtol, atol=atol)
        except SolverError as e:
            errors[spec] = str(e)
            if getattr(e, "partial", None) is not None:
                runs[spec] = e.partial
        walls[spec] = time.perf_counter() - t0
        if progress is not None:
            progress(k + 1, len(cases))
    return Comparison(case=case, specs=controllers, runs=runs, errors=errors, wall_s=walls)


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class CompareOptions(Options):
    # a study's default stays these three when a controller is shipped: a study file's metric
    # columns, and the --resume of its store, must not change under it
    controllers: list[str] = Field(["nested", "droop", "secondary"], min_length=1)
    t_end: float | None = Field(None, gt=0)
    rtol: float = 1e-6
    atol: float = 1e-6


#: per controller of a comparison in a study (metric ``<controller>.<column>``)
COLUMNS: dict[str, tuple[str, str]] = {
    "completed": ("bool", "the run completed"),
    "u_min": ("float", "lowest DG output voltage [V]"),
    "u_max": ("float", "highest DG output voltage [V]"),
    "u_contained": ("bool", "DG voltages within the band"),
    "bus_min": ("float", "lowest bus voltage [V]"),
    "bus_max": ("float", "highest bus voltage [V]"),
    "bus_contained": ("bool", "bus voltages within the band"),
    "sharing_spread_max": ("float", "largest settled sharing spread [p.u.]"),
    "settling_max_s": ("float", "longest settling time [s]"),
    "current_peak_pu": ("float", "largest DG current [p.u.]"),
    "avg_voltage_error_max": ("float", "largest average-voltage error [V]"),
    "steps": ("int", "integrator steps"),
}


def study_point(case: Case, o: CompareOptions) -> dict:
    """One study point: :data:`COLUMNS` of each compared controller."""
    df = compare(case, o.controllers, t_end=o.t_end, rtol=o.rtol, atol=o.atol).to_frame()
    return {f"{c}.{k}": df.loc[c][k] for c in o.controllers for k in COLUMNS}


def study_check(o: CompareOptions, case: Case) -> None:
    if len(set(o.controllers)) != len(o.controllers):
        raise InputError(f"controllers = {o.controllers}: each controller once")
    for spec in o.controllers:
        fleet(case, spec)


STUDY = StudyAnalysis("compare", 4, compare, "dcmg.compare", CompareOptions, COLUMNS,
                      study_point, study_check, fixed=("controllers",), per_controller=True)


@dataclass(eq=False)
class Comparison:
    """Result of :func:`dcmg.compare`: one run per controller spec, measured alike.

    ``runs`` maps each spec to its :class:`Trajectory` (partial when the run failed, see
    ``errors``); ``wall_s`` the wall time of each run (compilation excluded after the first).

    Examples
    --------
    >>> import dcmg
    >>> cmp = dcmg.compare(dcmg.load_case("paper4", scheme="4"), ["nested", "droop"], t_end=60.0)
    >>> cmp.specs, cmp.errors                        # every run completed
    (['nested', 'droop'], {})
    >>> len(cmp.windows_frame()) == 2 * len(cmp.runs["nested"].windows)   # per run and window
    True
    >>> sorted(p.name for p in cmp.save("out/compare", figures=False))
    ['comparison.csv', 'comparison.json', 'comparison_windows.csv', 'manifest.json']
    >>> fig = cmp.plot("dg_voltages")                # u of every DG under each controller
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

        from .certificate import not_applicable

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

    def save(self, out: str | Path, figures: bool = True, interactive: bool = False) -> list[Path]:
        """``comparison.csv`` (per controller), ``comparison_windows.csv``, ``comparison.json``,
        one figure per quantity (``compare_<quantity>.png``) and (``interactive``)
        ``comparison.html``, every quantity interactive on one page."""
        return save(out, lambda d: self.write(d, figures=figures, interactive=interactive))

    def write(self, out: Path, figures: bool = True, interactive: bool = False) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        paths = [write_frame(self.to_frame(), out / "comparison.csv"),
                 write_frame(self.windows_frame().set_index(["controller", "window"]),
                             out / "comparison_windows.csv"),
                 write_text(out / "comparison.json", to_json(self.to_dict()))]
        if figures:
            from ..plotting import COMPARE_QUANTITIES

            for q in COMPARE_QUANTITIES:
                paths += save_figures(self.plot(q), out / f"compare_{q}.png")
        if interactive:
            from ..plotting import COMPARE_QUANTITIES, write_page

            paths.append(write_page(out / "comparison.html",
                                    [self.plot(q, interactive=True) for q in COMPARE_QUANTITIES],
                                    f"dcmg compare: {self.case.label}",
                                    "Each series is decimated to the first, last, lowest and "
                                    "highest sample per time bin: every peak is kept."))
        return paths

    def plot(self, quantity: str = "dg_voltages", interactive: bool = False):
        """One figure of ``quantity`` (:data:`dcmg.plotting.COMPARE_QUANTITIES`) with every
        controller: a panel per controller, or overlaid for the grid-wide signals; a plotly
        figure with ``interactive``."""
        if interactive:
            from ..plotting import comparison_figure

            return comparison_figure(self, quantity)
        from ..plotting import plot_comparison

        return plot_comparison(self, quantity)
