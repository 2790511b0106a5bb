"""Small-signal analysis: linearization at an equilibrium, modes, participation factors, sweeps.

The linear model is the analytic Jacobian at the equilibrium with the held states of disconnected
units removed. Modes come from ``scipy.linalg.eig`` with left and right eigenvectors, normalized so
that ``w_i^H v_i = 1``; the participation factor of state k in mode i is ``p_ki = v_ki conj(w_ki)``
(Perez-Arriaga et al. 1982), the sensitivity of eigenvalue i to the k-th diagonal entry of A. The
complex factors of a mode sum to one; dcmg reports their magnitudes normalized to sum to one.

Sweeps re-solve the equilibrium by continuation: each point starts from the previous equilibrium and
skips the Newton solve when that state already satisfies the new model to tolerance (time constants
such as tau_p do not move the equilibrium).

A *frozen-state* linearization (``state_at=T``) takes the simulated state at time T instead of an
equilibrium: the Jacobian there describes the local dynamics around a slowly drifting state (a DG
wound up into saturation unwinds over ``tau / (alpha + B_v)``), and its eigenvalues are not a
small-signal stability verdict. The drift ``max |dy/dt|`` is reported in place of the equilibrium
residual; a sweep keeps that state and changes only the parameter in the Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.linalg as sla
from pydantic import Field

from ..arguments import Callback, Items, Real, Reals, Text, checked
from ..controllers.registry import CONTROLLERS, PARAMS, sweepable
from ..errors import InputError
from ..io import atomic_write, save, save_figures, to_json, write_frame, write_npz, write_text
from ..model import Layout, Model, events
from ..model.case import Case, case_rule
from ..model.operating import Operating
from ..steady import (
    ScaledSystem,
    check_steady_state,
    equilibrium_of,
    solve_equilibrium,
    with_lambda_star,
)
from ..threads import dense_threads
from .protocol import Options, StudyAnalysis


def operating_state(case: Case, operating_point: str = "normal", at: float | None = None) -> Operating:
    """``normal`` operation, a named operating point of the case, or the scenario at time ``at``."""
    if at is not None:
        try:
            return events.operating_at(case, at)
        except ValueError as e:
            raise InputError(f"{case.source}: at = {at!r}: {e}") from None
    if operating_point == "normal":
        return events.normal_operation(case)
    if operating_point not in case.operating_points:
        known = ", ".join(["normal", *case.operating_points])
        raise InputError(f"{case.source}: unknown operating point {operating_point!r} (known: {known})")
    return events.operating_point(case, case.operating_points[operating_point]["disconnect"])


def simulated_state(case: Case, t: float) -> tuple[np.ndarray, Operating]:
    """The simulated state of ``case`` at time ``t`` and the operating state of its event window."""
    from ..simulate import simulate

    if not (np.isfinite(t) and 0 < t <= case.scenario.t_end):
        raise InputError(f"{case.source}: state_at = {t!r}: must be in (0, {case.scenario.t_end:g}] s")
    tr = simulate(case, t_end=t, t_eval=np.array([t]))
    return tr.y[-1], events.window_at(case, t).op


def linear_model(model: Model, y: np.ndarray) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Dense A (held states removed), the state names, and the kept-state mask."""
    keep = ~model.held
    A = model.jac(0.0, y).toarray()[np.ix_(keep, keep)]
    names = [n for n, k in zip(model.layout.names(model.net, model.ctrl), keep, strict=True) if k]
    return A, names, keep


def modes_of(A: np.ndarray):
    """Eigenvalues (sorted by decreasing real part), right and left eigenvectors (w_i^H v_i = 1)
    and the complex participation factors (n_states x n_modes)."""
    lam, W, V = sla.eig(A, left=True, right=True)
    order = np.lexsort((-np.abs(lam.imag), -lam.real))
    lam, W, V = lam[order], W[:, order], V[:, order]
    s = np.einsum("ki,ki->i", W.conj(), V)
    W = W / s.conj()
    P = V * W.conj()
    return lam, V, W, P


def _frozen_label(t: float) -> str:
    return f"state at t = {t:.10g} s (not an equilibrium)"


@checked(case=case_rule(), operating_point=Text(), at=Real(0.0, 1e7, none=True, unit="s"),
         state_at=Real(0.0, 1e7, lo_open=True, none=True, unit="s"))
@dense_threads
def eig(case: Case, operating_point: str = "normal", at: float | None = None,
        state_at: float | None = None):
    """Linearize ``case`` at its equilibrium (normal operation, a named operating point, or the
    scenario's operating state at ``at``), or at its simulated state at time ``state_at``
    (frozen-state linearization, not an equilibrium), and compute its modes.

    Returns
    -------
    EigenResult
        ``residual`` is the max abs of the right-hand side at the linearization state (the drift,
        for a frozen state); ``equilibrium`` says whether that state is an equilibrium.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> er = dcmg.eig(case)
    >>> er.stable, er.A.shape                       # 25 states: 4 DGs x 4, 5 lines, 4 buses
    (True, (25, 25))
    >>> out = dcmg.eig(case, operating_point="outage")   # DG1 out: its 4 held states removed
    >>> len(er.names) - len(out.names)
    4
    >>> frozen = dcmg.eig(case, state_at=20.0)      # at the simulated state at 20 s
    >>> frozen.equilibrium
    False
    """

    case = with_lambda_star(case)
    if state_at is not None:
        if at is not None or operating_point != "normal":
            raise InputError(f"{case.source}: state_at takes neither at nor operating_point")
        y, op = simulated_state(case, state_at)
        m = Model(case.network, case.controller, op)
        residual = float(np.max(np.abs(m.rhs(0.0, y)[~m.held])))
        label = _frozen_label(state_at)
    else:
        op = operating_state(case, operating_point, at)
        m = Model(case.network, case.controller, op)
        sol = equilibrium_of(m)
        y, residual = sol["y"], sol["residual"]
        label = operating_point if at is None else f"t = {at:g} s"
    A, names, keep = linear_model(m, y)
    lam, V, W, P = modes_of(A)
    return EigenResult(case=case, op=op, operating_point=label, y=y, A=A, names=names,
                       eigenvalues=lam, right=V, left=W, participation_complex=P,
                       residual=residual, keep=keep, equilibrium=state_at is None,
                       B=_input_matrix(m, keep), input_names=[f"I_cte[{b}]" for b in m.net.buses],
                       conserved=len(m.invariants))


def _input_matrix(model: Model, keep: np.ndarray) -> np.ndarray:
    """d(rhs)/d(I_cte per bus): the load-current disturbance inputs (-1/C on the bus rows)."""
    lay, net, op = model.layout, model.net, model.op
    B = np.zeros((lay.n, net.n_bus))
    k = np.arange(net.n_bus)
    B[lay.V_N.start + k, k] = -(op.bus_on / net.C)
    return B[keep]


def _fast_paths(case: Case, paths: list[str], values: np.ndarray):
    """For sweeps of simple controller fields: validate the range's ends through the case builder
    (the rules are bounds, so the values in between pass too) and return a cheap setter."""
    direct = sweepable()
    fields = [p.split(".", 1)[1] for p in paths if p in direct]
    if len(fields) != len(paths) or not values.size:
        return None
    for v in (values.min(), values.max()):
        case.with_overrides({p: float(v) for p in paths})
    n = case.network.n_dg

    def setter(val):
        kw = {f: (np.full(n, float(val)) if PARAMS[f].per_dg else float(val)) for f in fields}
        return case.replace(controller=case.controller.replace(**kw))

    return setter


@checked(case=case_rule(), path=Text(), values=Reals(max_len=100_000),
         tie=Items(Text(), max_len=1000), operating_point=Text(), at=Real(0.0, 1e7, none=True, unit="s"),
         tol=Real(0.0, 1e-2, lo_open=True), progress=Callback(),
         state_at=Real(0.0, 1e7, lo_open=True, none=True, unit="s"))
@dense_threads
def sweep(case: Case, path: str, values, tie: tuple[str, ...] | list[str] = (),
          operating_point: str = "normal", at: float | None = None, tol: float = 1e-9,
          progress=None, state_at: float | None = None):
    """Eigenvalues along a parameter sweep.

    Parameters
    ----------
    case : Case
    path : str
        Dotted parameter path (any ``--set`` path), e.g. ``controller.tau_p``.
    values : array
        Values of the parameter.
    tie : list of str
        Further paths set to the same value at every point (e.g. ``controller.tau_d``).
    operating_point, at, state_at
        As in :func:`eig`; with ``state_at`` the simulated state of the unswept case at that time
        is kept at every point and only the Jacobian changes with the parameter.
    progress : callable, optional
        ``progress(k, n)`` after each point.

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> sw = dcmg.sweep(case, "controller.tau_p", [1.0, 10.0, 100.0], tie=["controller.tau_d"])
    >>> sw.paths
    ['controller.tau_p', 'controller.tau_d']
    >>> sw.eigenvalues.shape, sw.max_real.shape     # (points, states), one per point
    ((3, 25), (3,))
    >>> bool(sw.stable.all() == (sw.max_real < 0).all())
    True
    """

    if not isinstance(path, str):
        raise InputError(f"sweep: path = {path!r}: must be a dotted parameter path")
    try:
        values = np.asarray(values, float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{case.source}: sweep values = {values!r:.60}: must be numbers") from None
    if not values.size or not np.all(np.isfinite(values)):
        raise InputError(f"{case.source}: sweep values: need at least one, all finite")
    paths = [path, *tie]
    fast = _fast_paths(case, paths, values)
    eigs, maxr, lams, zetas, res, newton = [], [], [], [], [], []
    y_prev = None
    frozen = None
    if state_at is not None:
        if at is not None or operating_point != "normal":
            raise InputError(f"{case.source}: state_at takes neither at nor operating_point")
        frozen = simulated_state(with_lambda_star(case), state_at)
    for k, val in enumerate(values):
        ck = fast(val) if fast else case.with_overrides({p: float(val) for p in paths})
        ck = with_lambda_star(ck)
        op = frozen[1] if frozen else operating_state(ck, operating_point, at)
        m = Model(ck.network, ck.controller, op)
        solved = False
        if frozen is not None:
            y = frozen[0]
            r = float(np.max(np.abs(m.rhs(0.0, y)[~m.held])))
            solved = True
        elif y_prev is not None:
            sysm = ScaledSystem(m)
            F = sysm.fun(sysm.z_of_state(y_prev))
            if F.size == 0 or np.max(np.abs(F)) <= tol:
                y, r = y_prev, float(np.max(np.abs(m.rhs(0.0, y_prev)[~m.held])))
                solved = True
        if not solved:
            sol = (equilibrium_of(m, tol=tol) if y_prev is None else
                   solve_equilibrium(m, y0=y_prev, tol=tol, check_unique=False))
            check_steady_state(m, sol["y"])
            y, r = sol["y"], sol["residual"]
        newton.append(not solved)
        A, names, _ = linear_model(m, y)
        ev = np.linalg.eigvals(A)
        ev = ev[np.lexsort((-np.abs(ev.imag), -ev.real))]
        eigs.append(ev)
        # the conserved sums' exact zero modes do not decide stability (EigenResult.stable)
        rest = np.delete(ev, np.argsort(np.abs(ev))[:len(m.invariants)])
        maxr.append(float(rest.real.max()))
        lams.append(m.layout.state(y, "lambda").copy())
        zetas.append(m.layout.state(y, "zeta").copy())
        res.append(r)
        y_prev = y
        if progress is not None:
            progress(k + 1, values.size)
    return SweepResult(case=case, paths=paths, values=values, eigenvalues=np.array(eigs),
                       max_real=np.array(maxr), lam=np.array(lams), zeta=np.array(zetas),
                       residual=np.array(res), newton=np.array(newton),
                       operating_point=(_frozen_label(state_at) if state_at is not None else
                                        operating_point if at is None else f"t = {at:g} s"))


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class EigOptions(Options):
    operating_point: str = "normal"
    at: float | None = Field(None, ge=0)


#: the scalar metrics of an eigen-analysis in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "max_real": ("float", "largest real part of the modes [1/s] (conserved sums left out)"),
    "stable": ("bool", "every mode decays"),
    "slowest_time_constant_s": ("float", "-1 / max_real [s]"),
    "min_damping": ("float", "smallest damping ratio of the oscillatory modes (1 if none) [-]"),
    "least_damped_freq_hz": ("float", "frequency of the least damped mode [Hz]"),
    "n_states": ("int", "states of the linearization"),
}


def study_point(case: Case, o: EigOptions) -> dict:
    """One study point: the rightmost and least damped modes as :data:`METRICS`."""
    e = eig(case, operating_point=o.operating_point, at=o.at)
    ld = e.least_damped
    mr = e.max_real
    return {"max_real": mr, "stable": e.stable,
            "slowest_time_constant_s": -1.0 / mr if mr < 0 else float("inf"),
            "min_damping": float(e.damping[ld]) if ld is not None else 1.0,
            "least_damped_freq_hz": float(e.freq_hz[ld]) if ld is not None else 0.0,
            "n_states": len(e.names)}


def study_check(o: EigOptions, case: Case) -> None:
    operating_state(case, o.operating_point, o.at)


STUDY = StudyAnalysis("eig", 3, eig, "dcmg.eig", EigOptions, METRICS, study_point, study_check)


@dataclass(eq=False)
class EigenResult:
    """Linearization of a case at an equilibrium and its modes (held states removed).

    ``A`` is the state matrix over ``names``; ``right``/``left`` the eigenvectors (``w_i^H v_i = 1``);
    ``participation_complex[k, i] = v_ki conj(w_ki)``; ``B`` maps the per-bus constant-current loads
    (``input_names``) into the states.

    Examples
    --------
    >>> import dcmg
    >>> import numpy as np
    >>> er = dcmg.eig(dcmg.load_case("paper4", scheme="4"))
    >>> bool(np.allclose(np.sort_complex(np.linalg.eigvals(er.A)), np.sort_complex(er.eigenvalues)))
    True
    >>> bool(np.allclose(er.participation_complex.sum(axis=0), 1.0))   # w_i^H v_i = 1
    True
    >>> er.B.shape, er.input_names[:2]
    ((25, 4), ['I_cte[B1]', 'I_cte[B2]'])
    >>> sorted(er.modes()[er.slowest])              # the slowest mode, its top participations
    ['damping', 'freq_hz', 'im', 'participation', 're']
    >>> sorted(p.name for p in er.save("out/eig"))
    ['eigen.json', 'eigenvalues.png', 'linear_model.mat', 'linear_model.npz', 'manifest.json',
     'modes.csv', 'participation.csv']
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
        """The controller states at the equilibrium, per state name and DG, for the DGs whose
        controller has that state (lambda and zeta: the paper's Table "Equilibrium")."""
        lay = Layout.of(self.case.network, self.case.controller)
        dgs, types = self.case.network.dgs, self.case.controller.types
        return {b: {d: v for d, v, t in zip(dgs, lay.state(self.y, b).tolist(), types, strict=True)
                    if b in CONTROLLERS[t].state_names}
                for b in lay.states}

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
            from ..errors import InputError

            raise InputError("to_statespace needs python-control: pip install 'dcmg[control]'") from None
        n = len(self.names)
        return control.ss(self.A, self.B, np.eye(n), np.zeros((n, self.B.shape[1])),
                          states=list(self.names), inputs=list(self.input_names),
                          outputs=list(self.names))

    def save(self, out: str | Path) -> list[Path]:
        """``eigen.json``, ``modes.csv``, ``participation.csv``, ``linear_model.npz`` and ``.mat``,
        ``eigenvalues.png``."""
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        import scipy.io

        data = {"A": self.A, "B": self.B, "states": np.array(self.names, dtype=object),
                "inputs": np.array(self.input_names, dtype=object),
                "eigenvalues": self.eigenvalues}
        return [write_text(out / "eigen.json", to_json(self.to_dict())),
                write_frame(self.to_frame(), out / "modes.csv"),
                write_frame(self.participation_frame(), out / "participation.csv"),
                write_npz(out / "linear_model.npz", data),
                atomic_write(out / "linear_model.mat", lambda p: scipy.io.savemat(p, data)),
                *save_figures(self.plot(), out / "eigenvalues.png")]

    def plot(self, zoom: float | None = None):
        """Eigenvalue map: all modes and a zoom near the imaginary axis (half-width ``zoom``)."""
        from ..plotting import plot_eigen

        return plot_eigen(self, zoom=zoom)


@dataclass(eq=False)
class SweepResult:
    """Eigenvalues along a parameter sweep (``paths`` all set to each of ``values``).

    Examples
    --------
    >>> import dcmg
    >>> sw = dcmg.sweep(dcmg.load_case("paper4", scheme="4"), "controller.tau_p", [1.0, 10.0])
    >>> sw.values.tolist(), sw.stable.shape
    ([1.0, 10.0], (2,))
    >>> df = sw.to_frame()                          # long: one row per point and mode
    >>> list(df.columns), len(df) == sw.eigenvalues.size
    (['value', 'mode', 're', 'im'], True)
    >>> sorted(p.name for p in sw.save("out/sweep"))
    ['manifest.json', 'sweep.csv', 'sweep.json', 'sweep_loci.pdf', 'sweep_loci.png']
    >>> fig = sw.plot()                             # the eigenvalue loci (matplotlib)
    """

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

    def save(self, out: str | Path, interactive: bool = False) -> list[Path]:
        """``sweep.json``, ``sweep.csv``, the loci ``sweep_loci.png`` (and ``.pdf``) and
        (``interactive``) ``sweep_loci.html``."""
        return save(out, lambda d: self.write(d, interactive=interactive))

    def write(self, out: Path, interactive: bool = False) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        paths = [write_text(out / "sweep.json", to_json(self.to_dict())),
                 write_frame(self.to_frame().set_index("value"), out / "sweep.csv"),
                 *save_figures(self.plot(), out / "sweep_loci.png", out / "sweep_loci.pdf")]
        if interactive:
            from ..plotting import write_page

            paths.append(write_page(out / "sweep_loci.html", [self.plot(interactive=True)],
                                    f"dcmg eig --sweep: {self.case.label}",
                                    f"{self.values.size} points x {self.eigenvalues.shape[1]} "
                                    "modes; hover a mode for its value of the swept parameter."))
        return paths

    def plot(self, zoom: float | None = None, interactive: bool = False):
        """Eigenvalue loci coloured by the swept value: full view and a zoom near the imaginary
        axis; a plotly figure with ``interactive``."""
        if interactive:
            from ..plotting import sweep_figure

            return sweep_figure(self, zoom=zoom)
        from ..plotting import plot_sweep

        return plot_sweep(self, zoom=zoom)
