"""Case Study 1 (Sec. V-A, Fig. 3): the parameter-setting schemes and Assumption 4; and the
base case's Assumption 2 (Sec. V, "selected to satisfy Assumption 2")."""

from __future__ import annotations

import numpy as np

from ..errors import DcmgError
from ..metrics import saturated
from ..model import Model, normal_operation
from ..steady import FastSubsystem
from .claims import (
    FIGURE_TOL,
    MUCH_LARGER,
    NEGLIGIBLE,
    NOT_CHECKABLE,
    Check,
    Claim,
    dominates_on_figure,
    is_increased,
    is_much_larger,
    is_negligible,
    positive_on_figure,
    verdict_of,
    verdict_of_checks,
)
from .context import CERT_BOX, SEED, Context
from .measure import common_mode_time_constant, line_entries

SCHEMES = ("1", "2", "3", "4", "5")
#: Remark 5's check uses this multiple of the largest violation found for Scheme 2
REMARK5_MARGIN = 1.25
#: the paper's panel of Fig. 3 for each scheme
PANEL = dict(zip(SCHEMES, "abcde", strict=True))
#: schemes each claim needs (the sensitivity reruns only those)
NEEDS = {"cs1_a2_base": ("1",), "cs1_s1_a4": ("1",), "cs1_s1_fig": ("1",),
         "cs1_s2_offdiag": ("2",), "cs1_s2_attenuation": ("1", "2"), "cs1_s2_a4": ("2",),
         "cs1_s3_fig": ("3",), "cs1_s3_vs_s2": ("2", "3"), "cs1_s3_a4": ("3",),
         "cs1_s4_offdiag": ("4",), "cs1_s4_a4": ("4",), "cs1_s5_fig": ("5",), "cs1_s5_a4": ("5",),
         "cs1_remark5_blambda": ("2",)}


#: claims read off Fig. 3 (they depend on the lambda set the figure is read on)
FIG3_CLAIMS = ("cs1_s1_fig", "cs1_s2_offdiag", "cs1_s2_attenuation", "cs1_s3_fig", "cs1_s3_vs_s2",
               "cs1_s4_offdiag", "cs1_s5_fig")


def schemes_for(claim_ids) -> tuple[str, ...]:
    need = set()
    for c in claim_ids:
        need.update(NEEDS.get(c, ()))
    return tuple(s for s in SCHEMES if s in need)


def compute(ctx: Context) -> dict:
    """Certificates of the schemes (all, or ``ctx.schemes``)."""
    schemes = ctx.schemes or SCHEMES
    kw = {**ctx.cert_settings, "lambda_min": CERT_BOX[0], "lambda_max": CERT_BOX[1], "seed": SEED}
    certs, errors = {}, {}
    for s in schemes:
        task = f"CS1 certificate, scheme {s}" + (f" [{ctx.alternative.id}]" if ctx.alternative else "")
        try:
            cert = ctx.certificate(ctx.load("paper4", s), f"paper4/{s}", task)
        except DcmgError as e:
            if not ctx.screening:
                raise
            errors[s] = str(e)          # an alternative without a result for this scheme
            ctx.report(task, 1, 1)
            continue
        certs[s] = cert
    out = {"certs": certs, "settings": kw, "errors": errors}
    if "2" in certs and (ctx.need is None or "cs1_remark5_blambda" in ctx.need):
        # Remark 5: Scheme 2 plus a virtual leakage; B_lambda shifts dM/dlambda|sym by B_lambda I,
        # so 1.25 times the largest violation found for Scheme 2 should make it monotone
        need = max(0.0, -certs["2"].assumption4["min_eig"])
        B = round(REMARK5_MARGIN * need, 3)
        task = "CS1 certificate, Scheme 2 + B_lambda" + (f" [{ctx.alternative.id}]"
                                                           if ctx.alternative else "")
        try:
            cb = ctx.certificate(ctx.load("paper4", "2", {"controller.B_lambda": B}),
                                 "paper4/2+B", task)
            out["remark5"] = {"required": need, "B_lambda": B, "cert": cb}
        except DcmgError as e:
            if not ctx.screening:
                raise
            errors["2+B_lambda"] = str(e)
    return out


def witness_state(cert) -> dict | None:
    """At the certificate's witness: how many DGs are saturated, and the largest off-diagonal entry
    of dM/dlambda|sym (the partial-saturation mechanism)."""
    w = cert.assumption4["witness_lambda"]
    if w is None:
        return None
    case = cert.case
    fs = FastSubsystem(Model(case.network, case.controller, normal_operation(case)))
    from ..analysis import dM_sym

    sol = fs.solve(np.asarray(w)[None], continuation_from=cert.lam_eq)
    c = case.controller
    sat = saturated(sol.v[0], c.v_pos, c.v_neg)
    S = dM_sym(fs, sol)[0]
    off = np.abs(S - np.diag(np.diag(S)))
    return {"n_saturated": int(sat.sum()), "m": int(sat.size), "max_off": float(off.max()),
            "saturated": [cert.dgs[i] for i in np.flatnonzero(sat)]}


def _line(cert, set_name: str) -> dict:
    r = cert.results[set_name]
    st = line_entries(r["S"][r["converged"]])
    scale = float(max(np.abs(st["diag_min"]).max(), np.abs(st["diag_max"]).max(),
                      st["off_max"].max()))
    return {**st, "scale": scale}


def _change_text(what: str, old: float, new: float, wanted: str) -> str:
    """How a quantity changed, against the change a claim wants (computed)."""
    rel = (new - old) / abs(old) if old else float("nan")
    moved = "higher" if new > old else "lower"
    if moved == wanted:
        return f"{what} is {moved} by only {abs(rel):.1%} (needs more than {NEGLIGIBLE:.0%})"
    return f"{what} is {moved}, not {wanted} ({old:.3g} -> {new:.3g})"


def a2_reason(case, eps: float, eps_p: float) -> str:
    """Why the measured epsilon exceeds the inertia/damping estimate (computed)."""
    cm = common_mode_time_constant(case)
    out = f"the slowest fast mode ({eps:.2g} s) is slower than the largest inertia/damping ratio " \
          f"({eps_p:.2g} s)"
    if np.isfinite(cm) and abs(cm - eps) <= 0.2 * eps:
        out += (f"; it matches the integrators' common mode through the load, "
                f"tau sum(I_rated) / (K_v sum(G)) = {cm:.2g} s, which the estimate leaves out")
    return out


def _excess_reason(st: dict, cert_s, set_name: str) -> str:
    """Where a curve that should stay above another one dips below it (computed)."""
    gap = st["off_max"] - st["diag_min"]
    k = int(np.argmax(gap))
    r = cert_s.results[set_name]
    lam = r["lam"][r["converged"]][k]
    if np.min(st["diag_min"]) < -FIGURE_TOL * st["scale"]:
        j = int(np.argmin(st["diag_min"]))
        lam_j = r["lam"][r["converged"]][j]
        return (f"a diagonal entry reaches {st['diag_min'][j]:.3g} at lambda = {_fmt_lam(lam_j)}"
                + (f"; the largest |off-diagonal| entry exceeds the smallest diagonal entry by "
                   f"{gap[k]:.3g} at lambda = {_fmt_lam(lam)}" if gap[k] > 0 else ""))
    return (f"at lambda = {_fmt_lam(lam)} the largest |off-diagonal| entry ({st['off_max'][k]:.3g})"
            f" exceeds the smallest diagonal entry ({st['diag_min'][k]:.3g})")


def _argmax_lam(cert, set_name: str):
    """The lambda point of the set where the largest |off-diagonal| entry sits."""
    r = cert.results[set_name]
    st = line_entries(r["S"][r["converged"]])
    return r["lam"][r["converged"]][int(np.argmax(st["off_max"]))]


def _fmt_lam(x) -> str:
    return "[" + ", ".join(f"{v:.2f}" for v in x) + "]" if x is not None else "-"


def _a4_text(cert) -> str:
    a4 = cert.assumption4
    return (f"Assumption 4 {a4['verdict']} over the box [-2, 2]^{len(cert.dgs)} ({a4['points']} points"
            f"{' and a worst-case search' if a4['worst_case_search'] else ''}): smallest eigenvalue of "
            f"dM/dlambda|sym {a4['min_eig']:.3g}" + (f" at lambda = {_fmt_lam(a4['witness_lambda'])}"
                                                      if a4["witness_lambda"] else ""))


def claims(data: dict, ctx: Context) -> list[Claim]:
    certs = data["certs"]
    set_name = ctx.fig3_set
    on = "the consensus line lambda = s 1, s in [-2, 2]" if set_name == "consensus" else \
        "the one-DG sweeps around the equilibrium (each lambda_i over [-2, 2], the others fixed)"
    lines = {s: _line(c, set_name) for s, c in certs.items()}
    out: list[Claim] = []

    def a4_claim(s, paper, holds_expected, key=False, hedge=""):
        cert = certs[s]
        a4 = cert.assumption4
        if hedge:       # a possibility: only a counterexample refutes it
            ok = a4["verdict"] != "fails"
        else:
            ok = a4["passed"] if holds_expected else a4["verdict"] == "fails"
        search = ("over the lambda box [-2, 2]^4 (consensus line, one-DG sweeps, random samples and "
                  "a worst-case search")
        if hedge:       # the paper states a possibility: scored as one
            rule = (f"a hedge ('may satisfy', 'not formally verified'), scored as the possibility "
                    f"it states: reproduced unless dcmg finds a counterexample {search}: a point "
                    "where the smallest eigenvalue of dM/dlambda|sym is not positive), which "
                    "refutes the 'may'; finding none is consistent with it, not a proof")
        else:
            rule = (f"reproduced if dcmg finds Assumption 4 "
                    f"{'holding' if holds_expected else 'failing'} {search}; holds = the smallest "
                    "eigenvalue of dM/dlambda|sym is positive at every evaluated point)")
        reason = finding = ""
        if not ok and holds_expected and a4["verdict"] == "fails":
            ws = witness_state(cert)
            n_fail = sum(c.assumption4["verdict"] == "fails" for c in certs.values())
            part = 0 < ws["n_saturated"] < ws["m"]
            B_lam = float(np.max(cert.case.controller.B_lambda))
            reason = (f"at the witness {ws['n_saturated']} of {ws['m']} DGs are saturated ("
                      f"{', '.join(ws['saturated']) or 'none'}); the largest off-diagonal entry of "
                      f"dM/dlambda|sym there is {ws['max_off']:.2f}"
                      + ("; partial saturation: the regulating DGs' integrators pin "
                         "Lambda I = sigma(lambda), so the saturated DGs' currents take up the rest "
                         "of the load and depend on their neighbours' lambda" if part else "")
                      + (f"; B_lambda = {B_lam:g} is smaller than that coupling"
                         if 0 < B_lam < ws["max_off"] else ""))
            finding = (f"Assumption 4, the monotonicity of M(lambda) on which the stability "
                       f"certificate rests, fails for Scheme {s} (smallest eigenvalue "
                       f"{a4['min_eig']:.2f}"
                       + (f"; {ws['n_saturated']} of {ws['m']} DGs saturated at the witness: "
                          "partial saturation" if part else "") + f"), {hedge}: a "
                       "counterexample refutes that possibility; it fails for "
                       f"{n_fail} of the {len(certs)} schemes checked.")
        elif not ok and a4["verdict"] == "not evaluated":
            reason = f"{a4['not_converged']} lambda points did not converge: not evaluated"
        out.append(Claim(f"cs1_s{s}_a4", "CS1", f"Sec. V-A, Fig. 3({PANEL[s]})", paper, rule,
                         _a4_text(cert), verdict_of([ok]), reason, finding=finding, key=key,
                         study="CS1", hedged=bool(hedge)))

    def offdiag_claim(s, paper):
        st = lines[s]
        off, ref = float(st["off_max"].max()), float(np.abs(st["diag_max"]).max())
        ok = is_negligible(off, ref)
        out.append(Claim(
            f"cs1_s{s}_offdiag", "CS1", f"Sec. V-A, Fig. 3({PANEL[s]})", paper,
            f"negligible: the largest |off-diagonal entry| of dM/dlambda|sym on {on} is at most "
            f"{NEGLIGIBLE:.0%} of the largest diagonal entry there",
            f"largest |off-diagonal| {off:.3g}, largest diagonal {ref:.3g} "
            f"(ratio {off / ref if ref else float('nan'):.1%})", verdict_of([ok]),
            "" if ok else (f"the largest |off-diagonal| entry is {off / ref:.0%} of the largest "
                           f"diagonal entry, at lambda = {_fmt_lam(_argmax_lam(certs[s], set_name))}"),
            study="CS1"))

    if "1" in certs:
        a2 = certs["1"].assumption2
        eps, eps_p, eps_w = (a2["epsilon_at_equilibrium_s"], a2["epsilon_paper_estimate_s"],
                             a2["epsilon_s"])
        slow = a2["min_tau_p_tau_d"]
        ok = is_much_larger(slow, eps)
        checks = [Check("slowest fast mode at the normal-operation equilibrium",
                        f"epsilon = {eps:.3g} s, min(tau_p, tau_d)/epsilon = {slow / eps:.3g}", ok),
                  Check("the paper's inertia/damping estimate max(L/R, C/G, tau)",
                        f"epsilon = {eps_p:.3g} s, ratio {slow / eps_p:.3g}",
                        is_much_larger(slow, eps_p), counts=False),
                  Check("worst case over the certificate's lambda set",
                        f"epsilon = {eps_w:.3g} s, ratio {slow / eps_w:.3g}",
                        is_much_larger(slow, eps_w), counts=False)]
        out.append(Claim(
            "cs1_a2_base", "CS1", "Sec. V, eq. (init_cont)",
            "The base-case control parameters (Table I, eq. init_cont) are selected to satisfy "
            "Assumption 2: the outer-loop time constants are much larger than the slowest time "
            "constant epsilon of the fast subsystem",
            f"reproduced if min(tau_p, tau_d) / epsilon >= {MUCH_LARGER:g}, epsilon the slowest time "
            "constant of the fast subsystem (currents, voltages and v, lambda frozen) linearized at "
            "the normal-operation equilibrium of the base case (Scheme 1, with B_v = 1e-5, "
            "B_zeta = 1e-3); the paper's own estimate and the worst case over lambda are reported",
            f"tau_p = {slow:g} s; epsilon = {eps:.3g} s at the equilibrium (ratio {slow / eps:.3g}); "
            f"paper's estimate {eps_p:.3g} s (ratio {slow / eps_p:.3g})",
            verdict_of_checks(checks),
            "" if ok else a2_reason(certs["1"].case, eps, eps_p),
            checks=checks, key=True, study="CS1",
            finding="" if ok else (
                f"Assumption 2 (time-scale separation) does not hold for the base case as measured: "
                f"the slowest fast mode at the equilibrium has epsilon = {eps:.2g} s, so "
                f"tau_p / epsilon = {slow / eps:.2g} < {MUCH_LARGER:g}; only an inertia/damping "
                f"estimate (the method the paper describes in Sec. V-D) gives {slow / eps_p:.2g}.")))

    if "1" in certs:
        a4_claim("1", "Scheme 1 (alpha = V_max): Assumption 4 fails to hold", False)
        st = lines["1"]
        tol = FIGURE_TOL * st["scale"]
        not_pos = not positive_on_figure(st["diag_min"], st["scale"])   # zero or negative
        no_dom = bool(np.min(st["dd_margin"]) < -tol)
        out.append(Claim(
            "cs1_s1_fig", "CS1", "Sec. V-A, Fig. 3(a)",
            "Scheme 1: the diagonal entries are not uniformly positive and fail to dominate the "
            "off-diagonal entries",
            f"on {on}: reproduced if some diagonal entry is not positive (not above {FIGURE_TOL:.0%} "
            f"of the plotted magnitude) and somewhere a diagonal entry is smaller than the sum of "
            "its row's |off-diagonal| entries (by more than that tolerance)",
            f"smallest diagonal entry {np.min(st['diag_min']):.3g}, smallest diagonal-dominance "
            f"margin {np.min(st['dd_margin']):.3g} (plotted magnitude {st['scale']:.3g})",
            verdict_of([not_pos, no_dom]),
            "" if (not_pos and no_dom) else "the diagonal stays positive or dominant on this set",
            study="CS1"))
    if "2" in certs:
        offdiag_claim("2", "Scheme 2 (alpha = 1e-11): the off-diagonal entries become negligible")
    if "1" in certs and "2" in certs:
        d1, d2 = float(np.mean(lines["1"]["diag_mean"])), float(np.mean(lines["2"]["diag_mean"]))
        ok = d2 < d1 - NEGLIGIBLE * abs(d1)
        out.append(Claim(
            "cs1_s2_attenuation", "CS1", "Sec. V-A, Fig. 3(a)-(b)",
            "Scheme 2: a similar attenuation (as of the off-diagonal entries) is observed in the "
            "diagonal",
            f"on {on}: reproduced if the mean diagonal entry under Scheme 2 is lower than under "
            f"Scheme 1 by more than {NEGLIGIBLE:.0%}",
            f"mean diagonal entry: Scheme 1 {d1:.3g}, Scheme 2 {d2:.3g}", verdict_of([ok]),
            "" if ok else _change_text("the mean diagonal entry", d1, d2, "lower"), study="CS1"))
    if "2" in certs:
        a4_claim("2", "Scheme 2: Assumption 4 is not satisfied (hence Schemes 3-5)", False)
    if "3" in certs:
        st = lines["3"]
        pos = positive_on_figure(st["diag_min"], st["scale"])
        dom = dominates_on_figure(st["diag_min"], st["off_max"], st["scale"])
        out.append(Claim(
            "cs1_s3_fig", "CS1", "Sec. V-A, Fig. 3(c)",
            "Scheme 3: the diagonal entries remain continuously positive and are larger than the "
            "off-diagonal entries",
            f"on {on}: reproduced if every diagonal entry is positive and at every point the "
            f"smallest diagonal entry is above the largest |off-diagonal| one, both by more than "
            f"{FIGURE_TOL:.0%} of the plotted magnitude",
            f"smallest diagonal entry {np.min(st['diag_min']):.3g}; largest excess of an "
            f"|off-diagonal| over the smallest diagonal {np.max(st['off_max'] - st['diag_min']):.3g}"
            f" (plotted magnitude {st['scale']:.3g})", verdict_of([pos, dom]),
            "" if (pos and dom) else _excess_reason(st, cert_s=certs["3"], set_name=set_name),
            study="CS1"))
    if "2" in certs and "3" in certs:
        d2, d3 = float(np.mean(lines["2"]["diag_mean"])), float(np.mean(lines["3"]["diag_mean"]))
        o2, o3 = float(lines["2"]["off_max"].max()), float(lines["3"]["off_max"].max())
        oks = [is_increased(d3, d2), is_increased(o3, o2)]
        out.append(Claim(
            "cs1_s3_vs_s2", "CS1", "Sec. V-A, Fig. 3(b)-(c)",
            "Increasing the rated currents (Scheme 3 against Scheme 2) strengthens the diagonal "
            "entries while amplifying the off-diagonal entries",
            f"on {on}: reproduced if both the mean diagonal entry and the largest |off-diagonal| "
            f"entry are larger under Scheme 3 by more than {NEGLIGIBLE:.0%}",
            f"mean diagonal: Scheme 2 {d2:.3g}, Scheme 3 {d3:.3g}; largest |off-diagonal|: "
            f"Scheme 2 {o2:.3g}, Scheme 3 {o3:.3g}", verdict_of(oks),
            "" if all(oks) else "; ".join(
                t for t, ok in zip((_change_text("the mean diagonal entry", d2, d3, "higher"),
                                    _change_text("the largest |off-diagonal| entry", o2, o3,
                                                 "higher")), oks, strict=True) if not ok),
            study="CS1"))
    if "3" in certs:
        out.append(Claim(
            "cs1_s3_a4", "CS1", "Sec. V-A, Fig. 3(c)",
            "Scheme 3: the amplified off-diagonal entries prohibit a definitive conclusion on "
            "Assumption 4", "the paper draws no conclusion to compare with",
            _a4_text(certs["3"]), NOT_CHECKABLE,
            "the paper states no verdict for Scheme 3; dcmg's is shown for information",
            study="CS1"))
    if "4" in certs:
        offdiag_claim("4", "Scheme 4: the inter-dependencies (off-diagonal entries) are "
                      "negligible")
        a4_claim("4", "Scheme 4 increases the likelihood of positive definite diagonal dominance "
                 "(not formally verified); Schemes 4 and 5 may satisfy Assumption 4, 'thereby "
                 "providing sufficient conditions to guarantee G.E.S.'", True, key=True,
                 hedge="which the paper expects may satisfy it (not formally verified)")
    if "5" in certs:
        st = lines["5"]
        strict = positive_on_figure(st["diag_min"], st["scale"])
        off, ref = float(st["off_max"].max()), float(np.abs(st["diag_max"]).max())
        negl = is_negligible(off, ref)
        out.append(Claim(
            "cs1_s5_fig", "CS1", "Sec. V-A, Fig. 3(e)",
            "Scheme 5: a strictly positive diagonal, significantly larger than the negligible "
            "off-diagonal entries",
            f"on {on}: reproduced if every diagonal entry is positive by more than "
            f"{FIGURE_TOL:.0%} of the plotted magnitude and the largest |off-diagonal| entry is at "
            f"most {NEGLIGIBLE:.0%} of the largest diagonal entry",
            f"smallest diagonal entry {np.min(st['diag_min']):.3g}; largest |off-diagonal| {off:.3g}"
            f" = {off / ref:.1%} of the largest diagonal", verdict_of([strict, negl]),
            "" if (strict and negl) else (
                (f"the smallest diagonal entry is {np.min(st['diag_min']):.2g}" if not strict else "")
                + ("; " if not strict and not negl else "")
                + (f"the off-diagonal entries reach {off / ref:.0%} of the diagonal" if not negl
                   else "")), study="CS1"))
        a4_claim("5", "Scheme 5 (B_lambda = 0.2) practically ensures a strictly positive diagonal; "
                 "Schemes 4 and 5 may satisfy Assumption 4, 'thereby providing sufficient "
                 "conditions to guarantee G.E.S.'", True, key=True,
                 hedge="which the paper expects may satisfy it through its virtual leakage")
    return out + remark5_claim(data)


def remark5_claim(data: dict) -> list[Claim]:
    """Remark 5: Scheme 2 (small alpha) plus a virtual leakage B_lambda satisfies Assumption 4."""
    r = data.get("remark5")
    if r is None:
        return []
    a4 = r["cert"].assumption4
    ok = bool(a4["passed"])
    return [Claim(
        "cs1_remark5_blambda", "CS1", "Sec. V-A, Remark 5",
        "A more general tuning: minimize the inter-dependencies as per Scheme 2, then enhance "
        "diagonal dominance via B_lambda, thereby satisfying Assumption 4 without relying on any "
        "electrical specifications",
        f"B_lambda adds B_lambda I to dM/dlambda|sym: reproduced if Scheme 2 with B_lambda = "
        f"{REMARK5_MARGIN:g} x (the largest violation of Assumption 4 found for Scheme 2) passes "
        "Assumption 4 over the lambda box",
        f"Scheme 2's smallest eigenvalue {-r['required']:.3g}, so B_lambda > {r['required']:.3g} "
        f"is needed; with B_lambda = {r['B_lambda']:g}: {_a4_text(r['cert'])}", verdict_of([ok]),
        "" if ok else (f"Assumption 4 still fails with B_lambda = {r['B_lambda']:g} (smallest "
                       f"eigenvalue {a4['min_eig']:.3g})"), study="CS1")]


def remark_claims() -> list[Claim]:
    """Statements of Sec. V-A that cannot be checked."""
    return [Claim(
        "cs1_remark5", "CS1", "Sec. V-A, Remark 5",
        "Further simulation studies indicate that solely decreasing the leakage rho(v) enforces "
        "momentary DG voltage saturation due to persistently elevated v-values",
        "-", "-", NOT_CHECKABLE,
        "the paper does not say which simulations (parameters, events) it refers to", study="")]
