"""Constant-power loads beyond the paper: how much of the load can be constant power before the
closed loop loses small-signal stability, or its equilibrium, and what happens to containment and
sharing in the scenario (docs/model.md, Loads; docs/beyond.md).

The share ``s`` turns a fraction of every load into constant power at the same nominal demand:
``G -> (1 - s) G``, ``I_cte -> (1 - s) I_cte`` and ``P -> P + s (G V_n^2 + I_cte V_n)``, so at
``V = V_n`` every load still draws what it drew. ``s = 0`` is the case as given.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..arguments import Flag, Real, Reals, checked
from ..errors import InputError, NonUniqueEquilibrium, SolverError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model.case import Case, case_rule
from ..threads import dense_threads

#: the most shares a sweep takes (each costs an equilibrium, a continuation and an eigen-solve)
SHARES_MAX = 10_000


@checked(case=case_rule(), share=Real(0.0, 1.0))
def with_constant_power(case: Case, share: float) -> Case:
    """``case`` with the fraction ``share`` (in [0, 1]) of every load's nominal demand at ``V_n``
    turned into constant power.

    Examples
    --------
    >>> import dcmg
    >>> import numpy as np
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> half = dcmg.with_constant_power(case, 0.5)
    >>> net, new = case.network, half.network        # the same demand at V_n, half of it constant
    >>> bool(np.allclose(new.P_load, 0.5 * (net.G_load * net.V_n**2 + net.I_load * net.V_n)))
    True
    >>> bool(np.allclose(new.G_load, 0.5 * net.G_load) and np.allclose(new.I_load, 0.5 * net.I_load))
    True
    >>> eq = dcmg.equilibrium(half, loadability=False)
    >>> bool(np.isclose(eq.constant_power["demand_W"], new.P_load.sum()))
    True
    >>> rebuilt = half.with_overrides({"controller.tau_p": 20.0})    # the share is kept
    >>> bool(np.allclose(rebuilt.network.P_load, new.P_load))
    True
    """
    if not (isinstance(share, int | float | np.floating) and 0.0 <= float(share) <= 1.0):
        raise InputError(f"{case.source}: share = {share!r}: the constant-power share must be "
                         "in [0, 1]")
    return case.transformed(functools.partial(constant_power_share, share=float(share)))


def constant_power_share(case: Case, share: float) -> Case:
    """``case`` with the fraction ``share`` of every load's demand at ``V_n`` as constant power:
    the change :func:`with_constant_power` makes (and a rebuild repeats)."""
    net, s = case.network, float(share)
    extra = s * (net.G_load * net.V_n**2 + net.I_load * net.V_n)
    return case.replace(network=replace(net, G_load=(1 - s) * net.G_load,
                                        I_load=(1 - s) * net.I_load, P_load=net.P_load + extra))


def _point(case: Case, share: float, simulate: bool, loadability: bool = True) -> dict:
    """Equilibrium, loadability, rightmost mode and (optionally) the scenario at one share."""
    from .eigen import eig
    from .equilibrium import equilibrium

    c = with_constant_power(case, share)
    row = {"share": float(share), "equilibrium": True, "served": np.nan, "loadability": np.nan,
           "limit_end": "", "max_real": np.nan,
           "damping_min": np.nan, "stable": False, "u_in_band": np.nan, "bus_min_pu": np.nan,
           "spread_end_max": np.nan, "departs": np.nan, "note": ""}
    try:
        eq = equilibrium(c, loadability=loadability)
        er = eig(c)
    except (SolverError, NonUniqueEquilibrium) as e:
        row.update(equilibrium=False, note=str(e).split(":")[0])
        return row
    lam = er.eigenvalues[~er.conserved_modes]
    k = int(np.argmax(lam.real))
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = -lam.real / np.abs(lam)
    cp = eq.constant_power
    if cp is not None and not cp["served"]:
        below = ", ".join(r["load"] for r in cp["below_threshold"])
        row["note"] = f"demand not served as constant power: {below} below the threshold V_P"
    row.update(served=bool(cp["served"]) if cp is not None else np.nan,
               loadability=eq.loadability if eq.loadability is not None else np.inf,
               limit_end=(eq.loadability_end or "").split(":")[0],
               max_real=float(lam.real[k]), stable=bool(er.stable),
               damping_min=float(np.nanmin(zeta[np.abs(lam.imag) > 1e-9], initial=np.inf)))
    if simulate:
        from ..simulate import simulate as run

        try:
            tr = run(c)
        except SolverError as e:
            row["note"] = f"simulation failed: {str(e).split(';')[0]}"
            return row
        s = tr.summary()
        spreads = [w["sharing_spread_end"] for w in s["windows"] if w["control_on"]]
        row.update(u_in_band=bool(s["voltage_containment"]),
                   bus_min_pu=s["bus_voltages"]["min"] / c.network.V_n,
                   spread_end_max=float(np.nanmax(spreads)) if spreads else np.nan,
                   departs=_departs(c, eq, row["max_real"]))
    return row


def _departs(case: Case, eq, max_real: float) -> bool:
    """The eigenvalue verdict checked by simulation: a run started at the equilibrium (normal
    operation, controller on) and nudged by a 1 % step of the largest constant-power load for 1 s
    leaves the equilibrium for good (bus voltages more than 1 % of V_n away in the last quarter of
    the run). The run lasts 30 time constants of the rightmost mode (at least 20 s, at most
    2000 s)."""
    from ..model.events import Event, Scenario
    from ..simulate import simulate as run

    net = case.network
    k = int(np.argmax(net.P_load))
    T = float(np.clip(30.0 / abs(max_real) if max_real else 2000.0, 20.0, 2000.0))
    ev = (Event(1.0, "scale", "load", k, "P", 1.01, "nudge"),
          Event(2.0, "scale", "load", k, "P", 1.0 / 1.01, "nudge back"))
    c = case.replace(scenario=Scenario(t_end=T, events=ev, start="equilibrium"))
    try:
        tr = run(c)
    except SolverError:
        return True
    late = tr.t >= 0.75 * T
    dv = np.abs(tr.V_N[late] - eq.block("V_N")[None, :])[:, eq.op.bus_on]
    return bool(np.max(dv, initial=0.0) > 0.01 * net.V_n)


@checked(case=case_rule(), tol=Real(1e-9, 0.5),
         grid=Reals(0.0, 1.0, max_len=SHARES_MAX, none=True))
@dense_threads
def stability_limit(case: Case, tol: float = 1e-3, grid=None) -> dict:
    """The smallest constant-power share at which the closed loop loses small-signal stability or
    its equilibrium: the verdict on ``grid`` (default 0, 0.1, ..., 1), then bisection to ``tol`` in
    the first interval where it is lost (the verdict need not be monotone in the share: a loop can
    regain stability on another branch of equilibria, which ``regained`` reports).

    Returns ``{"share": s or None, "cause": "unstable" | "no equilibrium" | None,
    "max_real_below": ..., "regained": [shares on the grid past s with a stable equilibrium],
    "points": n}``; ``share`` None when the loop is stable with an equilibrium at every grid point.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> lim = dcmg.stability_limit(case, tol=0.1, grid=[0.0, 1.0])     # coarse, for speed
    >>> sorted(lim)
    ['cause', 'max_real_below', 'points', 'regained', 'share']
    >>> lim["cause"] == "unstable"                    # constant power destabilizes the loop
    True
    >>> dcmg.eig(dcmg.with_constant_power(case, lim["share"])).stable       # lost at that share
    False
    """
    grid = np.linspace(0.0, 1.0, 11) if grid is None else np.unique(np.asarray(grid, float))

    def state(s):
        r = _point(case, s, simulate=False, loadability=False)
        return ("ok" if r["stable"] else "unstable" if r["equilibrium"] else "no equilibrium"), r

    verdicts = [state(float(s)) for s in grid]
    n = len(verdicts)
    bad = [k for k, (st, _) in enumerate(verdicts) if st != "ok"]
    if not bad:
        return {"share": None, "cause": None, "max_real_below": verdicts[-1][1]["max_real"],
                "regained": [], "points": n}
    k = bad[0]
    regained = [float(grid[q]) for q in range(k + 1, len(grid)) if verdicts[q][0] == "ok"]
    if k == 0:
        return {"share": float(grid[0]), "cause": verdicts[0][0], "max_real_below": np.nan,
                "regained": regained, "points": n}
    lo, hi, r_lo, cause = float(grid[k - 1]), float(grid[k]), verdicts[k - 1][1], verdicts[k][0]
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        st, r = state(mid)
        n += 1
        if st == "ok":
            lo, r_lo = mid, r
        else:
            hi, cause = mid, st
    return {"share": hi, "cause": cause, "max_real_below": r_lo["max_real"],
            "regained": regained, "points": n}


@checked(case=case_rule(), shares=Reals(0.0, 1.0, max_len=SHARES_MAX, none=True),
         simulate=Flag(), limit=Flag())
@dense_threads
def cpl_sweep(case: Case, shares=None, simulate: bool = True, limit: bool = True):
    """The closed loop of ``case`` with a growing constant-power share of every load.

    At each share: the equilibrium (continued from the loads' equivalent conductance), whether it
    serves the demand as constant power (``served``: every constant-power load's bus at or above
    its threshold ``V_P``), the loadability limit (the factor on the constant power where the
    constant-power branch ends; ``limit_end`` what ends it), the rightmost non-conserved
    eigenvalue and the smallest damping ratio, and with ``simulate`` the scenario's DG-voltage
    containment, lowest bus voltage and worst window-end sharing spread, and the eigenvalue
    verdict checked by simulation (``departs``: a nudged run started at the equilibrium leaves
    it).
    With ``limit`` also the share where small-signal stability (or the equilibrium) is lost
    (:func:`stability_limit`).

    Returns
    -------
    ConstantPowerSweep

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> cps = dcmg.cpl_sweep(case, shares=[0.0, 0.25], limit=False)   # limit=True: the share found
    >>> df = cps.to_frame()                          # one row per share
    >>> df.index.tolist(), float(df.loc[0.0, "loadability"])     # no constant power: no end
    ([0.0, 0.25], inf)
    >>> bool(df["u_in_band"].all())                  # the nested controller's containment
    True
    >>> cps.limit is None
    True
    """

    shares = np.linspace(0.0, 1.0, 11) if shares is None else np.asarray(shares, float).ravel()
    if shares.size == 0 or not np.all(np.isfinite(shares)) or np.any((shares < 0) | (shares > 1)):
        raise InputError(f"{case.source}: shares = {shares!r:.60}: need values in [0, 1]")
    rows = [_point(case, float(s), simulate) for s in np.unique(shares)]
    lim = stability_limit(case) if limit else None
    return ConstantPowerSweep(case=case, rows=rows, limit=lim)


@dataclass(eq=False)
class ConstantPowerSweep:
    """Result of :func:`dcmg.cpl_sweep`: one row per constant-power share (equilibrium,
    loadability limit, rightmost mode, damping, and the scenario's containment and sharing) and
    the share where stability or the equilibrium is lost (``limit``, or None).

    Examples
    --------
    >>> import dcmg
    >>> cps = dcmg.cpl_sweep(dcmg.load_case("paper4", scheme="4"), shares=[0.5], simulate=False,
    ...                      limit=False)
    >>> cps.to_frame().columns.tolist()[:4]
    ['equilibrium', 'served', 'loadability', 'limit_end']
    >>> sorted(p.name for p in cps.save("out/cpl"))
    ['cpl_sweep.csv', 'cpl_sweep.json', 'cpl_sweep.pdf', 'cpl_sweep.png', 'manifest.json']
    """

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
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        return [write_frame(self.to_frame(), out / "cpl_sweep.csv"),
                write_text(out / "cpl_sweep.json", to_json(self.to_dict())),
                *save_figures(self.plot(), out / "cpl_sweep.png", out / "cpl_sweep.pdf")]

    def plot(self):
        """Rightmost eigenvalue, loadability limit and (when simulated) the lowest bus voltage
        against the constant-power share."""
        from ..plotting import plot_cpl_sweep

        return plot_cpl_sweep(self)
