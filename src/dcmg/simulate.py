"""Time-domain simulation through the scenario's event windows.

The run starts from the steady state of the network under ``u = V*`` with the controller states at
zero (docs/model.md, Events and the start of a run). Between events the model is autonomous and
integrated by :mod:`dcmg.model.integrate`; at an
event the integrator restarts cleanly from the state left by the previous window, after the event's
state changes (currents of DGs and lines that are out are forced to zero).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .arguments import AnyOf, Callback, Choice, Integer, Real, Reals, Table, checked
from .components import converter
from .components.links import PACKETS_MAX, init_copies, packet_count, refresh_copies, schedule, sources
from .controllers import CONTROLLERS
from .errors import InputError, SolverError
from .model import Model
from .model.case import Case, case_rule
from .model.events import Scenario, case_windows, normal_operation
from .model.integrate import (
    METHOD_NAMES,
    STAT_NAMES,
    STATUS,
    History,
    Options,
    atol_keys,
    atol_vector,
    system_of,
    warmup,
)
from .numerics.plan import plan
from .numerics.window import integrate_window
from .steady import equilibrium_of, network_steady_state, with_lambda_star
from .threads import dense_threads
from .trajectory import Trajectory

#: accepted integrator tolerances (relative; absolute in SI units of each state)
RTOL_RANGE = (1e-12, 1e-2)
ATOL_RANGE = (1e-15, 1.0)


def default_times(scenario: Scenario, n: int = 8001, per_event: int = 60) -> np.ndarray:
    """Output grid: ``n`` uniform points on ``[0, t_end]`` plus ``per_event`` log-spaced points in
    the 2 s after each event (1e-4 s onwards), so that fast transients are visible."""
    t_end = scenario.t_end
    ts = [np.linspace(0.0, t_end, n)]
    for t_ev in sorted({e.t for e in scenario.events}):
        ts.append(t_ev + np.logspace(-4, np.log10(2.0), per_event))
    t = np.unique(np.concatenate(ts))
    return t[t <= t_end]


def consensus_start(case: Case) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``scenario.lambda0 = "equilibrium"``: per controller state declared with
    ``equilibrium_start`` (the nested family's lambda and zeta), the DGs whose controller has it
    and its values at the normal-operation equilibrium."""
    m = Model(case.network, case.controller, normal_operation(case))
    y = equilibrium_of(m)["y"]
    types = case.controller.types
    out = {}
    for ct in {CONTROLLERS[t].name: CONTROLLERS[t] for t in types}.values():
        for s in ct.states:
            if s.equilibrium_start and s.name not in out:
                dgs = np.array([any(x.name == s.name and x.equilibrium_start
                                    for x in CONTROLLERS[t].states) for t in types])
                out[s.name] = (dgs, m.layout.state(y, s.name).copy())
    return out


#: the most values a trajectory may hold (output times x states: 800 MB of float64)
OUTPUT_VALUES_MAX = 10**8
#: the longest run [s] (the case file's ``scenario.t_end`` bound) and the largest step limit
T_END_MAX = 1e7
MAX_STEPS_MAX = 10**9


#: the rule of an absolute tolerance: one number, a table of state groups, or one per state
ATOL_RULE = AnyOf(Real(*ATOL_RANGE), Table(Real(*ATOL_RANGE)), Reals(*ATOL_RANGE, max_len=10**8))


@checked(case=case_rule(), t_end=Real(0.0, T_END_MAX, lo_open=True, none=True, unit="s"),
         t_eval=Reals(0.0, T_END_MAX, min_len=0, max_len=10**7, none=True, unit="s"), rtol=Real(*RTOL_RANGE),
         atol=ATOL_RULE,
         h_max=Real(0.0, np.inf, lo_open=True, inf=True, unit="s"), progress=Callback(),
         method=Choice(*METHOD_NAMES), max_steps=Integer(1, MAX_STEPS_MAX),
         y0=Reals(max_len=10**8, none=True))
@dense_threads
def simulate(case: Case, t_end: float | None = None, t_eval: np.ndarray | None = None,
             rtol: float = 1e-6, atol: float | dict = 1e-6, h_max: float = np.inf,
             progress: Callable[[float, float], None] | None = None, method: str = "auto",
             max_steps: int = 1_000_000, y0: np.ndarray | None = None) -> Trajectory:
    """Simulate ``case`` through its scenario.

    Parameters
    ----------
    case : Case
    t_end : float, optional
        Stop time [s] (default: the scenario's); events after it are dropped.
    t_eval : array, optional
        Output times (default :func:`default_times`).
    rtol, atol : float
        Integrator tolerances (``atol`` in SI units of each state). ``atol`` may also be a
        mapping of state groups to tolerances: ``{"A": 1e-6, "V": 1e-5, "ctrl": 1e-8}`` (amperes,
        volts, controller states) or block names (``"lambda"``, ``"V_N"``, ...), the rest 1e-6.
    h_max : float
        Largest step [s].
    progress : callable, optional
        Called as ``progress(t, t_end)`` after each event window.
    method : str
        ``auto`` (default: ``rodas4``), ``rodas3``, ``ros34pw2``, or scipy's ``radau`` / ``bdf`` as
        cross-checks (:mod:`dcmg.model.integrate`).
    max_steps : int
        Step limit per event window.
    y0 : array, optional
        Initial state over the model's layout (``Layout.of(case.network, case.controller)``, SI
        units), instead of
        the scenario's start; the receivers' copies of sampled links start from their senders'
        values whatever ``y0`` holds for them. Used by :func:`dcmg.probe`.

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> traj = dcmg.simulate(case, t_end=60.0)      # control from 10 s, a load step at 50 s
    >>> [w.start for w in traj.windows]             # the event windows of the case file
    [0.0, 10.0, 50.0]
    >>> traj.summary()["voltage_containment"]       # the nested controller keeps u in its band
    True
    >>> traj.u.shape[1] == case.network.n_dg
    True
    >>> lossy = case.with_overrides({"communication.period": 0.1, "communication.loss": 0.2})
    >>> run = dcmg.simulate(lossy, t_end=20.0, atol={"A": 1e-6, "V": 1e-5, "ctrl": 1e-8})
    >>> run.summary()["voltage_containment"]        # sampled, lossy links: still contained
    True
    """
    if isinstance(atol, dict):
        bad = sorted(set(atol) - set(atol_keys()))
        if bad:
            raise InputError(f"{case.source}: atol: unknown state group {bad[0]!r} (one of "
                             f"{', '.join(atol_keys())})")
    scen = case.scenario
    if t_end is not None:
        scen = Scenario(t_end=float(t_end), events=tuple(e for e in scen.events if e.t <= t_end),
                        lambda0=scen.lambda0, start=scen.start)
        case = case.replace(scenario=scen)
    case = with_lambda_star(case)
    net, ctrl = case.network, case.controller
    wins = case_windows(case)
    opts = Options(rtol=rtol, atol=atol, h_max=h_max, method=method, max_steps=int(max_steps))
    compile_s = warmup(Model(net, ctrl, wins[0].op), opts)
    t0_wall = time.perf_counter()
    t_out = default_times(scen) if t_eval is None else np.unique(t_eval)
    if t_out.size and (t_out[0] < 0 or t_out[-1] > scen.t_end):
        raise InputError(f"{case.source}: t_eval must lie within [0, {scen.t_end:g}] s")
    m0 = Model(net, ctrl, wins[0].op.replace(control_on=False))
    y = initial_state(case, m0, y0, atol)
    _check_run(case, wins, t_out, m0.layout, max_steps)
    run = _Run(case, wins, t_out, opts, m0, compile_s, rtol, atol)
    y, hist = run.links_at_start(y)
    start = consensus_start(case) if scen.lambda0 == "equilibrium" else None
    started = False
    for k, w in enumerate(wins):
        y = run.window(k, w, y, start is not None and w.op.control_on and not started, start,
                       hist)
        started = started or w.op.control_on
        if progress is not None:
            progress(w.end, scen.t_end)
    traj = run.trajectory(time.perf_counter() - t0_wall)
    check_trajectory(case, m0.layout, traj.t, traj.y)
    return traj


def initial_state(case: Case, m0: Model, y0: np.ndarray | None, atol) -> np.ndarray:
    """The run's start: the equilibrium for ``scenario.start = "equilibrium"`` (the closed loop
    has been running), else the network's steady state at rest; or ``y0`` (checked)."""
    net, ctrl = case.network, case.controller
    if case.scenario.start == "equilibrium":
        y = equilibrium_of(Model(net, ctrl, normal_operation(case)))["y"]
    else:
        y = network_steady_state(m0)
    if y0 is not None:
        if y0.shape != y.shape:
            raise InputError(f"{case.source}: y0: need {y.size} numbers (the state layout), got "
                             f"{y0.size}")
        y = y0
    if isinstance(atol, np.ndarray) and atol.size not in (1, y.size):
        raise InputError(f"{case.source}: atol: an array needs {y.size} values (the state layout), "
                         f"got {atol.size}")
    return y


def _check_run(case: Case, wins, t_out: np.ndarray, lay0, max_steps: int) -> None:
    """Refuse, before any work, a run whose output, delayed links or packets would not fit."""
    net = case.network
    if t_out.size * lay0.n > OUTPUT_VALUES_MAX:
        raise InputError(f"{case.source}: t_eval: {t_out.size} times x {lay0.n} states = "
                         f"{t_out.size * lay0.n:.3g} output values ({8e-9 * t_out.size * lay0.n:.3g}"
                         f" GB): at most {OUTPUT_VALUES_MAX:.0e}; give fewer output times")
    for w in wins:          # the method of steps takes at least one step per delay
        cont = (w.op.link_period == 0) & (w.op.link_delay > 0) & w.op.link_on
        if cont.any() and (w.end - w.start) / float(np.min(w.op.link_delay[cont])) > max_steps:
            raise InputError(
                f"{case.source}: communication: a continuous link delay of "
                f"{float(np.min(w.op.link_delay[cont])):g} s over the window {w.start:g}-{w.end:g} "
                f"s needs more than max_steps = {max_steps} steps (the method of steps takes at "
                "least one per delay): use a larger delay, a sampled link or a shorter run")
    n_packets = packet_count(wins, net, len(lay0.channels))
    if n_packets > PACKETS_MAX:
        raise InputError(
            f"{case.source}: communication: the sampled links would exchange about "
            f"{n_packets:.3g} packet operations over the run, more than the {PACKETS_MAX:.0e} a run "
            f"may hold (memory): use a longer period, fewer links or a shorter run")


def switched_state(y: np.ndarray, layout, net, op) -> np.ndarray:
    """``y`` (changed in place and returned) with the currents of the DGs and lines that are
    out under ``op`` forced to zero: a breaker open holds the current at zero, and a DG's
    converter is off (inductor current zero)."""
    y[layout.I_G][~op.dg_on] = 0.0
    if layout.n_cv:
        for b in converter.ZERO_WHEN_OUT:
            y[layout.slice(b)][~op.dg_on[net.converter.idx]] = 0.0
    y[layout.I_E][~op.line_on] = 0.0
    return y


class _Run:
    """A run in progress: its windows integrated one after another, the outputs gathered."""

    def __init__(self, case, wins, t_out, opts, m0, compile_s, rtol, atol):
        self.case, self.wins, self.t_out, self.opts, self.m0 = case, wins, t_out, opts, m0
        self.compile_s, self.rtol, self.atol = compile_s, rtol, atol
        self.sched = schedule(wins, m0.layout, case.network, case.scenario.t_end)
        self.buf = self.sched.buffer()          # packets of the sampled links
        self.Ys, self.us, self.win_of, self.ends = [], [], [], []
        self.stats = np.zeros(len(STAT_NAMES), np.int64)
        self.plans = set()
        self.atol_states = atol_vector(m0.layout, opts.atol)      # the layout of every window

    def links_at_start(self, y: np.ndarray) -> tuple[np.ndarray, History | None]:
        """Every receiver starts with the sender's present state; the history of the states
        continuous delayed links carry."""
        lay0, net = self.m0.layout, self.case.network
        if not lay0.n_rx:
            return y, None
        y = init_copies(y, lay0, net)
        if any(np.any((w.op.link_period == 0) & (w.op.link_delay > 0)) for w in self.wins):
            return y, History(np.unique(sources(lay0, net)), 0.0, y, np.zeros_like(y))
        return y, None

    def window(self, k: int, w, y: np.ndarray, first_on: bool, start, hist) -> np.ndarray:
        """Integrate window ``k`` from ``y``; its end state. A failure raises a SolverError
        that carries the partial trajectory."""
        net, ctrl, opts = self.case.network, self.case.controller, self.opts
        m = Model(net, ctrl, w.op, links=True)
        lay = m.layout
        y = y.copy()
        if first_on:                            # scenario.lambda0 = "equilibrium"
            for name, (dgs, value) in start.items():
                y[lay.slice(name)] = np.where(dgs, value, y[lay.slice(name)])
        y = switched_state(y, lay, net, w.op)
        last = k == len(self.wins) - 1
        t_out = self.t_out
        sel = (t_out >= w.start) & ((t_out <= w.end) if last else (t_out < w.end))
        y_start = y
        if lay.n_rx and k > 0:          # a link that was ideal: its copies start from its source
            y = refresh_copies(y, lay, net, self.wins[k - 1].op, w.op, self.buf, w.start,
                               self.sched.n_slots)
        ev_t, ev_op = self.sched.window(w.start, w.end, last)
        system = system_of(m, self.atol_states, delayed=hist is not None)
        self.plans.add(opts.method if opts.method in ("radau", "bdf") else
                       plan(system, opts).description)
        y, Y, st, status, t_reached = integrate_window(system, y, w.start, w.end, t_out[sel], opts,
                                                       packets=(ev_t, ev_op, self.buf),
                                                       history=hist)
        self.stats += st
        if status != 0:                 # the outputs reached before it stopped
            Y = Y[t_out[sel] <= t_reached]
        self.Ys.append(Y)
        self.us.append(m.u(Y))
        self.win_of.append(np.full(Y.shape[0], k))
        self.ends.append(y.copy())
        if status != 0:
            n = sum(len(a) for a in self.Ys)
            partial = _trajectory(self.case, t_out[:n], self.Ys, self.us, self.win_of,
                                  self.wins[: k + 1], self.ends, self.stats, 0.0, self.compile_s,
                                  self.rtol, self.atol, self.m0, self.plans)
            err = SolverError(_failure(m, y if np.all(np.isfinite(y)) else y_start, status,
                                       t_reached, w))
            err.partial = partial
            raise err
        return y

    def trajectory(self, wall: float) -> Trajectory:
        return _trajectory(self.case, self.t_out, self.Ys, self.us, self.win_of, self.wins,
                           self.ends, self.stats, wall, self.compile_s, self.rtol, self.atol,
                           self.m0, self.plans)


#: multiples of the grid's voltage scale (the nominal voltage, the band's top, the converters'
#: DC links) and of the largest DG rating beyond which a state is absurd: a sanity bound far
#: above any transient of a passive network fed by bounded sources, not a limit of the model
ABSURD_VOLTAGE, ABSURD_CURRENT = 100.0, 1000.0


def check_trajectory(case: Case, layout, t: np.ndarray, Y: np.ndarray) -> None:
    """Refuse a trajectory no grid of this scale can follow (bus voltages beyond
    :data:`ABSURD_VOLTAGE` times its voltage scale, DG currents beyond :data:`ABSURD_CURRENT`
    times its largest rating): a SolverError naming the state, the time and the value, never a
    result."""
    net = case.network
    v_scale = max(float(net.V_n), float(np.max(case.controller.V_max)),
                  float(np.max(net.converter.V_dc, initial=0.0)))
    i_scale = float(np.max(net.I_rated))
    for block, units, factor, scale, unit in (("V_N", net.buses, ABSURD_VOLTAGE, v_scale, "V"),
                                              ("I_G", net.dgs, ABSURD_CURRENT, i_scale, "A")):
        X = Y[:, layout.slice(block)]
        if X.size and not float(np.max(np.abs(X))) <= factor * scale:
            k, j = np.unravel_index(int(np.nanargmax(np.abs(X))), X.shape)
            raise SolverError(
                f"{case.source}: the run reaches {block}[{units[j]}] = {X[k, j]:.4g} {unit} at "
                f"t = {t[k]:.6g} s, beyond {factor:g} times the grid's scale of {scale:.4g} "
                f"{unit}: not a physical result (tighten rtol, or check the case's values)")


_SCIPY = {"radau": "scipy Radau (analytic Jacobian)", "bdf": "scipy BDF (analytic Jacobian)"}


def _trajectory(case, t_out, Ys, us, win_of, wins, ends, stats, wall, compile_s, rtol, atol, m0,
                plans):
    n = case.network.n_dg
    return Trajectory(
        case=case, t=t_out, y=np.concatenate(Ys) if Ys else np.zeros((0, m0.layout.n)),
        u=np.concatenate(us) if us else np.zeros((0, n)),
        window_index=np.concatenate(win_of).astype(int) if win_of else np.zeros(0, int),
        windows=wins, window_end_states=np.array(ends),
        stats={**{k: int(v) for k, v in zip(STAT_NAMES, stats, strict=True)}, "wall_s": wall,
               "compile_s": compile_s, "rtol": rtol,
               "atol": dict(atol) if isinstance(atol, dict) else float(np.max(atol)),
               "method": "; ".join(sorted(_SCIPY.get(p, p) for p in plans))},
    )


def _failure(model: Model, y: np.ndarray, status: int, t: float, w) -> str:
    """Which state failed, when, and what to try (the message of a SolverError)."""
    names = model.layout.names(model.net)
    with np.errstate(all="ignore"):
        f = model.rhs(0.0, y)
    bad = ~np.isfinite(f) | ~np.isfinite(y)
    k = int(np.flatnonzero(bad)[0]) if bad.any() else int(np.nanargmax(
        np.abs(f) / (1.0 + np.abs(y))))
    what = STATUS.get(int(status), str(status))
    return (f"integration stopped at t = {t:.6g} s (window {w.start:g}-{w.end:g} s): {what}; "
            f"the fastest-moving state there is {names[k]} = {y[k]:.4g} (d/dt = {f[k]:.3g}); "
            "check the parameters near their plausibility bounds (very small time constants, "
            "inductances or capacitances make the system extremely stiff), or loosen rtol")
