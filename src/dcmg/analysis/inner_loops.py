"""Converters with inner loops beyond the paper: does the time-scale separation of Assumption 2
survive an averaged buck converter whose voltage loop has a finite bandwidth, and what happens to
containment and sharing in the scenario (docs/model.md, Converters; docs/beyond.md).

The fast subsystem of the paper (everything but lambda and zeta) gains the converters' states. Its
slowest time constant at the equilibrium, ``epsilon``, is set beside the zero-order model's: the
*separation limit* is the voltage-loop bandwidth below which the inner loops slow the fast
subsystem by more than :data:`SLOWDOWN` (10 %), i.e. below which they, not the grid and the inner
integrator, set the time scale that ``tau_p`` and ``tau_d`` must exceed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..arguments import Flag, Reals, checked
from ..components.converter import PARAMS as CONVERTER_PARAMS
from ..components.converter import problems as converter_problems
from ..errors import InputError, NonUniqueEquilibrium, SolverError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model import Model
from ..model.case import Case, case_rule
from ..model.events import normal_operation
from ..threads import dense_threads

#: relative growth of epsilon that counts as the inner loops setting the fast time scale
SLOWDOWN = 1.1


@checked(case=case_rule())
def with_converter(case: Case, **params) -> Case:
    """``case`` with every DG on the averaged converter model; ``params`` set converter parameters
    for every DG (``f_v=30.0``; names of :data:`dcmg.components.converter.PARAMS`), checked against their
    bounds and the loops' rules. The rest of the case (a constant-power share, for example) is
    kept.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> inner = dcmg.with_converter(case, f_v=30.0)      # a 30 Hz voltage loop on every DG
    >>> inner.network.converter.averaged.tolist(), inner.network.converter.f_v.tolist()
    ([True, True, True, True], [30.0, 30.0, 30.0, 30.0])
    >>> len(dcmg.eig(inner).names) - len(dcmg.eig(case).names)    # i_L, v_C, x_v, x_c per DG
    16
    >>> a, b = dcmg.equilibrium(case), dcmg.equilibrium(inner)     # the zero-order steady state
    >>> bool(abs(a.u - b.u).max() < 1e-9)
    True
    >>> try:
    ...     dcmg.with_converter(case, f_x=3.0)
    ... except dcmg.InputError as e:
    ...     print("f_v" in str(e))                       # the message lists the known names
    True
    """
    kw = {}
    for name, v in params.items():
        p = CONVERTER_PARAMS.get(name)
        if p is None:
            raise InputError(f"{case.source}: converter parameter {name!r}: unknown (known: "
                             f"{', '.join(CONVERTER_PARAMS)})")
        if not (isinstance(v, int | float | np.floating) and p.check(float(v))):
            raise InputError(f"{case.source}: converter.{name} = {v!r}: must be in "
                             f"{p.bounds_text} {p.unit}".rstrip())
        kw[name] = float(v)
    return case.transformed(functools.partial(averaged_converters, params=kw))


def averaged_converters(case: Case, params: dict) -> Case:
    """``case`` with every DG on the averaged converter model and ``params`` (validated names and
    values) for every DG: the change :func:`with_converter` makes (and a rebuild repeats)."""
    net = case.network
    kw = {k: np.full(net.n_dg, v) for k, v in params.items()}
    conv = net.converter.replace(averaged=np.ones(net.n_dg, bool), **kw)
    why = converter_problems(conv, net.dgs, net.V_n)
    if why:
        raise InputError(f"{case.source}: {why}")
    return case.replace(network=replace(net, converter=conv))


def fast_time_constant(model: Model, y: np.ndarray) -> float:
    """Slowest time constant [s] of the fast subsystem (every state but lambda and zeta, held
    states removed; with the converters' states) linearized at ``y``; inf when it is not
    exponentially stable there."""
    from .theorem2 import fast_mask

    fast = fast_mask(model)
    J = model.jac(0.0, y).toarray()[np.ix_(fast, fast)]
    re = np.linalg.eigvals(J).real
    return float(np.inf if np.max(re) >= 0 else 1.0 / np.min(-re))


def _point(case: Case, f_v: float | None) -> dict:
    """Equilibrium, rightmost mode and epsilon with the averaged converter at voltage-loop
    bandwidth ``f_v`` (None: the zero-order model)."""
    from .eigen import eig
    from .equilibrium import equilibrium

    c = case if f_v is None else with_converter(case, f_v=float(f_v))
    row = {"f_v": np.nan if f_v is None else float(f_v), "equilibrium": True, "max_real": np.nan,
           "stable": False, "epsilon_s": np.nan, "ratio": np.nan, "note": ""}
    try:
        eq = equilibrium(c, loadability=False)
        er = eig(c)
    except (SolverError, NonUniqueEquilibrium) as e:
        row.update(equilibrium=False, note=str(e).split(":")[0])
        return row
    lam = er.eigenvalues[~er.conserved_modes]
    m = Model(c.network, c.controller, normal_operation(c))
    eps = fast_time_constant(m, eq.y)
    ctl, on = c.controller, normal_operation(c).dg_on
    slow = float(min(np.min(ctl.tau_p[on]), np.min(ctl.tau_d[on])))
    row.update(max_real=float(np.max(lam.real)), stable=bool(er.stable), epsilon_s=eps,
               ratio=slow / eps)
    return row


def _scenario(case: Case) -> dict:
    """The scenario's containment (set-point and converter output), duty cycles and sharing."""
    from ..simulate import simulate

    tr = simulate(case)
    s = tr.summary()
    cs = s["converters"] or {}
    c = case.controller
    vo = tr.output_voltage[tr.dg_on]
    spreads = [w["sharing_spread_end"] for w in s["windows"] if w["control_on"]]
    return {"u_in_band": bool(s["voltage_containment"]),
            "output_in_band": bool(vo.min() >= c.V_min and vo.max() <= c.V_max),
            "output_min": float(vo.min()), "output_max": float(vo.max()),
            "duty_min": cs.get("duty_min", np.nan), "duty_max": cs.get("duty_max", np.nan),
            "bus_min": s["bus_voltages"]["min"], "bus_max": s["bus_voltages"]["max"],
            "spread_end_max": float(np.nanmax(spreads)) if spreads else np.nan,
            "steps": s["stats"]["steps"], "wall_s": s["stats"]["wall_s"]}


def separation_limit(case: Case, grid: np.ndarray, rows: list[dict], eps0: float,
                     rtol: float = 0.02) -> float | None:
    """The voltage-loop bandwidth [Hz] below which epsilon exceeds :data:`SLOWDOWN` times the
    zero-order ``eps0``: the highest grid point past the threshold, then bisection (in log f_v) to
    a relative ``rtol`` with the next grid point; None when no grid point is past it, and the
    highest grid value, only a lower bound of the limit, when that point is past it too."""
    slow = np.array([r["epsilon_s"] > SLOWDOWN * eps0 for r in rows])
    if not slow.any():
        return None
    k = int(np.flatnonzero(slow).max())
    if k == len(grid) - 1:
        return float(grid[-1])
    lo, hi = float(grid[k]), float(grid[k + 1])
    while hi / lo > 1 + rtol:
        mid = float(np.sqrt(lo * hi))
        if _point(case, mid)["epsilon_s"] > SLOWDOWN * eps0:
            lo = mid
        else:
            hi = mid
    return float(np.sqrt(lo * hi))


@checked(case=case_rule(), f_v=Reals(0.0, 1e5, lo_open=True, max_len=10_000, none=True,
                                           unit="Hz"), simulate=Flag())
@dense_threads
def converter_sweep(case: Case, f_v=None, simulate: bool = True):
    """``case`` with every DG's converter averaged, over a range of voltage-loop bandwidths.

    At each bandwidth ``f_v`` [Hz] (the case's other converter parameters, default 16 values from
    0.01 to 300 Hz): the equilibrium (the same as the zero-order one), the rightmost non-conserved
    eigenvalue and the fast subsystem's slowest time constant epsilon at the equilibrium with the
    ratio ``min(tau_p, tau_d) / epsilon``; the zero-order model's for reference; the separation
    limit (:func:`separation_limit`). With ``simulate``, the scenario with the zero-order and with
    the averaged converter (the case's bandwidths): containment of the set-points ``u`` and of the
    converter outputs, duty-cycle range, bus-voltage range and the worst window-end sharing spread.

    Returns
    -------
    ConverterSweep

    Examples
    --------
    >>> import dcmg
    >>> cvs = dcmg.converter_sweep(dcmg.load_case("paper4", scheme="4"), f_v=[10.0, 100.0])
    >>> df = cvs.to_frame()                          # one row per bandwidth [Hz]
    >>> df.index.tolist(), "epsilon_s" in df and "slowdown" in df
    ([10.0, 100.0], True)
    >>> scen = cvs.scenario_frame()                  # the scenario with either converter model
    >>> scen.index.tolist(), bool(scen["u_in_band"].all())   # the set-points stay in the band
    (['zero-order', 'averaged'], True)
    """

    grid = np.geomspace(0.01, 300.0, 16) if f_v is None else np.asarray(f_v, float).ravel()
    if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
        raise InputError(f"{case.source}: f_v = {f_v!r:.60}: need bandwidths > 0 Hz")
    grid = np.unique(grid)
    zero = case.replace(network=case.network.zero_order())
    ref = _point(zero, None)
    rows = [_point(case, float(f)) for f in grid]
    eps0 = ref["epsilon_s"]
    for r in rows:
        r["slowdown"] = r["epsilon_s"] / eps0 if np.isfinite(eps0) and eps0 > 0 else np.nan
    limit = separation_limit(case, grid, rows, eps0) if np.isfinite(eps0) else None
    scen = None
    if simulate:
        scen = {"zero-order": _scenario(zero), "averaged": _scenario(with_converter(case))}
    return ConverterSweep(case=case, rows=rows, zero_order=ref, separation_limit_hz=limit,
                          scenario=scen)


@dataclass(eq=False)
class ConverterSweep:
    """Result of :func:`dcmg.converter_sweep`: one row per voltage-loop bandwidth ``f_v``
    (rightmost mode, the fast subsystem's slowest time constant ``epsilon_s`` at the equilibrium,
    ``ratio = min(tau_p, tau_d) / epsilon``, ``slowdown`` against the zero-order model), the
    zero-order reference row, the separation limit [Hz] (or None) and the scenario with each
    converter model (or None).

    Examples
    --------
    >>> import dcmg
    >>> import numpy as np
    >>> cvs = dcmg.converter_sweep(dcmg.load_case("paper4", scheme="4"), f_v=[1.0, 100.0],
    ...                            simulate=False)
    >>> cvs.scenario is None, len(cvs.to_frame())
    (True, 2)
    >>> bool(np.isnan(cvs.zero_order["f_v"]))          # the reference row: no voltage loop
    True
    >>> sorted(p.name for p in cvs.save("out/cvs"))
    ['converter_sweep.csv', 'converter_sweep.json', 'converter_sweep.pdf', 'converter_sweep.png',
     'manifest.json']
    """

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
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        paths = [write_frame(self.to_frame(), out / "converter_sweep.csv"),
                 write_text(out / "converter_sweep.json", to_json(self.to_dict()))]
        if self.scenario:
            paths.append(write_frame(self.scenario_frame(), out / "converter_scenario.csv"))
        return paths + save_figures(self.plot(), out / "converter_sweep.png",
                                    out / "converter_sweep.pdf")

    def plot(self):
        """epsilon (with the zero-order value and the separation limit) and the rightmost
        eigenvalue against the voltage-loop bandwidth."""
        from ..plotting import plot_converter_sweep

        return plot_converter_sweep(self)
