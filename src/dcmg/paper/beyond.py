"""Beyond the paper: constant-power loads and converters with inner loops, the future work of its
conclusion (docs/beyond.md).

The paper's results rest on linear loads and zero-order converters. On ``paper4``, for Schemes 4,
5 and PI:

- a growing share of every load becomes constant power at the same demand at V_n
  (:func:`dcmg.cpl_sweep`): where small-signal stability is lost (by bisection, checked by nudged
  simulations), the loadability limit, and whether containment and sharing survive the paper's
  event scenario;
- every DG gets the averaged buck converter with inner loops (:func:`dcmg.converter_sweep`): the
  fast subsystem's slowest time constant against the voltage-loop bandwidth (Assumption 2's
  epsilon), the bandwidth below which the inner loops set it, the scenario with either model, and
  the constant-power stability limit with the converters;
- the communication links as they really are (:mod:`dcmg.components.links`): the delay margin of every
  link delayed alike (:func:`dcmg.delay_margin`, also on ieee33), and the scenario with every link
  sampled at 10 Hz and losing a growing share of its packets.

The paper makes no claim here, so the section reports measurements and no verdicts.
"""

from __future__ import annotations

import numpy as np

from .. import converter_sweep, cpl_sweep, delay_margin, simulate, stability_limit, with_converter
from .context import Context

SCHEMES = ("4", "5", "pi")
#: the largest common link delay searched [s]
DELAY_MAX = 10.0
#: the links' sampling period in the packet-loss runs [s], and the loss probabilities
PERIOD = 0.1
LOSSES = (0.0, 0.5, 0.9)


def compute(ctx: Context) -> dict:
    shares = np.linspace(0.0, 1.0, 3 if ctx.quick else 5)
    out = {"sweeps": {}, "shares": shares, "converters": {}, "cpl_limit_with_converters": {}}
    for k, s in enumerate(SCHEMES):
        out["sweeps"][s] = cpl_sweep(ctx.load("paper4", s), shares)
        ctx.report("Beyond the paper: constant-power share sweep", k + 1, len(SCHEMES))
    f_v = np.unique(np.append(np.geomspace(0.01, 300.0, 7 if ctx.quick else 16), 100.0))
    for k, s in enumerate(SCHEMES):
        case = ctx.load("paper4", s)
        out["converters"][s] = converter_sweep(case, f_v)
        out["cpl_limit_with_converters"][s] = stability_limit(with_converter(case))
        ctx.report("Beyond the paper: averaged converters", k + 1, len(SCHEMES))
    out["delay_margins"], out["loss"] = {}, []
    cases = [("paper4", s) for s in SCHEMES] + [("ieee33", None)]
    if not ctx.quick:                # a faster dual channel: where a finite margin appears
        cases.append(("paper4", "4", {"controller.tau_d": 0.2}))
    for k, item in enumerate(cases):
        name, s = item[0], item[1]
        case = ctx.load(name, s) if len(item) == 2 else ctx.load(name, s).with_overrides(item[2])
        label = f"{name}" + (f" Scheme {s}" if s else "") + (", tau_d = 0.2 s" if len(item) > 2
                                                              else "")
        out["delay_margins"][label] = delay_margin(case, d_max=DELAY_MAX,
                                                   points=10 if ctx.quick else 16)
        ctx.report("Beyond the paper: delay margins", k + 1, len(cases))
    losses = (0.0, 0.9) if ctx.quick else LOSSES
    lossy = [("paper4", s) for s in SCHEMES] + ([] if ctx.quick else [("ieee33", None)])
    for k, (name, s) in enumerate(lossy):
        base = ctx.load(name, s)
        for p in losses:
            c = base.with_overrides({"communication.period": PERIOD,
                                     "communication.loss": p, "communication.seed": 1})
            tr = simulate(c)
            sm = tr.summary()
            ends = [w for w in sm["windows"] if w["control_on"]]
            out["loss"].append({
                "case": name + (f" Scheme {s}" if s else ""), "loss": p,
                "u in band": sm["voltage_containment"],
                "window-end spread, max": max(w["sharing_spread_end"] for w in ends),
                "window-end lambda spread, max": max(w["lambda_spread_end"] for w in ends),
                "steps": sm["stats"]["steps"], "wall [s]": sm["stats"]["wall_s"]})
        ctx.report("Beyond the paper: packet loss", k + 1, len(lossy))
    return out


def claims(data: dict, ctx: Context) -> list:
    return []
