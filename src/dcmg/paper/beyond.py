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
  the constant-power stability limit with the converters.

The paper makes no claim here, so the section reports measurements and no verdicts.
"""

from __future__ import annotations

import numpy as np

from ..analysis.constant_power import cpl_sweep, stability_limit
from ..analysis.inner_loops import converter_sweep, with_converter
from .context import Context

SCHEMES = ("4", "5", "pi")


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
    return out


def claims(data: dict, ctx: Context) -> list:
    return []
