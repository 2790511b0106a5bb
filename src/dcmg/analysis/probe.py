"""Global-stability probe: random initial states far from the equilibrium, and where they go.

Theorem 2 of the paper claims global exponential stability of the equilibrium under Assumptions 1, 2
and 4. The certificate (:func:`dcmg.certify`) checks the assumptions; this probe checks the claim
itself, empirically: it draws initial states uniformly from a box around the equilibrium (every
electrical and controller state, in units of its natural scale), simulates each with the topology of
normal operation (no events, control active from t = 0) and measures the scaled distance to the
equilibrium over time. A sample *reaches* the equilibrium when its final distance is below
``reach_tol``; its *rate* is the slope of ``-log(distance)`` fitted over its tail. The linearization's
slowest rate and the certificate's verdict and rate for the same case are set beside (docs/studies.md,
The global-stability probe).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import Field

from ..arguments import Flag, Integer, Real, Table, Unchecked, checked, default_of
from ..components import converter
from ..controllers import CONTROLLERS
from ..errors import InputError, SolverError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model import Layout, Model
from ..model.case import Case, case_rule
from ..model.events import Scenario, normal_operation
from ..simulate import RTOL_RANGE, T_END_MAX
from ..threads import dense_threads
from .certificate import Certificate
from .protocol import NotApplicable, Options, StudyAnalysis

#: a box half-width, in units of the state's scale
BOX_HALF_WIDTH = Real(0.0, 1e3)

#: the box's half-widths per state group, in units of each state's scale (see :func:`state_scales`)
DEFAULT_BOX = {"I": 1.0, "V": 0.5, "v": 1.0, "lambda": 2.0, "zeta": 2.0, "x": 0.0}
#: which blocks of the state vector each box group covers (and every controller state joins the
#: group its declaration names, :attr:`dcmg.controllers.State.box`)
GROUPS = {g: base + tuple(b for b, h in converter.BOX_GROUPS.items() if h == g)
          for g, base in (("I", ("I_G", "I_E")), ("V", ("V_N",)), ("x", ()))}


def _controller_states(case: Case) -> dict:
    """The declarations of the controller states in ``case``'s layout, by name."""
    return {st.name: st for t in set(case.controller.types) for st in CONTROLLERS[t].states}


def state_scales(case: Case) -> np.ndarray:
    """The natural scale of every state [SI units]: DG and inductor currents their DG's rating, line
    currents the mean rating, voltages V_n, the inner integrator ``v`` the band half-width D,
    lambda and zeta 1 (per unit of the rating; every controller state its declared scale), the
    converters' loop integrators 1."""
    net, ctrl = case.network, case.controller
    lay = Layout.of(net, ctrl)
    s = np.ones(lay.n)
    s[lay.I_G] = net.I_rated
    s[lay.I_E] = float(np.mean(net.I_rated))
    s[lay.V_N] = ctrl.V_n
    for name, st in _controller_states(case).items():
        s[lay.slice(name)] = st.scale_for(ctrl.band)
    if lay.n_cv:
        for b, v in converter.scales(net.converter, net.I_rated[net.converter.idx],
                                     ctrl.V_n).items():
            s[lay.slice(b)] = v
    return s


def _box_vector(case: Case, box: dict) -> np.ndarray:
    lay = Layout.of(case.network, case.controller)
    r = np.zeros(lay.n)
    for g, blocks in GROUPS.items():
        for b in blocks:
            if b in lay.blocks:
                r[lay.slice(b)] = box[g]
    for name, st in _controller_states(case).items():
        r[lay.slice(name)] = box[st.box]
    return r


def check_box(box: dict | None, where: str) -> dict:
    """The probe's box: :data:`DEFAULT_BOX` updated with ``box`` (group -> half-width >= 0)."""
    out = dict(DEFAULT_BOX)
    if box is None:
        return out
    if not isinstance(box, dict):
        raise InputError(f"{where}: box = {box!r:.60}: must be a table of group = half-width "
                         f"({', '.join(DEFAULT_BOX)})")
    for k, v in box.items():
        if k not in DEFAULT_BOX:
            raise InputError(f"{where}: box.{k}: unknown state group (one of "
                             f"{', '.join(DEFAULT_BOX)})")
        out[k] = BOX_HALF_WIDTH.check(v, f"box.{k}", where)
    return out


def initial_states(case: Case, y_eq: np.ndarray, samples: int, box: dict, seed: int
                   ) -> np.ndarray:
    """``samples`` initial states drawn uniformly from the box around ``y_eq`` (seeded).

    States held in normal operation keep their equilibrium value, and each conserved sum of a
    controller (:meth:`ControllerType.invariants`) is projected back to its equilibrium value, so
    that the equilibrium is the one every sample should reach.
    """
    m = Model(case.network, case.controller, normal_operation(case))
    half = _box_vector(case, box) * state_scales(case)
    half[m.held] = 0.0
    if m.layout.n_rx:
        half[m.layout.slice("rx")] = 0.0
    rng = np.random.default_rng(seed)
    dev = half * rng.uniform(-1.0, 1.0, size=(samples, y_eq.size))
    if m.invariants:               # the orthogonal projection onto {W dev = 0} over free states
        W = np.zeros((len(m.invariants), y_eq.size))
        for q, (_, cols, w) in enumerate(m.invariants):
            np.add.at(W[q], np.asarray(cols), np.asarray(w, float))
        W[:, half == 0] = 0.0
        dev -= (W.T @ np.linalg.lstsq(W @ W.T, W @ dev.T, rcond=None)[0]).T
    return y_eq + dev


def fit_rate(t: np.ndarray, d: np.ndarray, floor: float) -> float:
    """Exponential rate [1/s] of ``d(t)``: the least-squares slope of ``-log d`` over the tail,
    from where ``d`` has fallen below a tenth of its peak for good down to ``floor`` (NaN when
    fewer than five samples lie there)."""
    d = np.asarray(d, float)
    ok = np.isfinite(d)
    if not ok.any() or not np.nanmax(d) > 0:
        return float("nan")
    above = np.flatnonzero(~ok | (d > 0.1 * np.nanmax(d)))
    start = above[-1] + 1 if above.size else 0
    sel = np.arange(start, d.size)
    sel = sel[d[sel] > floor]
    if sel.size < 5 or np.ptp(t[sel]) <= 0:
        return float("nan")
    slope = np.polyfit(t[sel], np.log(d[sel]), 1)[0]
    return float(-slope)


@checked(case=case_rule(), samples=Integer(1, 100_000),
         box=Table(BOX_HALF_WIDTH, none=True), seed=Integer(0, 2**63 - 1),
         t_end=Real(0.0, T_END_MAX, lo_open=True, none=True, unit="s"),
         reach_tol=Real(0.0, 1.0, lo_open=True, hi_open=True), rtol=Real(*RTOL_RANGE),
         certificate=Flag(), certify_options=Table(Unchecked(), none=True))
@dense_threads
def probe(case: Case, samples: int = 16, box: dict | None = None, seed: int = 0,
          t_end: float | None = None, reach_tol: float = 1e-3, rtol: float = 1e-8,
          certificate: bool = True, certify_options: dict | None = None):
    """Probe the global stability of ``case``'s normal-operation equilibrium.

    Parameters
    ----------
    case : Case
    samples : int
        Number of random initial states.
    box : dict, optional
        Half-widths of the box per state group, in units of each state's scale
        (:func:`state_scales`): ``I`` (DG, line and inductor currents), ``V`` (bus and capacitor
        voltages), ``v``, ``lambda``, ``zeta`` and ``x`` (the converters' loop integrators).
        Default :data:`DEFAULT_BOX`.
    seed : int
        Seed of the draws (the same seed gives the same initial states).
    t_end : float, optional
        Length of each run [s]; default ten times the slowest time constant of the linearization,
        between 10 s and 1e7 s.
    reach_tol : float
        A sample reaches the equilibrium when its final scaled RMS distance is below this.
    rtol : float
        Integrator tolerance (absolute tolerances are ``rtol`` times each state's scale).
    certificate : bool
        Also certify the case (:func:`dcmg.certify`) and set its verdict and rate beside.
    certify_options : dict, optional
        Keyword arguments for :func:`dcmg.certify`.

    Returns
    -------
    Probe

    Examples
    --------
    >>> import dcmg
    >>> pr = dcmg.probe(dcmg.load_case("tucci6"), samples=4)       # Tucci et al.'s 6-DGU grid
    >>> pr.samples, pr.distance.shape                 # t = 0 and 400 log-spaced times
    (4, (4, 401))
    >>> bool(pr.reached.all())                        # every far start returns to the equilibrium
    True
    >>> pr.certificate is None                        # the paper's certificate does not apply
    True
    >>> pr.box == {"I": 1.0, "V": 0.5, "v": 1.0, "lambda": 2.0, "zeta": 2.0, "x": 0.0}   # default
    True
    """
    from ..simulate import simulate
    from .certificate import certify
    from .eigen import eig
    from .equilibrium import equilibrium

    box = check_box(box, f"{case.source}: probe")
    eq = equilibrium(case)
    lin = eig(case)
    slowest = -lin.max_real
    if t_end is None:
        t_end = float(np.clip(10.0 / slowest, 10.0, 1e7)) if slowest > 0 else 1e7
    run = case.replace(scenario=Scenario(t_end=float(t_end), events=(), lambda0="zero",
                                         start="network"))
    Y0 = initial_states(case, eq.y, samples, box, seed)
    scale = state_scales(case)
    m = Model(case.network, case.controller, normal_operation(case))
    moving = ~m.held
    if m.layout.n_rx:
        moving[m.layout.slice("rx")] = False
    t_eval = np.unique(np.concatenate([[0.0], np.geomspace(1e-4, t_end, 400)]))
    atol = rtol * scale
    floor = 100.0 * rtol
    D = np.full((samples, t_eval.size), np.nan)
    lay = m.layout
    blocks = [b for b in lay.blocks if b != "rx"]
    peaks = {b: np.full(samples, np.nan) for b in blocks}
    status, errors = [], []
    for k in range(samples):
        try:
            tr = simulate(run, t_eval=t_eval, rtol=rtol, atol=atol, y0=Y0[k])
        except SolverError as e:
            status.append("failed")
            errors.append(str(e))
            part = getattr(e, "partial", None)
            if part is not None and part.y.shape[0]:
                n = part.y.shape[0]
                D[k, :n] = _distance(part.y, eq.y, scale, moving)
            continue
        D[k] = _distance(tr.y, eq.y, scale, moving)
        E = np.abs(tr.y - eq.y) / scale
        for b in blocks:
            sl = lay.slice(b)
            peaks[b][k] = float(np.max(E[:, sl][:, moving[sl]], initial=0.0))
        status.append("ok")
        errors.append("")
    d_end = D[:, -1]
    reached = np.isfinite(d_end) & (d_end <= reach_tol)
    rates = np.array([fit_rate(t_eval, D[k], floor) for k in range(samples)])
    cert = None
    if certificate:
        c = certify(case, **(certify_options or {}))
        cert = None if isinstance(c, NotApplicable) else c
    return Probe(case=case, t=t_eval, distance=D, initial=Y0, reached=reached, rate=rates,
                 status=status, errors=errors, box=box, seed=int(seed), reach_tol=float(reach_tol),
                 rtol=float(rtol), eig_rate=float(slowest), certificate=cert,
                 y_eq=eq.y.copy(), peaks=peaks)


def _distance(Y: np.ndarray, y_eq: np.ndarray, scale: np.ndarray, moving: np.ndarray
              ) -> np.ndarray:
    """Scaled RMS distance of each row of ``Y`` from ``y_eq`` over the moving states."""
    E = (Y[:, moving] - y_eq[moving]) / scale[moving]
    return np.sqrt(np.mean(E * E, axis=1))


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class ProbeOptions(Options):
    samples: int = Field(8, ge=1, le=100_000)       # fewer than a single probe's: a study has many
    box: dict[str, float] | None = default_of(probe, "box")
    seed: int = Field(default_of(probe, "seed"), ge=0)
    t_end: float | None = Field(default_of(probe, "t_end"), gt=0)
    reach_tol: float = Field(default_of(probe, "reach_tol"), gt=0, lt=1)
    rtol: float = default_of(probe, "rtol")
    certificate: bool = default_of(probe, "certificate")


#: the scalar metrics of a probe in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "samples": ("int", "initial states"),
    "reached": ("int", "samples that reached the equilibrium"),
    "fraction_reached": ("float", "reached / samples [-]"),
    "failed": ("int", "samples whose run failed"),
    "rate_min": ("float", "smallest fitted rate [1/s]"),
    "rate_median": ("float", "median fitted rate [1/s]"),
    "rate_max": ("float", "largest fitted rate [1/s]"),
    "eig_rate": ("float", "linearization's slowest rate [1/s]"),
    "rate_over_eig": ("float", "median fitted rate / slowest rate [-]"),
    "overshoot_max": ("float", "largest peak / initial distance [-]"),
    "distance_end_max": ("float", "largest final scaled distance [-]"),
    "t_end": ("float", "length of each run [s]"),
    "certificate_passed": ("bool", "the certificate passed"),
    "assumption4": ("str", "Assumption 4 verdict"),
    "certificate_rate": ("float", "Theorem 2 rate over the box [1/s]"),
    "certificate_rate_at_equilibrium": ("float", "Theorem 2's fast-subsystem (boundary-layer) "
                                        "rate at the equilibrium [1/s]; not a rate of the "
                                        "whole loop"),
}


def study_point(case: Case, o: ProbeOptions) -> dict:
    """One study point: the probe's :meth:`Probe.metrics`."""
    return probe(case, samples=o.samples, box=o.box, seed=o.seed, t_end=o.t_end,
                 reach_tol=o.reach_tol, rtol=o.rtol, certificate=o.certificate).metrics()


def study_check(o: ProbeOptions, case: Case) -> None:
    check_box(o.box, "probe")


STUDY = StudyAnalysis("probe", 5, probe, "dcmg.probe", ProbeOptions, METRICS, study_point,
                      study_check)


@dataclass(eq=False)
class Probe:
    """Result of :func:`dcmg.probe`: random initial states around the equilibrium, simulated.

    ``distance[k, i]`` is sample k's scaled RMS distance from the equilibrium at ``t[i]`` (NaN after
    a failed run stopped); ``rate[k]`` its fitted exponential rate [1/s]; ``reached[k]`` whether
    its final distance is below ``reach_tol``. ``eig_rate`` is the linearization's slowest rate,
    ``certificate`` the case's :class:`Certificate` (None when not computed or not applicable).
    ``peaks[block][k]`` is sample k's largest deviation from the equilibrium in that state block
    over its run, in units of the states' scales (NaN for a failed run).

    Examples
    --------
    >>> import dcmg
    >>> pr = dcmg.probe(dcmg.load_case("tucci6"), samples=2, box={"I": 2.0, "V": 1.0})
    >>> bool((pr.overshoot >= 1.0).all())             # max distance over the initial distance
    True
    >>> m = pr.metrics()                              # the scalars a study records
    >>> m["samples"], m["fraction_reached"] == pr.fraction_reached
    (2, True)
    >>> len(pr.to_frame())                            # one row per sample
    2
    >>> sorted(pr.peaks)                              # the state blocks of tucci6's model
    ['I_E', 'I_G', 'V_N', 'psi', 'v_int']
    >>> sorted(p.name for p in pr.save("out/probe"))
    ['distance.csv', 'manifest.json', 'probe.json', 'probe.png', 'samples.csv']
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
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        import pandas as pd

        dist = pd.DataFrame(self.distance.T, index=pd.Index(self.t, name="t"),
                            columns=[f"sample{k}" for k in range(self.samples)])
        return [write_text(out / "probe.json", to_json(self.to_dict())),
                write_frame(self.to_frame(), out / "samples.csv"),
                write_frame(dist, out / "distance.csv"),
                *save_figures(self.plot(), out / "probe.png")]

    def plot(self):
        """Every sample's distance to the equilibrium against time, with the linearization's
        slowest rate drawn through the median tail."""
        from ..plotting import plot_probe

        return plot_probe(self)
