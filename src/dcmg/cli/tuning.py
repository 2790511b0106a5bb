"""``dcmg tune``: controller parameters tuned to a certificate (dcmg.analysis.tune)."""

from __future__ import annotations

import click

from ..analysis.tune import OBJECTIVES, tune
from ..arguments import default_of
from ..errors import InputError
from .common import SET_HELP, SafePath, cli, guard, load, progress_bar


@cli.command("tune")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--knobs", default="controller.B_lambda", show_default=True,
              metavar="PATH[:LO:HI][:log],...",
              help="The parameters searched; the paper's (controller.B_lambda, alpha, k, B_v, "
                   "B_zeta, tau_p, tau_d, K_v) have default ranges, others need LO:HI.")
@click.option("--objective", type=click.Choice(OBJECTIVES), default=None,
              help="Sharing deviation minimized: at the nominal equilibrium, at the end of the "
                   "scenario's event windows, or the larger of the two (default: both; nominal "
                   "with --no-events).")
@click.option("--margin", type=float, default=default_of(tune, "margin"), show_default=True,
              help="Certificate margin (sampled smallest eigenvalue of dM/dlambda|sym) required.")
@click.option("--no-events", is_flag=True, help="Do not simulate the scenario (objective nominal).")
@click.option("--no-search", is_flag=True,
              help="Each design's certificate without its worst-case search (faster, weaker).")
@click.option("--maxiter", type=int, default=default_of(tune, "maxiter"), show_default=True,
              help="Generations of the differential evolution.")
@click.option("--popsize", type=int, default=default_of(tune, "popsize"), show_default=True,
              help="Population per knob.")
@click.option("--seed", type=int, default=default_of(tune, "seed"), show_default=True)
@click.option("--prove", is_flag=True, help="Run the proof mode on every front point.")
@click.option("--budget", type=float, default=default_of(tune, "budget"), show_default=True,
              metavar="SECONDS", help="Proof budget per front point.")
@click.option("--json", "as_json", is_flag=True, help="Print tune.json to stdout.")
@click.option("--out", default=None, type=SafePath(file_okay=False),
              help="Write tune.json, candidates.csv, front.csv and front.png here.")
@guard
def tune_cmd(case, scheme, sets, knobs, objective, margin, no_events, no_search, maxiter, popsize,
             seed, prove, budget, as_json, out):
    """Search controller parameters of CASE that pass the certificate with the best current
    sharing; print the Pareto front (margin, sharing deviation, slowest rate) with each point's
    certificate verdict."""
    from ..io import check_output_dir, to_json

    if out:
        check_output_dir(out)
    objective_given = objective is not None
    objective = objective or "both"
    c = load(case, scheme, sets)
    if no_events and objective != "nominal":
        if objective_given:
            raise InputError(f"--objective {objective} needs the scenario's events (drop "
                             "--no-events)")
        objective = "nominal"
    kw = dict(knobs=knobs, objective=objective, margin=margin, events=not no_events,
              search=not no_search,
              maxiter=maxiter, popsize=popsize, seed=seed, prove=prove, budget=budget)
    if as_json:
        r = tune(c, **kw)
    else:
        with progress_bar(1, "tuning", "designs") as cb:
            r = tune(c, **kw, progress=cb)
    if out:
        r.save(out)
    d = r.to_dict()
    if as_json:
        click.echo(to_json(d))
        return
    b = d["best"]
    paths = [k["path"] for k in d["knobs"]]
    click.echo(f"{c.label}: {d['evaluations']} designs in {d['seconds']:.0f} s; objective: sharing "
               f"deviation ({objective}); required margin {margin:g}")
    if r.best_feasible:
        click.echo("  best: " + ", ".join(f"{p} = {b[p]:.4g}" for p in paths)
                   + f": sharing {r.best_objective:.4g} p.u., margin {b['margin']:.4g}, "
                   f"slowest rate {b['slowest_rate']:.3g} 1/s")
    else:
        click.echo("  no design met the constraints (margin and containment); see the front")
    click.echo(f"  Pareto front ({len(d['front'])} designs: margin up, sharing down, rate up):")
    for row in d["front"]:
        click.echo("    " + ", ".join(f"{p} = {row[p]:.4g}" for p in paths)
                   + f"  margin {row['margin']:+.4g}  sharing {row['objective']:.4g}"
                   f"  rate {row['slowest_rate']:.3g}  {row['verdict']}")
    if out:
        click.echo(f"results in {out}/ (tune.json, candidates.csv, front.csv, front.png)")
