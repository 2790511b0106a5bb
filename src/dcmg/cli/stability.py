"""Stability commands: ``certify``, ``eig`` (and sweeps), ``cpl-sweep``, ``cpl-existence``,
``converter-sweep``, ``delay-margin``, ``probe``."""

from __future__ import annotations

import click
import numpy as np

from ..analysis.certificate import certify
from ..analysis.delays import delay_margin
from ..analysis.probe import probe
from ..arguments import default_of
from ..errors import InputError
from .common import SET_HELP, SafePath, cli, fmt_lam, guard, load, overrides, progress_bar, sweep_values


@cli.command("certify")
@click.argument("case")
@click.option("--scheme", "-s", default=None,
              help="Variant of the case; 'all' runs every numbered scheme (Case Study 1).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--lambda-min", type=float, default=default_of(certify, "lambda_min"), show_default=True)
@click.option("--lambda-max", type=float, default=default_of(certify, "lambda_max"), show_default=True)
@click.option("--points", type=int, default=default_of(certify, "points"), show_default=True,
              help="Points on the consensus line and on each one-DG sweep.")
@click.option("--samples", type=int, default=default_of(certify, "samples"), show_default=True,
              help="Random points in the box.")
@click.option("--no-search", is_flag=True, help="Skip the worst-case search.")
@click.option("--seed", type=int, default=default_of(certify, "seed"), show_default=True)
@click.option("--threshold", type=float, default=default_of(certify, "threshold"), show_default=True,
              help="Required min(tau_p, tau_d) / epsilon for Assumption 2.")
@click.option("--prove", is_flag=True,
              help="Also decide Assumption 4 over the whole box with validated numerics "
                   "(proved, refuted or undecided; docs/certificate.md, The proof mode).")
@click.option("--budget", type=float, default=default_of(certify, "budget"), show_default=True,
              metavar="SECONDS", help="Time budget of --prove.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
@click.option("--out", default=None, type=SafePath(file_okay=False),
              help="Write certificate.json, points.csv and monotonicity.png here.")
@guard
def certify_cmd(case, scheme, sets, lambda_min, lambda_max, points, samples, no_search, seed,
                threshold, prove, budget, as_json, out):
    """Check the stability certificate (Assumptions 1, 2, 4, Theorem 2 bounds) of CASE."""
    from ..io import check_output_dir, to_json
    from ..paper.studies import case_study_1

    if out:
        check_output_dir(out)

    kw = dict(lambda_min=lambda_min, lambda_max=lambda_max, points=points, samples=samples,
              search=not no_search, seed=seed, threshold=threshold)
    if prove:
        kw.update(prove=True, budget=budget)
    if scheme == "all":
        cs = case_study_1(case, overrides=overrides(sets), **kw)
        if out:
            cs.save(out)
        if as_json:
            click.echo(to_json(cs.to_dict()))
            return
        df = cs.to_frame()
        for s, r in df.iterrows():
            click.echo(f"scheme {s}: Assumption 4 {r['assumption4']} (min eig {r['min_eig']:.3e}, "
                       f"witness {fmt_lam(r['witness_lambda'])}); Assumption 2 {r['assumption2']} "
                       f"(epsilon {r['epsilon_s']:.3g} s)")
            click.echo(f"          paper: {r['paper_says'] or '-'} -> {r['agreement']}")
            if r["proof"] != "not run":
                click.echo("          " + proof_line(cs.certificates[s].assumption4["proof"]))
        return
    c = load(case, scheme, sets)
    if prove and not as_json:
        with progress_bar(1000, "proving", "/1000 of the chart") as cb:
            cert = certify(c, **kw, progress=cb)
    else:
        cert = certify(c, **kw)
    if out:
        cert.save(out)
    d = cert.to_dict()
    if as_json:
        click.echo(to_json(d))
        return
    if not cert.applicable:
        click.echo(f"{c.label}: certificate not applicable: {cert.reason}")
        return
    a1, a2, a4, b = d["assumption1"], d["assumption2"], d["assumption4"], d["bounds"]
    yn = {True: "holds", False: "FAILS"}
    click.echo(f"{c.label}: certificate {'PASSED' if d['passed'] else 'not passed'}")
    click.echo(f"  Assumption 1 (graph undirected, connected): {yn[a1['passed']]} "
               f"(min algebraic connectivity {a1['min_algebraic_connectivity']:.3g})")
    click.echo(f"  Assumption 2 (time scales): {yn[a2['passed']]}: epsilon = {a2['epsilon_s']:.3g} s "
               f"(worst over the lambda set; {a2['epsilon_at_equilibrium_s']:.3g} s at the "
               f"equilibrium, paper's estimate {a2['epsilon_paper_estimate_s']:.3g} s), "
               f"min(tau_p, tau_d)/epsilon = {a2['ratio']:.3g} vs {a2['threshold']:g}")
    a4v = {"holds": "holds", "fails": "FAILS", "not evaluated": "NOT EVALUATED"}[a4["verdict"]]
    click.echo(f"  Assumption 4 (M monotone): {a4v}: min eigenvalue of dM/dlambda|sym "
               f"{a4['min_eig']:.3e} at {fmt_lam(a4['min_lambda'])}, diagonal-dominance margin "
               f"{a4['diag_dominance_margin']:.3e}, {a4['points']} points"
               + (f", {a4['not_converged']} not converged" if a4["not_converged"] else ""))
    for name, st in a4["sets"].items():
        if "min_eig" in st:
            click.echo(f"      {name:11s} {st['points']:6d} points, min eigenvalue {st['min_eig']:.3e}")
    if "proof" in a4:
        click.echo("  " + proof_line(a4["proof"]))
    rb = b["rate_bound"]
    shown = (f"{rb['value']:.3g} 1/s ({rb['note']})" if rb["shown"] else rb["note"])
    click.echo(f"  Theorem 2 bounds: nu = {b['nu']:.3g}, Phi = {b['Phi']:.3g}, gamma = {b['gamma']:.3g}; "
               f"rate: {shown}; slowest mode of the linearization "
               f"{b['slowest_mode_rate']:.3g} 1/s; the verdict covers Assumptions 1, 2 and 4")
    cv = d.get("converter")
    if cv:
        dr = cv["duty_range"]
        click.echo(f"  averaged converters ({', '.join(cv['averaged_dgs'])}): Assumption 4 "
                   + cv["assumption4"] + (f" (duty cycle needed: {dr[0]:.3f} to {dr[1]:.3f})"
                                          if dr else ""))
        click.echo(f"      Assumption 2: {cv['assumption2']}: epsilon = {cv['epsilon_s']:.3g} s "
                   f"against {cv['epsilon_zero_order_s']:.3g} s with zero-order converters")
        click.echo(f"      Theorem 2: {cv['theorem2']}")
    for note in (a2.get("note"), a4.get("note")):
        if note:
            click.echo(f"  note: {note}")


def proof_line(pr: dict) -> str:
    """One line of the proof mode's answer."""
    v, t = pr["verdict"], pr["seconds"]
    if v == "proved":
        return (f"proof: Assumption 4 PROVED over [{pr['box'][0]:g}, {pr['box'][1]:g}]^n in {t:.1f} s "
                f"({pr['boxes']} boxes: {pr['certified']} certified, {pr['excluded']} excluded; "
                f"min eigenvalue >= {pr['gamma_lower']:.3g}, a valid bound, not a tight one)")
    if v == "refuted":
        w = pr["witness"]
        return (f"proof: Assumption 4 REFUTED in {t:.1f} s: at lambda = {fmt_lam(w['lambda'])} the "
                f"smallest eigenvalue is <= {w['min_eig_upper']:.4g} (verified)")
    if v == "undecided":
        return (f"proof: UNDECIDED after {t:.1f} s (budget {pr['budget_s']:g} s): {pr['undecided_boxes']} "
                f"boxes left, at most {pr['undecided_fraction']:.3g} of the box, finest box "
                f"{pr['finest_width']:.3g} of the chart")
    return "proof: not applicable: " + "; ".join(pr["reasons"])


@cli.command("eig")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--sweep", "sweep_spec", default=None, metavar="PATH=START:STOP:N[:log]",
              help="Sweep a parameter (any --set path), e.g. controller.tau_p=0.1:100:200:log.")
@click.option("--tie", multiple=True, metavar="PATH",
              help="Set this path to the swept value too (e.g. controller.tau_d). Repeatable.")
@click.option("--operating-point", "opname", default="normal", show_default=True,
              help="normal, or a named operating point of the case (paper4: outage).")
@click.option("--at", type=float, default=None,
              help="Use the equilibrium of the scenario's operating state at t [s].")
@click.option("--state-at", type=float, default=None,
              help="Linearize at the simulated state at t [s] (frozen state, not an equilibrium).")
@click.option("--delay", default=None, metavar="D|case",
              help="Every link delayed by D [s], or 'case': each link by its own delay plus half "
                   "its sampling period. Gives the rightmost roots of the delayed characteristic "
                   "equation (spectral method, docs/small-signal.md) instead of the modes.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
@click.option("--out", default=None, type=SafePath(file_okay=False),
              help="Write eigen.json, modes.csv, participation.csv, linear_model.npz/.mat and plots.")
@click.option("--interactive", is_flag=True,
              help="With --sweep: also write sweep_loci.html, the loci interactive (plotly, "
                   "offline), into --out (default: out/eig-<case>-<scheme>).")
@guard
def eig_cmd(case, scheme, sets, sweep_spec, tie, opname, at, state_at, delay, as_json, out,
            interactive):
    """Small-signal analysis of CASE: modes at the equilibrium, eigenvalue loci of a sweep, or
    with --delay the rightmost roots with every communication link delayed."""
    from pathlib import Path

    from ..analysis.eigen import eig, sweep
    from ..io import check_output_dir, save, to_json

    c = load(case, scheme, sets)
    if interactive and not sweep_spec:
        raise InputError(f"{c.source}: --interactive draws the loci of a sweep: give --sweep")
    if interactive and not out:
        out = str(Path("out") / ("eig-" + c.name + (f"-{c.variant}" if c.variant else "")))
    if out:
        check_output_dir(out)
    if delay is not None:
        if sweep_spec or at is not None or state_at is not None or opname != "normal":
            raise InputError(f"{c.source}: --delay takes the normal operating point, without "
                             "--sweep, --at or --state-at")
        _delay_eig(c, delay, out, as_json)
        return
    er = eig(c, operating_point=opname, at=at, state_at=state_at)
    if not c.network.link_model.ideal_links.all() and not as_json:
        click.echo("note: the case's links are sampled or delayed; these modes are for ideal "
                   "links (--delay case analyses its links)", err=True)
    sw = None
    if sweep_spec:
        path, values = sweep_values(sweep_spec, c.source)
        from ..casefile import rebuild

        for p in (path, *tie):  # validate the paths and the range ends before the sweep
            for v in (values[0], values[-1]):
                rebuild(c, {p: float(v)})
        with progress_bar(values.size) as cb:
            sw = sweep(c, path, values, tie=list(tie), operating_point=opname, at=at,
                       state_at=state_at, progress=(lambda k, n: cb(k, n)) if cb else None)
    if out:  # one output unit for the modes and the sweep
        save(out, er.write, *([lambda d: sw.write(d, interactive=interactive)] if sw else []))
    d = er.to_dict()
    if sw is not None:
        d.update({k: v for k, v in sw.to_dict().items() if k in ("sweep", "paths", "all_stable")})
    if as_json:
        click.echo(to_json(d))
        return
    if er.equilibrium:
        click.echo(f"{c.label}, {er.operating_point} operating point: {len(er.names)} states, "
                   f"max Re = {er.max_real:.4g} 1/s -> {'stable' if er.stable else 'UNSTABLE'} "
                   f"(equilibrium residual {er.residual:.1e})")
    else:
        click.echo(f"{c.label}, {er.operating_point}: {len(er.names)} states, max Re = "
                   f"{er.max_real:.4g} 1/s (drift max |dy/dt| = {er.residual:.1e}: the eigenvalues "
                   "of a frozen state, not a small-signal stability verdict)")
    eqt = er.equilibrium_table
    for n, (block, vals) in enumerate(eqt.items()):
        head = ("equilibrium:  " if er.equilibrium else "state:        ") if n == 0 else " " * 14
        f = {"lambda": ".4f", "zeta": ".2f"}.get(block, ".4g")     # the paper's Table III digits
        click.echo(head + "  ".join(f"{block}[{k}] = {v:{f}}" for k, v in vals.items()))
    ms = er.modes(top=3)
    for label, i in (("slowest mode", er.slowest), ("least damped", er.least_damped)):
        if i is None:
            click.echo(f"{label}: none oscillatory")
            continue
        mo = ms[i]
        part = ", ".join(f"{k} {v:.2f}" for k, v in mo["participation"].items())
        click.echo(f"{label}: {mo['re']:.4g} {mo['im']:+.4g}j 1/s, {mo['freq_hz']:.4g} Hz, damping "
                   f"{mo['damping']:.3g}; participation: {part}")
    if sw is not None:
        i = int(np.argmax(sw.max_real))
        click.echo(f"sweep of {' = '.join(sw.paths)} over {sw.values.size} points "
                   f"[{sw.values[0]:g}, {sw.values[-1]:g}]: "
                   f"{'stable at every point' if sw.stable.all() else 'UNSTABLE at some points'}; "
                   f"largest max Re = {sw.max_real[i]:.4g} 1/s at {sw.values[i]:g}")
    if out:
        click.echo(f"results in {out}/" + (" (sweep_loci.html: the loci interactive)"
                                           if interactive else ""))


def _delay_eig(c, delay: str, out, as_json: bool) -> None:
    """``dcmg eig --delay``: the rightmost roots with the links delayed."""
    from ..analysis.delays import delay_eig
    from ..io import to_json

    if delay == "case":
        delay = None
    else:
        try:
            delay = float(delay)
        except ValueError:
            raise InputError(f"{c.source}: --delay {delay!r}: a number of seconds or 'case'"
                             ) from None
    dm = delay_eig(c, delay)
    if out:
        dm.save(out)
    if as_json:
        click.echo(to_json(dm.to_dict()))
        return
    what = (f"every link delayed by {delay:g} s" if delay is not None else
            f"its own links' delays plus half their periods (largest {dm.delay:g} s)")
    ck = dm.check
    if dm.verified is not None:
        how = (f"{'verified' if dm.verified else 'NOT verified'}: {ck['count']} roots right "
               f"of Re = {ck['abscissa']:.4g} by the argument principle, {ck['found']} found")
    elif dm.rightmost_2N is not None:
        how = (f"{'converged' if dm.converged else 'NOT converged'}: rightmost root with 2N "
               f"nodes {dm.rightmost_2N.real:.6g} {dm.rightmost_2N.imag:+.6g}j")
    else:
        how = "no delay: the ordinary eigenproblem"
    click.echo(f"{c.label}, {what}: max Re = {dm.max_real:.4g} 1/s "
               f"-> {'stable' if dm.stable else 'UNSTABLE'} (spectral method, N = {dm.N} "
               f"nodes, {how})")
    click.echo(dm.to_frame().head(8).to_string(float_format=lambda x: f"{x:.5g}"))


@cli.command("cpl-sweep")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--shares", default="0:1:11", show_default=True, metavar="START:STOP:N",
              help="Constant-power shares of every load's nominal demand, in [0, 1].")
@click.option("--no-simulate", is_flag=True, help="Skip the scenario runs (equilibria and modes "
                                                  "only).")
@click.option("--no-limit", is_flag=True, help="Skip the bisection for the stability limit.")
@click.option("--out", "out", default=None, type=SafePath(file_okay=False),
              help="Output directory (default: out/cpl-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print cpl_sweep.json to stdout.")
@guard
def cpl_sweep_cmd(case, scheme, sets, shares, no_simulate, no_limit, out, as_json):
    """Turn a growing share of every load of CASE into constant power (same demand at V_n) and
    report, per share, the equilibrium's loadability limit, the rightmost mode and the scenario's
    containment and sharing, and the share where small-signal stability is lost. paper4 Scheme 4
    with 11 shares takes about 15 s wall and CPU on a quiet 2-core machine."""
    from pathlib import Path

    from ..analysis.constant_power import cpl_sweep
    from ..io import check_output_dir, to_json

    c = load(case, scheme, sets)
    from ..analysis.constant_power import SHARES_MAX

    _, values = sweep_values(f"shares={shares}", option="--shares", max_n=SHARES_MAX)
    out = Path(out) if out is not None else Path("out") / ("cpl-" + c.name
                                                + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)
    sw = cpl_sweep(c, values, simulate=not no_simulate, limit=not no_limit)
    sw.save(out)
    if as_json:
        click.echo(to_json(sw.to_dict()))
        return
    df = sw.to_frame()
    click.echo(f"{c.label}: constant-power share of every load's demand at V_n")
    click.echo(df.drop(columns=["note"]).to_string(float_format=lambda x: f"{x:.4g}"))
    for share, note in df["note"].items():
        if note:
            click.echo(f"  share {share:g}: {note}")
    lim = sw.limit
    if lim is not None:
        click.echo("stability limit: " + ("none up to an all-constant-power load"
                                          if lim["share"] is None else
                                          f"{lim['cause']} from share {lim['share']:.4g}")
                   + (f"; stable again at shares {', '.join(f'{x:g}' for x in lim['regained'])}"
                      " (another branch of equilibria)" if lim.get("regained") else ""))
    click.echo(f"results in {out}/ (cpl_sweep.csv, cpl_sweep.json, cpl_sweep.png)")


@cli.command("cpl-existence")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case.")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--no-loadability", is_flag=True,
              help="Skip dcmg's equilibrium and loadability limit beside the condition.")
@click.option("--out", default=None, type=SafePath(file_okay=False),
              help="Write existence.json and existence.csv here.")
@click.option("--json", "as_json", is_flag=True, help="Print existence.json to stdout.")
@guard
def cpl_existence_cmd(case, scheme, sets, no_loadability, out, as_json):
    """Nahata and Ferrari-Trecate's existence condition for equilibria with constant-power loads
    under tucci_consensus (one DG per bus), in the source's form and with the magnitudes of Pcri,
    beside dcmg's equilibrium and loadability limit (docs/cases.md, nahata-cpl). nahata-cpl takes
    3-4 s from the shell, 0.9 s of it the analysis."""
    from ..analysis.existence import cpl_existence
    from ..io import check_output_dir, to_json
    from ..steady.constant_power import LOADABILITY_MAX

    if out:
        check_output_dir(out)
    c = load(case, scheme, sets)
    r = cpl_existence(c, loadability=not no_loadability)
    if out:
        r.save(out)
    if as_json:
        click.echo(to_json(r.to_dict()))
        return
    click.echo(f"{c.label}: constant power {r.P.sum():g} W; V* from {r.V_star.min():.4f} to "
               f"{r.V_star.max():.4f} V (residual {r.residual:.1e} V)")
    for tag, mag in (("source's Delta = ||Pcri P||_inf", False),
                     ("Delta_abs = || |Pcri| P ||_inf", True)):
        D = r.Delta_abs if mag else r.Delta
        d = r.deltas(mag)
        line = f"  {tag} = {D:.4g}: "
        if d is None:
            line += "the condition fails (no guarantee)"
        else:
            line += (f"promises an equilibrium with every bus within +-{d[0]:.3%} of V*, for "
                     f"every factor on the constant powers up to {r.factor_bound(mag):.4g}")
            if r.V is not None:
                line += (f"; dcmg's equilibrium {'inside' if r.within_bounds(mag) else 'OUTSIDE'}"
                         " that interval")
        click.echo(line)
    q = r.contraction()
    if q is not None:
        click.echo(f"  on Delta_abs's ball the steady-state map contracts (q = {q:.3g}): its "
                   "equilibrium is the only one there (and within any smaller interval)")
    if r.equilibrium_error:
        click.echo(f"  dcmg found no equilibrium: {r.equilibrium_error}")
    elif r.loadability is not None and not np.isfinite(r.loadability):
        click.echo(f"  dcmg's loadability limit: above {LOADABILITY_MAX:g}x the constant power "
                   "(the equilibrium branch does not end below it, where the search stops)")
    elif r.loadability is not None:
        click.echo(f"  dcmg's loadability limit: {r.loadability:.4g}x the constant power"
                   + (f" ({r.loadability_end})" if r.loadability_end else ""))
    for tag, mag in (("source's", False), ("magnitude", True)) if r.loadability is not None else ():
        ok = r.below_fold(mag)
        click.echo(f"  the {tag} factor {r.factor_bound(mag):.4g} is "
                   + ("at most that limit" if ok else
                      "not compared (no fold to compare with)" if ok is None else
                      "beyond the fold of the branch through V* (equilibria far from V* may "
                      "exist there; its interval near V* is what it promises)"))
    if out:
        click.echo(f"results in {out}/ (existence.json, existence.csv)")


@cli.command("converter-sweep")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--f-v", "f_v", default="0.01:300:16", show_default=True, metavar="START:STOP:N",
              help="Voltage-loop bandwidths [Hz], log-spaced (below converter.f_i).")
@click.option("--no-simulate", is_flag=True, help="Skip the scenario runs.")
@click.option("--out", "out", default=None, type=SafePath(file_okay=False),
              help="Output directory (default: out/converter-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print converter_sweep.json to stdout.")
@guard
def converter_sweep_cmd(case, scheme, sets, f_v, no_simulate, out, as_json):
    """Put every DG of CASE on the averaged buck converter with inner voltage and current loops
    and sweep the voltage-loop bandwidth: per bandwidth the rightmost mode and the fast
    subsystem's slowest time constant epsilon (Assumption 2) beside the zero-order model's, the
    bandwidth below which the inner loops slow it by more than 10 %, and the scenario with either
    converter model. paper4 Scheme 4 with the defaults takes about 5 s wall and CPU on a quiet
    2-core machine."""
    from pathlib import Path

    from ..analysis.inner_loops import converter_sweep
    from ..io import check_output_dir, to_json

    c = load(case, scheme, sets)
    _, values = sweep_values(f"f_v={f_v}:log", option="--f-v", max_n=10_000)
    out = Path(out) if out is not None else Path("out") / ("converter-" + c.name
                                                + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)
    sw = converter_sweep(c, values, simulate=not no_simulate)
    sw.save(out)
    if as_json:
        click.echo(to_json(sw.to_dict()))
        return
    z = sw.zero_order
    click.echo(f"{c.label}: averaged converters on every DG, voltage-loop bandwidth f_v swept "
               f"(zero-order: epsilon = {z['epsilon_s']:.4g} s, min(tau_p, tau_d)/epsilon = "
               f"{z['ratio']:.3g}, max Re = {z['max_real']:.4g} 1/s)")
    df = sw.to_frame()
    click.echo(df.drop(columns=["note"]).to_string(float_format=lambda x: f"{x:.4g}"))
    for fv, note in df["note"].items():
        if note:
            click.echo(f"  f_v {fv:g} Hz: {note}")
    lim = sw.separation_limit_hz
    click.echo("separation limit: " + (f"below f_v = {lim:.3g} Hz the inner loops slow the fast "
                                       "subsystem by more than 10 %" if lim is not None else
                                       "none on the swept range (epsilon within 10 % of the "
                                       "zero-order value)"))
    if sw.scenario:
        click.echo("scenario:")
        click.echo(sw.scenario_frame().to_string(float_format=lambda x: f"{x:.4g}"))
    click.echo(f"results in {out}/ (converter_sweep.csv, converter_scenario.csv, "
               "converter_sweep.json, converter_sweep.png)")


@cli.command("delay-margin")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--d-max", type=float, default=default_of(delay_margin, "d_max"), show_default=True,
              help="Largest common link delay searched [s].")
@click.option("--no-simulate", is_flag=True, help="Skip the simulation checks at 0.9 and 1.1 "
                                                  "times the margin.")
@click.option("--out", "out", default=None, type=SafePath(file_okay=False),
              help="Output directory (default: out/delay-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print delay_margin.json to stdout.")
@guard
def delay_margin_cmd(case, scheme, sets, d_max, no_simulate, out, as_json):
    """The common transport delay of every communication link at which CASE loses small-signal
    stability: rightmost roots of the delayed characteristic equation over a scan of delays, then
    bisection, and nudged simulations with the delayed links just below and above the margin.
    paper4 Scheme 4 takes about 4 s wall and CPU on a quiet 2-core machine (no margin up to
    10 s), and so does --set controller.tau_d=0.2 (a margin of 0.79 s, checked by simulation)."""
    from pathlib import Path

    from ..io import check_output_dir, to_json

    c = load(case, scheme, sets)
    out = Path(out) if out is not None else Path("out") / ("delay-" + c.name
                                                + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)
    dm = delay_margin(c, d_max=d_max, simulate=not no_simulate)
    dm.save(out)
    if as_json:
        click.echo(to_json(dm.to_dict()))
        return
    r = dm.result
    if r["margin_s"] is None:
        click.echo(f"{c.label}: stable with every link delayed by any delay up to {d_max:g} s "
                   f"({r['evaluations']} delays scanned)")
    else:
        click.echo(f"{c.label}: delay margin {r['margin_s']:.4g} s (every link delayed alike; "
                   f"to a relative {r['tol']:g})"
                   + (f"; past it the rightmost root is {r['root_past'].real:.3g} "
                      f"{r['root_past'].imag:+.4g}j 1/s, {r['frequency_hz']:.4g} Hz"
                      if "root_past" in r else ""))
    for ch in dm.checks:
        click.echo(f"  simulated at {ch['delay']:.4g} s: the nudge's deviation "
                   f"{'grows' if ch['grows'] else 'decays'} ({ch['early']:.3g} A -> {ch['late']:.3g} A "
                   f"over {ch['t_end']:.0f} s); eigenvalues say "
                   f"{'stable' if ch['stable'] else 'unstable'}: "
                   f"{'agrees' if ch['agrees'] else 'DISAGREES'}")
    click.echo(f"results in {out}/ (delay_margin.csv, delay_margin.json, delay_margin.png)")


def _group_values(value: str, keys, what: str) -> dict[str, float]:
    """``KEY=NUMBER,KEY=NUMBER`` into a dict (one-line InputError naming the bad item)."""
    out = {}
    for item in str(value).split(","):
        key, eq, num = item.partition("=")
        key = key.strip()
        if not eq or key not in keys:
            raise InputError(f"{what} {item.strip()!r}: give GROUP=NUMBER pairs, GROUP one of "
                             f"{', '.join(keys)}")
        try:
            out[key] = float(num)
        except ValueError:
            raise InputError(f"{what} {item.strip()!r}: {num.strip()!r} is not a number") from None
    return out


@cli.command("probe")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--samples", type=click.IntRange(1, 100_000), default=default_of(probe, "samples"),
              show_default=True, help="Random initial states.")
@click.option("--box", default=None, metavar="GROUP=HALF,...",
              help="Half-widths of the box around the equilibrium in units of each state's scale "
                   "(default I=1,V=0.5,v=1,lambda=2,zeta=2,x=0: currents in ratings, voltages in "
                   "V_n, v in D; docs/studies.md).")
@click.option("--seed", type=int, default=default_of(probe, "seed"), show_default=True)
@click.option("--t-end", type=float, default=None,
              help="Length of each run [s] (default: 10 slowest time constants, 10 s to 1e7 s).")
@click.option("--reach-tol", type=float, default=default_of(probe, "reach_tol"), show_default=True,
              help="Final scaled RMS distance below which a sample has reached the equilibrium.")
@click.option("--no-certificate", is_flag=True, help="Skip the certificate set beside.")
@click.option("--out", "out", default=None, type=SafePath(file_okay=False),
              help="Output directory (default: out/probe-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print probe.json to stdout.")
@guard
def probe_cmd(case, scheme, sets, samples, box, seed, t_end, reach_tol, no_certificate, out,
              as_json):
    """Probe the global stability claim of Theorem 2 on CASE: random initial states of every
    electrical and controller state in a box far from the equilibrium, each simulated for ten
    slowest time constants (--t-end); how many reach the equilibrium (final distance below
    --reach-tol), their fitted exponential rate beside the
    linearization's slowest rate, and the certificate's verdict and rate for the same case.
    paper4 Scheme 5 with 16 samples takes about 8 s wall and CPU on a quiet 2-core machine
    (longer on the first run after installing, which compiles the kernels)."""
    from pathlib import Path

    from ..analysis.probe import DEFAULT_BOX
    from ..io import check_output_dir, to_json

    c = load(case, scheme, sets)
    bx = _group_values(box, tuple(DEFAULT_BOX), "--box") if box else None
    out = Path(out) if out is not None else Path("out") / ("probe-" + c.name
                                                + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)
    pr = probe(c, samples=samples, box=bx, seed=seed, t_end=t_end, reach_tol=reach_tol,
               certificate=not no_certificate)
    pr.save(out)
    if as_json:
        click.echo(to_json(pr.to_dict()))
        return
    m = pr.metrics()
    click.echo(f"{c.label}: {m['reached']}/{m['samples']} initial states reached the equilibrium "
               f"within {m['t_end']:.3g} s (final distance <= {reach_tol:g}; {m['failed']} failed)")
    click.echo(f"  fitted rate {m['rate_min']:.3g} .. {m['rate_max']:.3g} 1/s (median "
               f"{m['rate_median']:.3g}); linearization's slowest rate {m['eig_rate']:.3g} 1/s; "
               f"largest overshoot {m['overshoot_max']:.3g}x the initial distance")
    if m["certificate_passed"] is not None:
        click.echo(f"  certificate: {'passed' if m['certificate_passed'] else 'not passed'} "
                   f"(Assumption 4 {m['assumption4']}); Theorem 2's fast-subsystem "
                   f"(boundary-layer) rate {m['certificate_rate']:.3g} 1/s over the lambda set, "
                   f"{m['certificate_rate_at_equilibrium']:.3g} 1/s at the equilibrium: not a rate "
                   "of the whole loop (compare the slowest rate above)")
    click.echo(f"results in {out}/ (probe.json, samples.csv, distance.csv, probe.png)")
