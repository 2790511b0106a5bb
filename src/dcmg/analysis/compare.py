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

import numpy as np
from pydantic import Field

from .. import metrics
from ..arguments import AnyOf, Callback, Items, Real, Text, checked
from ..case import Case, case_rule
from ..controllers import CONTROLLERS
from ..errors import InputError, InputTypeError, SolverError
from ..simulate import ATOL_RULE, RTOL_RANGE, T_END_MAX
from ..threads import dense_threads
from .protocol import Options, StudyAnalysis

#: what a comparison runs when no controllers are named
DEFAULT = ("nested", "predecessor", "droop", "secondary")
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
    from ..events import case_windows

    out = case.replace(controller=ctrl)
    try:
        case_windows(out)
    except ModelError as e:
        raise InputError(f"{case.source}: controllers = {spec!r}: {e}") from None
    return out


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
        Controller specs (module docstring); default all four controllers.
    t_end, rtol, atol
        As in :func:`dcmg.simulate`.
    progress : callable, optional
        ``progress(k, n)`` after each run.

    Returns
    -------
    Comparison
        A failed run (the integrator stopped) is kept with its error and partial trajectory.
    """
    from ..results import Comparison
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
