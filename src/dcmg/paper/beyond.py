"""Beyond the paper: constant-power loads, the future work of its conclusion (docs/beyond.md).

The paper's results rest on linear loads. On ``paper4``, for Schemes 4, 5 and PI, a growing share of
every load becomes constant power at the same demand at V_n (:func:`dcmg.cpl_sweep`): where
small-signal stability is lost (by bisection, checked by nudged simulations), the loadability limit,
and whether containment and sharing survive the paper's event scenario. The paper makes no claim
here, so the section reports measurements and no verdicts.
"""

from __future__ import annotations

import numpy as np

from ..analysis.constant_power import cpl_sweep
from .context import Context

SCHEMES = ("4", "5", "pi")


def compute(ctx: Context) -> dict:
    shares = np.linspace(0.0, 1.0, 3 if ctx.quick else 5)
    out = {"sweeps": {}, "shares": shares}
    for k, s in enumerate(SCHEMES):
        out["sweeps"][s] = cpl_sweep(ctx.load("paper4", s), shares)
        ctx.report("Beyond the paper: constant-power share sweep", k + 1, len(SCHEMES))
    return out


def claims(data: dict, ctx: Context) -> list:
    return []
