"""Theorem 2's conclusion tested empirically: the global-stability probe (:func:`dcmg.probe`) on
``paper4`` under Schemes 4, 5 and PI.

The paper's Theorem 2 concludes global exponential stability (G.E.S.) from Assumptions 1, 2 and 4,
and Sec. V-A says that Schemes 4 and 5 "may satisfy Assumption 4, thereby providing sufficient
conditions to guarantee G.E.S. for the considered DC microgrid". The certificate (Case Study 1)
checks the assumptions; this study checks the conclusion itself, as far as simulation can: random
initial states far from the equilibrium, each simulated for ten of the linearization's slowest time
constants (docs/studies.md, The global-stability probe). It is evidence, not a proof: a sample that
reaches the equilibrium shows that this start converges, and nothing about the starts not drawn.
"""

from __future__ import annotations

import numpy as np

from .. import probe
from ..analysis import DEFAULT_BOX
from .claims import REPRODUCED, Check, Claim, verdict_of_checks
from .context import Context

#: the schemes the paper's G.E.S. statement names, and the PI variant (reported, not counted)
SCHEMES = ("4", "5", "pi")
COUNTED = ("4", "5")
DAY = 86400.0


def compute(ctx: Context) -> dict:
    samples = 8 if ctx.quick else 16
    out = {"probes": {}, "samples": samples}
    for k, s in enumerate(SCHEMES):
        out["probes"][s] = probe(ctx.load("paper4", s), samples=samples, certificate=False)
        ctx.report("Theorem 2: global-stability probe", k + 1, len(SCHEMES))
    return out


def _scheme(s: str) -> str:
    return "PI" if s == "pi" else f"Scheme {s}"


def _peak(probes: dict, block: str) -> tuple[str, float]:
    """The scheme and value of the largest peak deviation of ``block`` over the samples."""
    vals = [(s, float(np.nanmax(p.peaks[block]))) for s, p in probes.items()
            if block in p.peaks and np.isfinite(p.peaks[block]).any()]
    return max(vals, key=lambda x: x[1]) if vals else ("", float("nan"))


def evidence(data: dict) -> str:
    """The probe's result in plain words (for the conclusion): how many starts reached the
    equilibrium, how slow the slowest mode is, and the largest overshoot, and in which states."""
    probes = data["probes"]
    n = sum(p.samples for p in probes.values())
    reached = sum(int(p.reached.sum()) for p in probes.values())
    slow_s, slow = min(((s, p.eig_rate) for s, p in probes.items()), key=lambda x: x[1])
    over_s, over = max(((s, float(np.nanmax(p.overshoot))) for s, p in probes.items()),
                       key=lambda x: x[1])
    v_s, v_peak = _peak(probes, "v")
    i_s, i_peak = _peak(probes, "I_G")
    box = DEFAULT_BOX
    lead = (f"every one of {n} random initial states" if reached == n else
            f"{reached} of {n} random initial states")
    verb = "reaches" if reached == n or reached == 1 else "reach"
    t_end = max(float(p.t[-1]) for p in probes.values())
    return (f"Empirically the global claim holds where it was probed: {lead} "
            f"({data['samples']} per scheme, {', '.join(map(_scheme, probes))}), drawn up to "
            f"{box['I']:g} rating from equilibrium in every current, {box['V']:g} V_n in every bus "
            f"voltage, {box['v']:g} D in v and {box['lambda']:g} p.u. in lambda and zeta, "
            f"{verb} the equilibrium. Convergence is slow: the slowest mode ({_scheme(slow_s)}) "
            f"decays at {slow:.2g} 1/s, a time constant of {1.0 / slow / DAY:.2g} days; each run "
            "lasts ten of its scheme's slowest time constants (at most 1e7 s; the longest here "
            f"{t_end:.2g} s). The largest overshoot of the scaled distance to the equilibrium is "
            f"{over:.3g} times its initial value ({_scheme(over_s)}): the inner integrators wind "
            f"up (v up to {v_peak:.3g} D from its equilibrium value, {_scheme(v_s)}; the DG "
            "voltages cannot leave their band, tanh bounds them), and the DG currents swing up to "
            f"{i_peak:.3g} ratings from equilibrium ({_scheme(i_s)}). This is evidence from "
            "sampled starts, not a proof.")


def claims(data: dict, ctx: Context) -> list[Claim]:
    probes = data["probes"]
    checks = []
    for s, p in probes.items():
        m = p.metrics()
        checks.append(Check(
            _scheme(s),
            f"{m['reached']}/{m['samples']} reached ({m['failed']} runs failed); slowest mode "
            f"{p.eig_rate:.3g} 1/s ({1.0 / p.eig_rate / DAY:.3g} days); fitted rate, median "
            f"{m['rate_median']:.3g} 1/s; largest overshoot {m['overshoot_max']:.3g}x the initial "
            "distance", bool(m["reached"] == m["samples"] and m["failed"] == 0),
            counts=s in COUNTED))
    verdict = verdict_of_checks(checks)
    n = data["samples"]
    return [Claim(
        "ges_probe", "GES", "Sec. V-A; Theorem 2",
        "Schemes 4 and 5: the considered DC microgrid is globally exponentially stable (the "
        "conclusion that Assumptions 1, 2 and 4 are to guarantee)",
        f"tested empirically, not proved: reproduced if, for Schemes 4 and 5, every one of {n} "
        "initial states drawn uniformly from a box around the normal-operation equilibrium "
        f"(+-{DEFAULT_BOX['I']:g} rating in every current, +-{DEFAULT_BOX['V']:g} V_n in every "
        f"bus voltage, +-{DEFAULT_BOX['v']:g} D in v, +-{DEFAULT_BOX['lambda']:g} in lambda and "
        "zeta) reaches it (scaled RMS distance below 1e-3 after ten of the linearization's "
        "slowest time constants); PI reported, not counted",
        "; ".join(f"{c.label}: {c.measured}" for c in checks), verdict, checks=checks,
        reason="" if verdict == REPRODUCED else "; ".join(
            f"{c.label}: {c.measured}" for c in checks if c.counts and not c.ok),
        finding="" if verdict == REPRODUCED else (
            "The global-stability probe found starts that do not reach the equilibrium: "
            + "; ".join(f"{c.label}: {c.measured}" for c in checks if c.counts and not c.ok)
            + "."),
        summary=evidence(data), key=True, study="GES")]
