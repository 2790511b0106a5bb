"""How a reproduction run builds its cases: dcmg's completion of the paper, or an alternative one.

The paper leaves some choices open (docs/model.md lists dcmg's completion). An
:class:`Alternative` changes one of them; :func:`alternatives` lists the plausible ones that the
assumption-sensitivity analysis reruns every unreproduced claim under (docs/reproduce.md says why
each is plausible). A :class:`Context` carries the alternative (or none), the run's settings and the
progress callback to the case studies.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field

from .. import Case
from ..casefile import build_case, load_case
from ..cases import builtin_raw

#: certificate settings: the full run, and the coarse one of --quick and of the sensitivity screening
CERT_FULL = {"points": 201, "samples": 2000, "maxiter": 60}
CERT_QUICK = {"points": 41, "samples": 300, "maxiter": 15}
#: the first pass of a sensitivity rerun: the line, the sweeps and the baseline's witness only
CERT_SCREEN = {"points": 41, "samples": 0, "search": False}
CERT_BOX = (-2.0, 2.0)
SEED = 0


@dataclass(frozen=True)
class Alternative:
    """One alternative completion of a choice the paper leaves open.

    ``overrides`` maps a built-in case name to dotted-path overrides (as ``--set``);
    ``drop_activation`` removes the activation event (control running from t = 0); ``fig3_set``
    reads the paper's Fig. 3 on another lambda set (a reading, not a model change).
    """

    id: str
    choice: str
    value: str
    source: str
    studies: tuple[str, ...]
    overrides: dict = field(default_factory=dict)
    drop_activation: bool = False
    fig3_set: str | None = None

    @property
    def changes_model(self) -> bool:
        return bool(self.overrides) or self.drop_activation

    @property
    def start_only(self) -> bool:
        """Changes only how a simulation starts (no equilibrium, certificate or eigenvalue)."""
        start = {"scenario.lambda0", "scenario.start"}
        return self.drop_activation or all(set(o) <= start for o in self.overrides.values()) \
            and bool(self.overrides)

    def applies_to(self, study: str, case: str) -> bool:
        return study in self.studies and (not self.overrides or case in self.overrides
                                          or self.drop_activation)


def alternatives() -> list[Alternative]:
    """The alternative completions the sensitivity analysis tries (docs/reproduce.md)."""
    v_tol = {c: load_case(c).controller.v_tol for c in ("paper4", "ieee33")}
    sims = ("CS2", "CS4")
    allcs = ("CS1", "CS2", "CS3", "CS4")
    paper4 = ("CS1", "CS2", "CS3")
    both = ("paper4", "ieee33")
    return [
        Alternative("lambda0=eq", "controller states at activation",
                    "lambda, zeta at their equilibrium values",
                    "a controller that has been running (the paper does not describe the states at "
                    "activation)", sims,
                    {c: {"scenario.lambda0": "equilibrium"} for c in both}),
        Alternative("running from t=0", "controller states at activation",
                    "control running from t = 0: no activation, the run starts at the closed "
                    "loop's normal-operation equilibrium",
                    "the paper's Table II lists an activation, but its text for the IEEE 33-bus "
                    "case mentions none, and neither says what the states start from", sims,
                    {c: {"scenario.start": "equilibrium"} for c in both}, drop_activation=True),
        Alternative("phi=0.85", "phi (set-point range)", "phi = 0.85 (sigma in [0.15, 1.85] p.u.)",
                    "the paper gives no value; a narrower range that still holds the lightest "
                    "load of the case studies (0.21 p.u. of the ratings under Scheme 3)", allcs,
                    {c: {"controller.phi": 0.85} for c in both}),
        Alternative("phi=1.5", "phi (set-point range)", "phi = 1.5 (sigma in [-0.5, 2.5] p.u.)",
                    "the paper gives no value; a wider range (bidirectional converters)", allcs,
                    {c: {"controller.phi": 1.5} for c in both}),
        Alternative("v_tol/10", "v_tol (leakage knee)", "v_tol ten times smaller (0.01 V at 48 V)",
                    "the paper gives no value; a knee closer to the band edge", allcs,
                    {c: {"controller.v_tol": v_tol[c] / 10} for c in both}),
        Alternative("v_tol*5", "v_tol (leakage knee)", "v_tol five times larger (0.5 V at 48 V)",
                    "the paper gives no value; 1 % of V_n", allcs,
                    {c: {"controller.v_tol": v_tol[c] * 5} for c in both}),
        Alternative("K_v=1", "K_v (integrator gain)", "K_v = 1 (V* read in p.u.)",
                    "the paper writes K_v = col(V*) in a model whose currents are in p.u.", allcs,
                    {c: {"controller.K_v": 1.0} for c in both}),
        Alternative("L5=B2-B4", "4-DG line topology (figure missing)",
                    "ring with chord B2-B4 instead of B1-B3",
                    "the other chord of the ring: same five lines of Table I", paper4,
                    {"paper4": {"line.L5.from": "B2", "line.L5.to": "B4"}}),
        Alternative("two chords", "4-DG line topology (figure missing)",
                    "path B1-B2-B3-B4 with both chords (no B4-B1 line)",
                    "another mesh of the table's five lines on four buses (the figure that fixes "
                    "it is missing)", paper4,
                    {"paper4": {"line.L4.from": "B1", "line.L4.to": "B3", "line.L5.from": "B2",
                                "line.L5.to": "B4"}}),
        Alternative("Fig3 sweeps", "the lambda range of Fig. 3",
                    "one-DG sweeps around the equilibrium instead of the consensus line",
                    "the paper plots 'over a range of lambda-values' without saying which",
                    ("CS1",), fig3_set="sweeps"),
    ]


@dataclass
class Context:
    """Settings of one pass over the case studies.

    ``screening`` marks a sensitivity rerun: :meth:`certificate` evaluates the line, the sweeps
    and the baseline's witness first (``witnesses``: ``"case/scheme"`` -> lambda), and only when
    Assumption 4 holds there runs the search, on the coarse grid, confirmed on the full grid unless
    ``quick``; ``schemes`` limits Case Study 1 to the schemes the rerun needs, ``need`` to the
    claims it needs.
    """

    quick: bool = False
    alternative: Alternative | None = None
    progress: Callable[[str, float, float], None] | None = None
    screening: bool = False
    witnesses: dict = field(default_factory=dict)
    schemes: tuple[str, ...] | None = None
    #: the claims a rerun needs (None: all); lets a study skip computations no target uses
    need: frozenset | None = None

    def load(self, name: str, scheme: str | None = None, extra: dict | None = None) -> Case:
        """A built-in case under this context's completion (``extra``: more overrides)."""
        raw = copy.deepcopy(builtin_raw(name))
        alt = self.alternative
        overrides = {}
        if alt is not None:
            if alt.drop_activation:
                raw["event"] = [e for e in raw.get("event", []) if e.get("action") != "activate"]
            overrides = dict(alt.overrides.get(name, {}))
        return build_case(raw, name, scheme, {**overrides, **(extra or {})})

    def report(self, task: str, done: float, total: float) -> None:
        if self.progress is not None:
            self.progress(task, done, total)

    @property
    def fig3_set(self) -> str:
        a = self.alternative
        return a.fig3_set if a is not None and a.fig3_set else "consensus"

    @property
    def cert_settings(self) -> dict:
        return CERT_QUICK if (self.quick or self.screening) else CERT_FULL

    def certificate(self, case: Case, key: str, task: str):
        """The certificate of ``case`` under this context's settings (see the class docstring)."""
        import numpy as np

        from .. import certify

        box = {"lambda_min": CERT_BOX[0], "lambda_max": CERT_BOX[1], "seed": SEED}

        def cb(d, t):
            self.report(task, d, t)

        if not self.screening:
            return certify(case, **box, **self.cert_settings, progress=cb)
        w = self.witnesses.get(key)
        inc = None if w is None else np.asarray(w)[None]
        cert = certify(case, **box, **CERT_SCREEN, include=inc, progress=cb)
        if cert.assumption4["passed"]:
            cert = certify(case, **box, **CERT_QUICK, include=inc, progress=cb)
        if cert.assumption4["passed"] and not self.quick:
            cert = certify(case, **box, **CERT_FULL, include=inc, progress=cb)
        return cert
