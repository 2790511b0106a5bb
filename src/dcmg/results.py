"""Result objects: they carry data and offer ``.summary()``, ``.to_frame()``, ``.save()``, ``.plot()``.

Computing happens in the core (:mod:`dcmg.simulate`, :mod:`dcmg.analysis`); writing and drawing are
delegated to :mod:`dcmg.io` and :mod:`dcmg.plotting` (imported lazily).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from . import control as ctl
from . import metrics
from .case import Case
from .events import Window
from .model import Layout
from .operating import Operating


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
        n = self.case.network
        return Layout(n.n_dg, n.n_line, n.n_bus)

    @property
    def names(self) -> list[str]:
        return self.layout.names(self.case.network)

    def block(self, name: str) -> np.ndarray:
        """States of one block (``I_G``, ``I_E``, ``V_N``, ``v``, ``lambda``, ``zeta``), (T, size)."""
        return self.y[:, self.layout.slice(name)]

    @property
    def I_G(self) -> np.ndarray:
        return self.block("I_G")

    @property
    def V_N(self) -> np.ndarray:
        return self.block("V_N")

    @property
    def lam(self) -> np.ndarray:
        return self.block("lambda")

    @cached_property
    def dg_on(self) -> np.ndarray:
        """(T, n_dg) connection mask."""
        per_win = np.array([w.op.dg_on for w in self.windows])
        return per_win[self.window_index]

    @property
    def integration_error(self) -> np.ndarray:
        """``Lambda I_G - sigma(lambda)`` per DG, (T, n_dg)."""
        c, net = self.case.controller, self.case.network
        return self.I_G / net.I_rated - ctl.sigma(self.lam, c.K_I, c.D_I)

    def summary(self) -> dict:
        """Voltage containment, per-window sharing and consensus at the window ends, statistics."""
        c, net = self.case.controller, self.case.network
        ok, lo, hi = metrics.voltage_containment(self.u, self.dg_on, c.V_min, c.V_max)
        lay = self.layout
        wins = []
        for w, ye in zip(self.windows, self.window_end_states, strict=True):
            on = w.op.dg_on
            IG = ye[lay.I_G]
            err = IG / net.I_rated - ctl.sigma(ye[lay.lam], c.K_I, c.D_I)
            wins.append({
                "start": w.start, "end": w.end,
                "events": [e.describe() for e in w.events],
                "control_on": bool(w.op.control_on),
                "connected_dgs": [net.dgs[i] for i in np.flatnonzero(on)],
                "sharing_spread_end": metrics.sharing_spread(IG, net.I_rated, on),
                "lambda_spread_end": metrics.consensus_spread(ye[lay.lam], on),
                "max_abs_integration_error_end": float(np.max(np.abs(err[on]))),
                "saturated_end": [net.dgs[i] for i in np.flatnonzero(
                    on & metrics.saturated(ye[lay.v], c.v_pos, c.v_neg))],
            })
        return {
            "case": self.case.name, "scheme": self.case.variant, "source": self.case.source,
            "t_end": float(self.case.scenario.t_end),
            "voltage_containment": ok, "u_min": lo, "u_max": hi,
            "V_min": c.V_min, "V_max": c.V_max,
            "windows": wins,
            "lambda_star": float(c.lambda_star[0]) if np.any(c.B_lambda > 0) else None,
            "stats": dict(self.stats),
        }

    def to_frame(self):
        """pandas DataFrame indexed by time: DG voltages, integration errors and every state."""
        import pandas as pd

        net = self.case.network
        cols = {"window": self.window_index}
        for i, d in enumerate(net.dgs):
            cols[f"u[{d}]"] = self.u[:, i]
        err = self.integration_error
        for i, d in enumerate(net.dgs):
            cols[f"integration_error[{d}]"] = err[:, i]
        for k, nm in enumerate(self.names):
            cols[nm] = self.y[:, k]
        df = pd.DataFrame(cols, index=pd.Index(self.t, name="t"))
        return df

    def save(self, out: str | Path, fmt: str = "csv", figures: bool = True) -> list[Path]:
        """Write ``timeseries.<csv|parquet>``, ``summary.json`` and (optionally) the PNG panels."""
        from .io import save_trajectory

        return save_trajectory(self, Path(out), fmt=fmt, figures=figures)

    def plot(self, which: str = "all"):
        """Matplotlib figure of the paper's panels: DG voltages, DG currents, integration errors."""
        from .plotting import plot_trajectory

        return plot_trajectory(self, which=which)


@dataclass(eq=False)
class Equilibrium:
    """An equilibrium of the closed loop for one operating state.

    ``residual`` is the max abs of the right-hand side at ``y`` (SI units per second);
    ``sigma_min`` the smallest singular value of the scaled Jacobian relative to the largest.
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

    @cached_property
    def layout(self) -> Layout:
        n = self.case.network
        return Layout(n.n_dg, n.n_line, n.n_bus)

    def block(self, name: str) -> np.ndarray:
        return self.y[self.layout.slice(name)]

    @property
    def u(self) -> np.ndarray:
        from .model import Model

        return Model(self.case.network, self.case.controller, self.op).u(self.y)

    @property
    def saturated(self) -> np.ndarray:
        c = self.case.controller
        return self.op.dg_on & metrics.saturated(self.block("v"), c.v_pos, c.v_neg)

    @property
    def sharing_spread(self) -> float:
        return metrics.sharing_spread(self.block("I_G"), self.case.network.I_rated, self.op.dg_on)

    @property
    def lambda_spread(self) -> float:
        return metrics.consensus_spread(self.block("lambda"), self.op.dg_on)

    @property
    def voltage_ok(self) -> bool:
        c = self.case.controller
        u = self.u[self.op.dg_on]
        return bool(np.all((u >= c.V_min) & (u <= c.V_max)))

    def to_dict(self) -> dict:
        """The JSON form (lists in SI units)."""
        net = self.case.network
        lay = self.layout
        y = self.y
        return {
            "case": self.case.name, "scheme": self.case.variant,
            "connected_dgs": [net.dgs[i] for i in np.flatnonzero(self.op.dg_on)],
            "dgs": list(net.dgs), "lines": list(net.lines), "buses": list(net.buses),
            "lambda": y[lay.lam].tolist(), "zeta": y[lay.zeta].tolist(), "v": y[lay.v].tolist(),
            "u": self.u.tolist(), "I_G": y[lay.I_G].tolist(), "I_E": y[lay.I_E].tolist(),
            "V_N": y[lay.V_N].tolist(),
            "I_G_pu": (y[lay.I_G] / net.I_rated).tolist(),
            "residual": self.residual, "residual_scaled": self.residual_scaled,
            "sharing_spread": self.sharing_spread, "lambda_spread": self.lambda_spread,
            "saturated": self.saturated.tolist(), "voltage_ok": self.voltage_ok,
            "unique": True, "sigma_min_rel": self.sigma_min, "conditioning": self.conditioning,
            "solver": {"method": self.method, "nfev": self.nfev},
            "lambda_star": (float(self.case.controller.lambda_star[0])
                            if np.any(self.case.controller.B_lambda > 0) else None),
        }

    def to_frame(self):
        """Per-DG table: connection, current (A and p.u.), u, v, lambda, zeta, saturation."""
        import pandas as pd

        net, lay, y = self.case.network, self.layout, self.y
        return pd.DataFrame({
            "connected": self.op.dg_on, "I_G": y[lay.I_G], "I_G_pu": y[lay.I_G] / net.I_rated,
            "u": self.u, "v": y[lay.v], "lambda": y[lay.lam], "zeta": y[lay.zeta],
            "saturated": self.saturated,
        }, index=pd.Index(net.dgs, name="dg"))

    def save(self, out: str | Path) -> list[Path]:
        """Write ``equilibrium.json`` and ``equilibrium.csv`` into ``out``."""
        from .io import save_equilibrium

        return save_equilibrium(self, Path(out))

    def plot(self):
        """Bar chart of per-unit DG currents and DG voltages."""
        from .plotting import plot_equilibrium

        return plot_equilibrium(self)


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

    @property
    def passed(self) -> bool:
        return bool(self.assumption1["passed"] and self.assumption2["passed"]
                    and self.assumption4["passed"])

    def to_dict(self) -> dict:
        a1 = {k: v for k, v in self.assumption1.items()}
        return {"case": self.case.name, "scheme": self.case.variant, "dgs": self.dgs,
                "lambda_equilibrium": self.lam_eq.tolist(),
                "assumption1": a1, "assumption2": self.assumption2,
                "assumption4": self.assumption4, "bounds": self.bounds, "passed": self.passed}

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
        from .io import save_certificate

        return save_certificate(self, Path(out))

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
                "scheme": s, "assumption4": "holds" if a4["passed"] else "fails",
                "min_eig": a4["min_eig"], "diag_dominance_margin": a4["diag_dominance_margin"],
                "witness_lambda": a4["witness_lambda"], "not_converged": a4["not_converged"],
                "consensus_min_eig": a4["sets"]["consensus"].get("min_eig"),
                "assumption2": "holds" if a2["passed"] else "fails", "epsilon_s": a2["epsilon_s"],
                "epsilon_at_equilibrium_s": a2["epsilon_at_equilibrium_s"],
                "paper_assumption4": meta.get("paper_assumption4"),
                "agreement": _agreement(a4["passed"], meta.get("paper_assumption4")),
                "paper_says": meta.get("paper_says"),
            })
        return pd.DataFrame(rows).set_index("scheme")

    def to_dict(self) -> dict:
        return {"schemes": {s: c.to_dict() for s, c in self.certificates.items()},
                "table": self.to_frame().reset_index().to_dict(orient="records")}

    def plot(self):
        """One panel per scheme: entries of dM/dlambda|sym on the consensus line."""
        import matplotlib.pyplot as plt

        n = len(self.certificates)
        fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), squeeze=False)
        for ax, c in zip(axes[0], self.certificates.values(), strict=True):
            c.plot(ax=ax)
        fig.tight_layout()
        return fig

    def save(self, out: str | Path) -> list[Path]:
        from .io import save_case_study_1

        return save_case_study_1(self, Path(out))
