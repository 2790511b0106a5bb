"""The paper's introduction, checked against the alternatives it argues with (Sec. I).

Two statements of Sec. I can be measured with dcmg's other controllers on the paper's own grids and
events:

- average-voltage regulation (distributed secondary control, here Nasirian et al. 2015 with dcmg's
  default gains) "may lead to significant deviations in individual generator voltages, potentially
  exceeding operational limits", which the paper's controller avoids;
- the paper's fourth modification, a constant leakage in the decentralized integral controller,
  is there "for the small-signal stability analysis": without it the equilibrium is not a point
  (the integrators' common mode is free inside the band), so there is nothing to linearize at.
"""

from __future__ import annotations

import numpy as np

from .. import compare, equilibrium
from ..errors import NonUniqueEquilibrium, SolverError
from .claims import (
    NEGLIGIBLE,
    NOT_REPRODUCED,
    REPRODUCED,
    SIGNIFICANT,
    Check,
    Claim,
    verdict_of_checks,
)
from .context import Context

GRIDS = ("paper4", "ieee33")
CONTROLLERS = ("nested", "secondary")


def compute(ctx: Context) -> dict:
    tag = f" [{ctx.alternative.id}]" if ctx.alternative else ""
    out = {"compare": {}, "leakage": {}}
    for k, name in enumerate(GRIDS):
        case = ctx.load(name)
        out["compare"][name] = compare(case, list(CONTROLLERS))
        ctx.report("Sec. I: controllers compared" + tag, k + 1, len(GRIDS))
        out["leakage"][name] = {spec: _isolated(c) for spec, c in (
            ("nested", case), ("nested, B_v = 0", case.with_overrides({"controller.B_v": 0.0})),
            ("predecessor", case.replace(controller=case.controller.replace(
                types=("predecessor",) * case.network.n_dg))))}
    return out


def _isolated(case) -> dict:
    """Whether dcmg's uniqueness test finds the normal-operation equilibrium isolated."""
    try:
        eq = equilibrium(case)
        return {"isolated": True, "sigma_min": eq.sigma_min, "detail": eq.conditioning or ""}
    except NonUniqueEquilibrium as e:
        return {"isolated": False, "sigma_min": 0.0, "detail": str(e)}
    except SolverError as e:
        return {"isolated": None, "sigma_min": float("nan"), "detail": str(e)}


def steady_deviation(cmp, spec: str) -> dict:
    """Per window with the controller on, at its end: |mean of the DG bus voltages - V*| (the
    regulated quantity) and the largest |u_i - mean|, in V. Returns the largest deviation over
    the windows whose average is regulated (error <= NEGLIGIBLE D), where it was, and the windows
    whose average is not regulated."""
    tr = cmp.runs[spec]
    net, lay, c = tr.case.network, tr.layout, tr.case.controller
    from ..model import Model

    dev, worst, unreg = 0.0, None, []
    for w, ye in zip(tr.windows, tr.window_end_states, strict=True):
        if not w.op.control_on:
            continue
        on = w.op.dg_on
        u = Model(net, c, w.op).u(ye)[on]
        avg = float(np.mean(ye[lay.V_N][net.dg_bus][on]))
        err = abs(avg - c.V_star)
        if err > NEGLIGIBLE * c.D:
            unreg.append((w.start, err))
            continue
        d = float(np.max(np.abs(u - avg)))
        if d > dev:
            dev, worst = d, w.start
    return {"deviation": dev, "at": worst, "unregulated": unreg}


def _window_end_u(tr) -> tuple[float, float]:
    """Lowest and highest connected DG voltage at the last sample of the windows with the
    controller on (the steady states, as far as each window reaches one)."""
    lo, hi = np.inf, -np.inf
    for k, w in enumerate(tr.windows):
        sel = np.flatnonzero(tr.window_index == k)
        if w.op.control_on and sel.size:
            u = tr.u[sel[-1]][w.op.dg_on]
            lo, hi = min(lo, float(u.min())), max(hi, float(u.max()))
    return lo, hi


def claims(data: dict, ctx: Context) -> list[Claim]:
    out = []
    dev_checks, lim_checks, dev_hits, lim_hits, margins = [], [], [], [], {}
    for name in GRIDS:
        cmp = data["compare"][name]
        if "secondary" not in cmp.runs or cmp.errors.get("secondary"):
            fail = Check(f"{name}: secondary control", "the run failed: "
                         + cmp.errors.get("secondary", "no run"), False)
            dev_checks.append(fail)
            lim_checks.append(fail)
            continue
        tr = cmp.runs["secondary"]
        c = tr.case.controller
        D = c.D
        sd = steady_deviation(cmp, "secondary")
        W = cmp.windows_frame()
        w = W[(W.controller == "secondary") & W.control_on]
        significant = sd["deviation"] >= SIGNIFICANT * D
        unreg = "; ".join(f"{t:g} s ({e:.3g} V = {e / D:.0%} of D)" for t, e in sd["unregulated"])
        dev_checks += [
            Check(f"{name}: an individual DG voltage deviates significantly from the regulated "
                  "average",
                  f"largest |u_i - mean| at the end of a window with the average regulated "
                  f"{sd['deviation']:.3g} V = {sd['deviation'] / D:.0%} of D (window from "
                  + (f"{sd['at']:g} s)" if sd["at"] is not None else "none)"), significant),
            Check(f"{name}: windows whose average is not regulated at their end",
                  unreg or "none", True, counts=False)]
        dev_hits.append(significant)
        lo_end, hi_end = _window_end_u(tr)
        steady_out = lo_end < c.V_min or hi_end > c.V_max
        # transients after the grid's events; the windows the controller's activation opens are
        # left out (a transient of dcmg's start rule, not of average-voltage regulation)
        ev = w[~w.events.astype(str).str.contains("activation")]
        lo, hi = float(ev.u_min.min()), float(ev.u_max.max())
        outside = float(ev.u_outside_s.sum())
        first = ev[(ev.u_min < c.V_min) | (ev.u_max > c.V_max)]
        where = ", ".join(f"{r.start:g} s ({r.events})" for r in first.itertuples())
        transient_out = bool(lo < c.V_min or hi > c.V_max)
        lim_checks += [
            Check(f"{name}: a DG voltage is outside the band at a steady state (window end)",
                  f"u at the window ends in [{lo_end:.5g}, {hi_end:.5g}] V, band [{c.V_min:.5g}, "
                  f"{c.V_max:.5g}] V (margin {min(lo_end - c.V_min, c.V_max - hi_end):.3g} V)",
                  steady_out, counts=False),
            Check(f"{name}: ... in a transient after a grid event (the activation's window left "
                  "out)",
                  f"u in [{lo:.5g}, {hi:.5g}] V; outside for {outside:.3g} s in all"
                  + (f", in the windows from {where}" if where else ""),
                  transient_out, counts=False)]
        lim_hits.append(steady_out or transient_out)
        margins[name] = min(lo_end - c.V_min, c.V_max - hi_end)
        nested = cmp.to_frame().loc["nested"]
        lim_checks.append(Check(
            f"{name}: the paper's controller on the same events stays in the band",
            f"u in [{nested.u_min:.5g}, {nested.u_max:.5g}] V: "
            + ("inside the band" if nested.u_contained else "LEAVES the band"),
            bool(nested.u_contained)))
    rule_common = ("the distributed secondary control (Nasirian et al. 2015, dcmg's default "
                   "gains) on the paper's grids and events")
    v1 = REPRODUCED if any(dev_hits) else NOT_REPRODUCED
    out.append(Claim(
        "intro_average_voltage", "INTRO", "Sec. I",
        "Average voltage regulation may lead to significant deviations in individual generator "
        "voltages",
        f"a hedge ('may lead to'), scored as the possibility it states: reproduced if, under "
        f"{rule_common}, at the end of a window whose average DG voltage is regulated "
        f"(|mean - V*| <= {NEGLIGIBLE:.0%} of D), on one of the grids, an individual "
        f"DG voltage deviates from that average by at least {SIGNIFICANT:.0%} of D",
        "; ".join(ch.measured for ch in dev_checks if ch.counts), v1, checks=dev_checks,
        study="INTRO", sim=True, hedged=True,
        reason="" if v1 == REPRODUCED else "; ".join(f"{ch.label} fails" for ch in dev_checks
                                                    if not ch.ok)))
    lim_checks.insert(0, Check(
        "on one of the grids, under the secondary control: a DG voltage outside the band (one "
        "instance shows the potential)", "yes" if any(lim_hits) else "no", any(lim_hits)))
    v2 = verdict_of_checks(lim_checks)
    avoided = all(ch.ok for ch in lim_checks if ch.counts and "paper's controller" in ch.label)
    out.append(Claim(
        "intro_average_voltage_limits", "INTRO", "Sec. I",
        "... potentially exceeding operational limits (which the paper's controller avoids)",
        f"a hedge ('potentially'), scored as the possibility it states: reproduced if, under "
        f"{rule_common}, a DG voltage lies outside [V_min, V_max] on one of the grids with the "
        "controller on, at a steady state (the end of a window) or in a transient after a grid "
        "event (one instance shows the potential; the windows opened by the controller's "
        "activation are left out, their transient belongs to dcmg's start rule), and the paper's "
        "controller stays in the band on the same events on both grids",
        "; ".join(ch.measured for ch in lim_checks[1:] if "paper's controller" not in ch.label),
        v2, checks=lim_checks, study="INTRO", sim=True, hedged=True,
        reason="" if v2 == REPRODUCED else "; ".join(filter(None, [
            "" if any(lim_hits) else (
                "after every grid event the DG voltages stay inside the band (steady-state "
                "margins " + ", ".join(f"{n} {m:.3g} V" for n, m in margins.items())
                + "): the deviations from the regulated average are smaller than D, the "
                "distance from V* to a band edge"),
            "" if avoided else "the paper's controller leaves the band too"]))))

    checks = []
    for name in GRIDS:
        r = data["leakage"][name]
        for spec, want in (("nested", True), ("nested, B_v = 0", False), ("predecessor", False)):
            x = r[spec]
            state = {True: "isolated", False: "not isolated", None: "no result"}[x["isolated"]]
            checks.append(Check(
                f"{name}, {spec}: normal-operation equilibrium {'isolated' if want else 'not isolated'}",
                f"{state}" + (f" (sigma_min/sigma_max = {x['sigma_min']:.2e})" if x["isolated"]
                              else f": {x['detail'][:160]}"), x["isolated"] is want))
    ok = all(ch.ok for ch in checks)
    out.append(Claim(
        "intro_integrator_leakage", "INTRO", "Sec. I, modification 4",
        "A constant leakage in the decentralized integral controller is included for the "
        "small-signal stability analysis",
        "reproduced if, on both grids, the normal-operation equilibrium is isolated (a point to "
        "linearize at, by dcmg's uniqueness test) with the paper's B_v, and not isolated without "
        "it: with B_v = 0 and for the predecessor controller",
        "; ".join(f"{ch.label.split(':')[0]}: {ch.measured.split(' (')[0].split(':')[0]}"
                  for ch in checks),
        REPRODUCED if ok else NOT_REPRODUCED, checks=checks, study="INTRO",
        reason="" if ok else "; ".join(f"{ch.label}: {ch.measured}" for ch in checks if not ch.ok)))
    return out
