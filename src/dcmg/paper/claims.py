"""Claims of the paper and the rules that turn dcmg's measurements into verdicts.

A :class:`Claim` is one checkable statement of the paper, where it is made, the rule that decides
it (with its thresholds), what dcmg measures, and the verdict. Where the paper speaks of several
events (or schemes, or windows), the claim carries one :class:`Check` per event and the verdict
needs every one of them; checks on windows the paper does not speak of are reported beside the
verdict (``counts=False``), never inside it.

The paper's qualitative words get one stated, quantitative meaning each (:data:`VOCABULARY`), and
the rules are plain functions of numbers, tested on constructed inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE = "reproduced", "not reproduced", "not checkable"
VERDICTS = (REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE)

#: "deviation from optimal proportional current sharing" the paper allows (Sec. V-B: "we allow for
#: a +-5 % deviation"): an integration error or sharing spread at most 0.05 p.u. is "zero"
SHARING_TOL = 0.05
#: "negligible": at most 5 % of the reference magnitude (the same 5 % the paper tolerates)
NEGLIGIBLE = 0.05
#: "significant(ly)" for a reduction: at least 20 % (a fifth, visible at a glance in a figure)
SIGNIFICANT = 0.20
#: reading a plotted curve ("positive", "larger than", "constant"): 1 % of the plotted magnitude
FIGURE_TOL = 0.01
#: "much larger than" (the time-scale separation of Assumption 2): at least ten times
MUCH_LARGER = 10.0

VOCABULARY = {
    "converges to zero / approaches zero (integration errors, sharing)":
        f"|value| <= {SHARING_TOL:g} p.u. at the end of the window (the paper's +-5 % tolerance)",
    "negligible": f"at most {NEGLIGIBLE:.0%} of the reference magnitude stated in the rule",
    "significant reduction": f"at least {SIGNIFICANT:.0%} lower, at each event the paper names",
    "positive / larger than / zero / constant (read off a figure)":
        f"positive: above {FIGURE_TOL:.0%} of the largest plotted magnitude; negative: below "
        f"minus that; zero in between; constant: changes by at most {FIGURE_TOL:.0%}",
    "much larger than (time scales)": f"at least {MUCH_LARGER:g} times larger",
    "may / potentially / increases the likelihood (a hedge)":
        "scored as the possibility it states, not as a firm claim: a 'may lead to' or "
        "'potentially exceeding' is reproduced by one instance where it happens (at a steady "
        "state or in a transient); a 'may satisfy' an assumption is reproduced unless dcmg finds "
        "a counterexample, and refuted by one; such claims are marked hedged in the table",
    "saturated (a DG; its voltage reaches the saturation level)":
        "the anti-windup leakage is active, v beyond a knee v_pos or v_neg (with D2 = 0: the "
        "voltage within v_tol of a band edge); the same definition as `dcmg simulate`'s",
}


@dataclass
class Check:
    """One event, window or scheme of a claim.

    ``ok`` is the check's outcome; ``counts`` says whether it is part of the verdict (False for
    windows the paper does not speak of, reported beside it).
    """

    label: str
    measured: str
    ok: bool
    counts: bool = True


#: the columns of :meth:`Claim.record`
RECORD_COLUMNS = ("id", "case_study", "where", "paper", "rule", "measured", "verdict", "reason",
                  "finding", "key", "hedged", "study", "sim", "checks")


@dataclass
class Claim:
    """One checkable statement of the paper and dcmg's verdict on it.

    ``where`` cites the paper (section, figure, table as the paper numbers them); ``rule`` states
    how the verdict follows from the measurement; ``reason`` (only when not reproduced) is a
    computed explanation; ``finding`` a one-line consequence for the page's headline (only for the
    claims that change how the paper should be read, and only when not reproduced); ``summary``
    a plain-language sentence of what was measured, for the headline's list of what reproduces
    (the paper's statement stands in when empty); ``hedged`` marks a statement the paper makes as
    a possibility ("may", "potentially"), scored as one (:data:`VOCABULARY`); ``study`` names the
    computation the claim comes from (the unit the sensitivity analysis reruns).
    """

    id: str
    case_study: str
    where: str
    paper: str
    rule: str
    measured: str
    verdict: str
    reason: str = ""
    checks: list[Check] = field(default_factory=list)
    finding: str = ""
    key: bool = False
    study: str = ""
    summary: str = ""
    hedged: bool = False
    #: measured on a simulation (so the start of the run can change it)
    sim: bool = False

    def record(self) -> dict:
        """Flat form for tables (checks joined into one text column)."""
        d = {k: getattr(self, k) for k in RECORD_COLUMNS[:-1]}
        d["checks"] = "; ".join(f"{c.label}: {c.measured} ({'ok' if c.ok else 'fails'}"
                                f"{'' if c.counts else ', not counted'})" for c in self.checks)
        return d


# --- rules (pure functions of numbers) ------------------------------------------------------------

def verdict_of(oks) -> str:
    """``reproduced`` when every counted check holds (and there is at least one)."""
    oks = [bool(o) for o in oks]
    return REPRODUCED if oks and all(oks) else NOT_REPRODUCED


def verdict_of_checks(checks: list[Check]) -> str:
    return verdict_of([c.ok for c in checks if c.counts])


def is_zero(x: float, tol: float = SHARING_TOL) -> bool:
    """The paper's "converges to zero" for an integration error or sharing spread [p.u.]."""
    return bool(np.isfinite(x) and abs(x) <= tol)


def is_negligible(x: float, reference: float, frac: float = NEGLIGIBLE) -> bool:
    """``|x| <= frac |reference|``."""
    return bool(np.isfinite(x) and abs(x) <= frac * abs(reference))


def is_reduced(new: float, old: float, frac: float = SIGNIFICANT) -> bool:
    """``new`` at least ``frac`` lower than ``old`` (magnitudes)."""
    return bool(np.isfinite(new) and np.isfinite(old) and abs(new) <= (1.0 - frac) * abs(old))


def is_increased(new: float, old: float, frac: float = NEGLIGIBLE) -> bool:
    """``new`` larger than ``old`` by more than ``frac |old|`` (a change beyond the tolerance)."""
    return bool(np.isfinite(new) and np.isfinite(old) and new > old + frac * abs(old))


def is_within(x: float, target: float, tol: float) -> bool:
    """``|x - target| <= tol``."""
    return bool(np.isfinite(x) and abs(x - target) <= tol)


def is_much_larger(a: float, b: float, factor: float = MUCH_LARGER) -> bool:
    """``a >= factor b`` (b > 0)."""
    return bool(np.isfinite(a) and np.isfinite(b) and b > 0 and a >= factor * b)


def reduction(new: float, old: float) -> float:
    """Relative reduction ``1 - |new| / |old|``."""
    return float(1.0 - abs(new) / abs(old)) if old else float("nan")


def figure_sign(x: float, scale: float, tol: float = FIGURE_TOL) -> int:
    """How a value reads on a plot of that scale: +1 positive (above ``tol * scale``), -1
    negative (below ``-tol * scale``), 0 indistinguishable from zero."""
    band = tol * abs(scale)
    return 1 if x > band else -1 if x < -band else 0


def positive_on_figure(values, scale: float, tol: float = FIGURE_TOL) -> bool:
    """Every value reads as positive on the plot (:func:`figure_sign` = +1)."""
    v = np.asarray(values, float)
    return bool(v.size and np.all(np.isfinite(v)) and np.min(v) > tol * abs(scale))


def dominates_on_figure(upper, lower, scale: float, tol: float = FIGURE_TOL) -> bool:
    """``upper - lower`` reads as positive at every point: one curve lies above another."""
    u, lo = np.asarray(upper, float), np.asarray(lower, float)
    return bool(u.size and np.all(u - lo > tol * abs(scale)))
