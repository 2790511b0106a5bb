"""Small-signal stability with communication delays, and delay margins (docs/small-signal.md,
Delays).

With transport delays on the links (continuous links with ``delay > 0``, :mod:`dcmg.components.links`) the
linearization at an equilibrium is a delay differential equation::

    dx/dt = A_0 x(t) + sum_l A_l x(t - d_l)

where ``A_l`` collects the Jacobian's entries on the receivers' copies carried by links with delay
``d_l`` (moved to the columns of the states they copy) and ``A_0`` the rest. Its characteristic
roots solve ``det(s I - A_0 - sum_l A_l exp(-s d_l)) = 0``: infinitely many, with finitely many in
any right half-plane. This module builds ``A_0`` and the ``A_l`` from a grid's model; the
rightmost roots come from :mod:`dcmg.numerics.dde` (the spectral method of Breda, Maset and
Vermiglio on ``N + 1`` Chebyshev nodes, Newton refinement, and the argument-principle count that
checks that none was missed).

The delay margin is the smallest common delay at which the rightmost non-conserved root reaches
the imaginary axis: a scan of delays, then bisection in the first interval where stability is
lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import Field

from ..arguments import AnyOf, Flag, Integer, Real, Reals, checked, default_of
from ..components.links import sources
from ..errors import InputError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model import Model
from ..model.case import Case, case_rule
from ..numerics.dde import rightmost_roots
from ..threads import dense_threads
from .protocol import Options, StudyAnalysis, number


def _with_delays(case: Case, delay: float | np.ndarray) -> Case:
    """``case`` with every link continuous and delayed by ``delay`` [s], and lambda*."""
    from dataclasses import replace

    from ..steady import with_lambda_star

    net = case.network
    d = np.broadcast_to(np.asarray(delay, float), (net.n_link,)).copy()
    if not (np.all(np.isfinite(d)) and np.all(d >= 0)):
        raise InputError(f"{case.source}: delay = {delay!r}: must be >= 0 s")
    lm = net.link_model.replace(period=np.zeros(net.n_link), jitter=np.zeros(net.n_link),
                                loss=np.zeros(net.n_link), delay=d, copies=bool(net.n_link))
    return with_lambda_star(case.replace(network=replace(net, link_model=lm)))


def _ideal_equilibrium(c: Case) -> np.ndarray:
    """The equilibrium of ``c`` in normal operation with ideal links (the same for any delay)."""
    from ..model.events import normal_operation
    from ..steady import equilibrium_of

    return equilibrium_of(Model(c.network, c.controller, normal_operation(c)))["y"]


@checked(case=case_rule(), delay=AnyOf(Real(0.0, 1e4, unit="s"), Reals(0.0, 1e4, unit="s")),
         y_ideal=Reals(max_len=10**8, none=True))
def delayed_model(case: Case, delay: float | np.ndarray, y_ideal: np.ndarray | None = None
                  ) -> tuple[Case, Model, np.ndarray]:
    """``case`` with every link continuous and delayed by ``delay`` [s] (a number or one per link),
    its model with the receivers' copies, and the equilibrium state (the ideal links' one, the
    copies equal to their sources; ``y_ideal``, when given, is that equilibrium without the
    copies, not solved again)."""
    from ..components.links import init_copies
    from ..model.events import normal_operation

    c = _with_delays(case, delay)
    y = _ideal_equilibrium(c) if y_ideal is None else y_ideal
    m = Model(c.network, c.controller, normal_operation(c), links=True)
    return c, m, init_copies(y, m.layout, c.network)


def delay_system(model: Model, y: np.ndarray) -> tuple[np.ndarray, list, list, np.ndarray]:
    """``(A0, [A_l], [d_l], keep)`` of the linearization at ``y`` (held states removed; copies
    folded onto their sources, one matrix per distinct delay)."""
    lay, net, op = model.layout, model.net, model.op
    J = model.jac(0.0, y).toarray()
    keep = ~model.held
    pos = np.full(lay.n, -1)
    pos[keep] = np.arange(int(keep.sum()))
    A0 = J[np.ix_(keep, keep)]
    As: dict[float, np.ndarray] = {}
    if lay.n_rx:
        src = sources(lay, net).ravel()
        rx = np.arange(lay.slice("rx").start, lay.slice("rx").stop)
        link = (np.arange(rx.size) // len(lay.channels)) // 2
        for k in np.flatnonzero(np.any(J[:, rx] != 0, axis=0)):
            d = float(op.link_delay[link[k]])
            col = J[keep, rx[k]]
            if pos[src[k]] < 0:
                continue
            A = As.setdefault(d, np.zeros_like(A0))
            A[:, pos[src[k]]] += col
    taus = sorted(As)
    return A0, [As[t] for t in taus], taus, keep


def equivalent_delays(case: Case) -> np.ndarray:
    """Each link's delay for the small-signal analysis of the case's own links: its transport
    delay plus half its sampling period (the average age of a zero-order-held sample; an
    approximation of the sampled-data loop, good while the period is short against the closed
    loop's time constants)."""
    lm = case.network.link_model
    return lm.delay + 0.5 * lm.period


#: a common link delay is 0 or in [DELAY_MIN, DELAY_MAX] s: the links' own bound above, the
#: time-constant floor below (the generator's entries scale as 1 / delay)
DELAY_MIN, DELAY_MAX = 1e-9, 1e4


def _check_delay(case: Case, delay, name: str, zero_ok: bool) -> None:
    if not (isinstance(delay, int | float | np.floating) and not isinstance(delay, bool)
            and np.isfinite(delay) and ((zero_ok and delay == 0)
                                        or DELAY_MIN <= delay <= DELAY_MAX)):
        raise InputError(f"{case.source}: {name} = {delay!r}: must be "
                         + ("0 or " if zero_ok else "") + f"in [{DELAY_MIN:g}, {DELAY_MAX:g}] s")


@checked(case=case_rule(), delay=Real(0.0, DELAY_MAX, none=True, unit="s"),
         N=Integer(2, 96), k=Integer(1, 1000))
@dense_threads
def delay_eig(case: Case, delay: float | None, N: int = 24, k: int = 12):
    """The rightmost characteristic roots of ``case`` linearized at its equilibrium with every
    link delayed by ``delay`` [s] (None: each link by its own :func:`equivalent_delays`), the
    verdict (conserved modes excluded) and whether the roots are trusted: the argument principle
    counts as many roots right of a line left of them as were found
    (:func:`dcmg.numerics.dde.count_roots`), or, when no count can be made, the rightmost root
    with ``N`` and ``2 N`` nodes agrees; otherwise N is doubled (up to 96).

    Returns
    -------
    DelayModes

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> dm = dcmg.delay_eig(case, 0.5, N=12)            # every link delayed by 0.5 s
    >>> dm.stable, dm.converged, dm.roots.shape         # the k = 12 rightmost roots
    (True, True, (12,))
    >>> d0 = dcmg.delay_eig(case, 0.0, N=12)            # no delay: the ordinary linearization
    >>> bool(abs(d0.max_real - dcmg.eig(case).max_real) < 1e-9)
    True
    """
    if delay is not None:
        _check_delay(case, delay, "delay", zero_ok=True)
    if not (isinstance(N, int) and 2 <= N <= 96):
        raise InputError(f"{case.source}: N = {N!r}: the number of nodes must be an integer in "
                         "[2, 96]")
    return _delay_eig(case, delay, N, k)


def _delay_eig(case: Case, delay: float | None, N: int, k: int,
               y_ideal: np.ndarray | None = None):

    if delay is None:
        d = equivalent_delays(case)
        c, m, y = delayed_model(case, d, y_ideal)
        return _modes(case, m, y, float(np.max(d, initial=0.0)), N, k, DelayModes)
    c, m, y = delayed_model(case, delay, y_ideal)
    return _modes(case, m, y, float(delay), N, k, DelayModes)


def _modes(case, m, y, delay, N, k, DelayModes):
    A0, As, taus, _ = delay_system(m, y)
    delayed = bool(taus) and max(taus) > 0
    while True:
        info: dict = {}
        roots, res = rightmost_roots(A0, As, taus, N, k, info=info)
        roots2 = None
        if not delayed:                    # the ordinary eigenproblem: nothing to converge
            converged = True
        elif info["verified"] is not None:  # the argument principle counted the roots
            converged = info["verified"]
        else:                              # no count: the rightmost root again with 2N nodes
            roots2, _ = rightmost_roots(A0, As, taus, 2 * N, 1, solver="dense", verify=False)
            converged = bool(abs(roots2[0] - roots[0]) <= 1e-6 * max(1.0, abs(roots[0])))
        if converged or 2 * N > 96:
            break
        N *= 2
    n_cons = len(m.invariants)
    rest = np.delete(roots, np.argsort(np.abs(roots))[:n_cons]) if n_cons else roots
    mr = float(rest.real.max())
    check = {key: info.get(key) for key in ("solver", "size", "abscissa", "count", "found")}
    return DelayModes(case=case, delay=delay, roots=roots, residuals=res, max_real=mr,
                      stable=bool(mr < 0), converged=converged, N=N,
                      rightmost_2N=None if roots2 is None else complex(roots2[0]),
                      verified=info.get("verified"), check=check)


def margin_of(verdict, d_hi: float, grid: np.ndarray | None = None, tol: float = 1e-3
              ) -> tuple[float | None, int]:
    """The smallest delay in ``(0, d_hi]`` at which ``verdict(d)`` (True: stable) turns False: a
    scan of ``grid`` (default 24 log-spaced points), then bisection to a relative ``tol``; None
    when stable on the whole grid. Returns ``(margin, evaluations)``."""
    grid = np.geomspace(d_hi * 1e-3, d_hi, 24) if grid is None else np.asarray(grid, float)
    n = 0
    prev = 0.0
    for d in grid:
        n += 1
        if not verdict(float(d)):
            lo, hi = prev, float(d)
            while hi - lo > tol * hi:
                mid = 0.5 * (lo + hi)
                n += 1
                if verdict(mid):
                    lo = mid
                else:
                    hi = mid
            return 0.5 * (lo + hi), n
        prev = float(d)
    return None, n


def _grows(case: Case, delay: float, max_real: float, y_ideal: np.ndarray | None = None) -> dict:
    """The verdict checked by simulation: a run started at the equilibrium with every link
    delayed by ``delay``, nudged by a 1 % step of the largest load's constant current for 1 s; the
    deviation of the DG currents from the equilibrium in the last quarter of the run set against
    its peak in the first second after the nudge (``grows``: larger). The run lasts 10 time
    constants of the rightmost mode (20 to 600 s); a run the integrator cannot finish (the states
    blowing up) ends where it stopped (``stopped``), its last deviation counted as late."""
    from dataclasses import replace

    from ..model.events import Event, Scenario
    from ..simulate import simulate

    c, m, y_eq = delayed_model(case, delay, y_ideal)
    net = c.network
    k = int(np.argmax(net.I_load)) if net.n_load else 0
    T = float(np.clip(10.0 / abs(max_real) if max_real else 600.0, 20.0, 600.0))
    ev = (Event(1.0, "scale", "load", k, "I_cte", 1.01, "nudge"),
          Event(2.0, "scale", "load", k, "I_cte", 1.0 / 1.01, "nudge back"))
    from ..errors import SolverError

    try:
        run = simulate(replace(c, scenario=Scenario(t_end=T, events=ev, start="equilibrium")),
                       t_eval=np.linspace(0.0, T, 2001))
        stopped = None
    except SolverError as e:          # an unstable run can blow up before its end: it grew
        run = getattr(e, "partial", None)
        if run is None or run.t.size < 2 or run.t[-1] <= 3.0:
            raise
        stopped = float(run.t[-1])
    lay = run.layout
    dev = np.max(np.abs(run.y[:, lay.I_G] - y_eq[lay.I_G]), axis=1)
    early = float(np.max(dev[(run.t >= 1.0) & (run.t <= 3.0)]))
    late = float(dev[-1]) if stopped is not None else float(np.max(dev[run.t >= 0.75 * T]))
    return {"delay": float(delay), "t_end": T if stopped is None else stopped, "early": early,
            "late": late, "grows": bool(late > early), "stopped": stopped}


@checked(case=case_rule(), d_max=Real(DELAY_MIN, DELAY_MAX, unit="s"),
         tol=Real(1e-12, 0.5), N=Integer(2, 96), simulate=Flag(), points=Integer(2, 10_000))
@dense_threads
def delay_margin(case: Case, d_max: float = 10.0, tol: float = 1e-3, N: int = 24,
                 simulate: bool = True, points: int = 24):
    """The common link delay at which ``case`` loses small-signal stability (every link delayed
    alike), by :func:`margin_of` on :func:`delay_eig` (``points`` log-spaced delays from
    ``d_max / 1000`` to ``d_max``, then bisection), with the rightmost root just past it (its
    frequency is the instability's) and, with ``simulate``, the verdict checked by nudged
    simulations at 0.9 and 1.1 times the margin (:func:`_grows`).

    Returns
    -------
    DelayMargin

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4", overrides={"controller.tau_d": 0.2})
    >>> dm = dcmg.delay_margin(case, tol=0.05, N=12, points=6)     # coarse, for speed
    >>> m = dm.margin_s                                 # [s]; None: stable up to d_max
    >>> dcmg.delay_eig(case, 0.9 * m, N=12).stable, dcmg.delay_eig(case, 1.1 * m, N=12).stable
    (True, False)
    >>> [c["grows"] for c in dm.checks]                 # nudged runs at 0.9 and 1.1 times m
    [False, True]
    """

    _check_delay(case, d_max, "d_max", zero_ok=False)
    if not (isinstance(points, int) and 2 <= points <= 10_000):
        raise InputError(f"{case.source}: points = {points!r}: must be an integer in [2, 10000]")
    if not (isinstance(N, int) and 2 <= N <= 96):
        raise InputError(f"{case.source}: N = {N!r}: the number of nodes must be an integer in "
                         "[2, 96]")
    cache: dict[float, dict] = {}
    y_ideal = _ideal_equilibrium(_with_delays(case, 0.0))      # the same at every delay

    def verdict(d):
        r = cache[d] = _delay_eig(case, d, N, 6, y_ideal)
        return r.stable

    grid = np.geomspace(float(d_max) * 1e-3, float(d_max), points)
    margin, n = margin_of(verdict, float(d_max), grid=grid, tol=tol)
    out = {"margin_s": margin, "evaluations": n, "d_max": float(d_max), "tol": tol}
    checks = []
    if margin is not None:
        past = min((d for d in cache if d > margin and not cache[d].stable), default=None)
        if past is not None:
            r0 = cache[past].roots[0]
            out.update(root_past=complex(r0), frequency_hz=float(abs(r0.imag) / (2 * np.pi)),
                       converged=bool(cache[past].converged))
        if simulate:
            for f in (0.9, 1.1):
                r = _delay_eig(case, f * margin, N, 6, y_ideal)
                chk = _grows(case, f * margin, r.max_real, y_ideal)
                chk.update(max_real=r.max_real, stable=r.stable,
                           agrees=bool(chk["grows"] == (not r.stable)))
                checks.append(chk)
    scan = sorted(cache.items())
    return DelayMargin(case=case, result=out, delays=np.array([d for d, _ in scan]),
                       max_real=np.array([r.max_real for _, r in scan]),
                       converged=np.array([r.converged for _, r in scan]), checks=checks)


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class DelayMarginOptions(Options):
    d_max: float = Field(default_of(delay_margin, "d_max"), gt=0)
    tol: float = Field(default_of(delay_margin, "tol"), gt=0)
    N: int = default_of(delay_margin, "N")
    points: int = default_of(delay_margin, "points")
    simulate: bool = default_of(delay_margin, "simulate")


#: the scalar metrics of a delay margin in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "margin_s": ("float", "common link delay at which small-signal stability is lost [s] (NaN: "
                          "stable at every delay up to d_max)"),
    "stable_to_d_max": ("bool", "stable at every scanned delay up to d_max"),
    "frequency_hz": ("float", "frequency of the rightmost root just past the margin [Hz]"),
    "converged": ("bool", "the spectral discretization converged at every scanned delay"),
    "checks_agree": ("bool", "the nudged simulations at 0.9 and 1.1 times the margin agree with "
                             "the eigenvalue verdict (missing without simulate or a margin)"),
    "evaluations": ("int", "delay-eigenvalue evaluations"),
}


def study_point(case: Case, o: DelayMarginOptions) -> dict:
    """One study point: the margin and its checks as :data:`METRICS`."""
    r = delay_margin(case, d_max=o.d_max, tol=o.tol, N=o.N, simulate=o.simulate,
                     points=o.points)
    res = r.result
    return {"margin_s": number(res["margin_s"]), "stable_to_d_max": res["margin_s"] is None,
            "frequency_hz": number(res.get("frequency_hz")),
            "converged": bool(np.all(r.converged)),
            "checks_agree": (all(c["agrees"] for c in r.checks) if r.checks else None),
            "evaluations": int(res["evaluations"])}


STUDY = StudyAnalysis("delay-margin", 6, delay_margin, "dcmg.delay_margin", DelayMarginOptions,
                      METRICS, study_point)


@dataclass(eq=False)
class DelayModes:
    """Result of :func:`dcmg.delay_eig`: the rightmost characteristic roots of the linearization
    with every link delayed by ``delay`` [s] (refined, with their relative residuals), the
    verdict without the conserved modes, and whether they are trusted (``converged``): the
    argument principle counted as many roots right of a line left of them as the discretization
    found (``verified``; ``check`` has the line ``abscissa``, the ``count``, the ``found`` and the
    eigen-``solver``), or, when no count could be made, the rightmost root with ``2 N`` nodes
    (``rightmost_2N``) agrees to 1e-6.

    Examples
    --------
    >>> import dcmg
    >>> dm = dcmg.delay_eig(dcmg.load_case("paper4", scheme="4"), 0.1, N=12, k=4)
    >>> dm.delay, dm.roots.shape == dm.residuals.shape
    (0.1, True)
    >>> dm.stable == bool(dm.max_real < 0)
    True
    >>> dm.to_frame().columns.tolist()
    ['re', 'im', 'freq_hz', 'residual']
    >>> sorted(p.name for p in dm.save("out/delay"))
    ['delay_modes.csv', 'delay_modes.json', 'delay_modes.pdf', 'delay_modes.png', 'manifest.json']
    """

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
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        return [write_frame(self.to_frame(), out / "delay_modes.csv"),
                write_text(out / "delay_modes.json", to_json(self.to_dict())),
                *save_figures(self.plot(), out / "delay_modes.png", out / "delay_modes.pdf")]

    def plot(self):
        """The roots in the complex plane."""
        from ..plotting import plot_delay_modes

        return plot_delay_modes(self)


@dataclass(eq=False)
class DelayMargin:
    """Result of :func:`dcmg.delay_margin`: ``result`` (``margin_s`` or None, the rightmost root
    just past it and its frequency), the scanned delays with the rightmost non-conserved real part
    at each and whether the spectral discretization converged there, and the simulation checks
    at 0.9 and 1.1 times the margin.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4", overrides={"controller.tau_d": 0.2})
    >>> dm = dcmg.delay_margin(case, tol=0.05, N=12, points=6, simulate=False)
    >>> df = dm.to_frame()                              # the delays evaluated, sorted
    >>> bool((df.index[df["stable"]] < dm.margin_s).all())   # the first loss of stability
    True
    >>> dm.checks                                       # simulate=False: no nudged runs
    []
    >>> sorted(p.name for p in dm.save("out/margin"))
    ['delay_margin.csv', 'delay_margin.json', 'delay_margin.pdf', 'delay_margin.png', 'manifest.json']
    """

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
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        return [write_frame(self.to_frame(), out / "delay_margin.csv"),
                write_text(out / "delay_margin.json", to_json(self.to_dict())),
                *save_figures(self.plot(), out / "delay_margin.png", out / "delay_margin.pdf")]

    def plot(self):
        """The rightmost non-conserved real part against the common link delay."""
        from ..plotting import plot_delay_margin

        return plot_delay_margin(self)
