"""Many runs: ``study``, ``study-plot`` and ``reproduce`` (the paper)."""

from __future__ import annotations

import sys

import click

from ..analysis import study_analyses
from ..errors import InputError
from .common import SET_HELP, SafePath, StepProgress, cli, guard, load

#: the analyses a study (and ``dcmg metrics``) can run: the registry's kinds
KINDS = tuple(study_analyses())


@cli.command("study")
@click.argument("study_file", metavar="STUDY.toml", type=SafePath(dir_okay=False))
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="A running Dask scheduler (tcp://host:8786); default: a local cluster.")
@click.option("--workers", type=click.IntRange(1, 4096), default=None,
              help="Workers of the local cluster (default: one per core).")
@click.option("--serial", is_flag=True, help="Run every point in this process, without Dask.")
@click.option("--out", default=None, type=SafePath(file_okay=False),
              help="Results directory (default: out/study-<name>).")
@click.option("--resume", is_flag=True, help="Continue the study in --out: compute only the "
                                               "points without a row.")
@click.option("--chunk", type=click.IntRange(1, 10_000), default=None,
              help="Points per task (default: the study's, 'auto' = about 20 tasks per worker).")
@click.option("--connect-timeout", type=click.FloatRange(0.1, 3600), default=15.0,
              show_default=True,
              help="How long to try reaching --scheduler, to wait for its first worker, and to "
                   "wait when it has none left [s].")
@guard
def study_cmd(study_file, scheduler, workers, serial, out, resume, chunk, connect_timeout):
    """Run the study in STUDY.toml (docs/studies.md): a base case, parameters to vary over a grid
    or at random (any dotted path, the scheme, or an analysis option), one analysis per point
    (one of the registry's, see dcmg metrics --help) and the metrics to keep. Points run on a
    Dask local cluster (or at --scheduler ADDRESS), and each finished point is written to a
    partitioned Parquet store in --out with its parameters, metrics, status, error and run time;
    a failing point is recorded and the study goes on; --resume skips what is done. A 2,000-point
    eigenvalue study of paper4 takes about 42 s wall on 2 workers on a quiet 2-core machine
    (python benchmarks/bench_study.py)."""
    from ..studies import load_study, study

    st = load_study(study_file)
    t0 = __import__("time").perf_counter()
    with _study_bar() as bar:
        res = study(st, out=out, scheduler=scheduler, workers=workers, serial=serial,
                    resume=resume, chunk=chunk, progress=bar, connect_timeout=connect_timeout)
    c = res.counts
    click.echo(f"study {st.name}: {c['done']}/{c['points']} points done ({c['failed']} failed, "
               f"{c['remaining']} remaining) in {__import__('time').perf_counter() - t0:.1f} s")
    if c["failed"]:
        df = res.to_frame()
        first = df[df["status"] != "ok"].iloc[0]
        click.echo(f"  first failure, point {int(first['point'])}: {first['error']}")
    click.echo(f"results in {res.root}/ (results/*.parquet, one row per point"
               + ("; results.csv" if res.complete else "") + f"); plot with: dcmg study-plot "
               f"{res.root} {res.metrics[0]}" + (f" --x {res.params[0]}" if res.params else ""))


@cli.command("metrics", help=(
    "Run analysis KIND on CASE once, as one point of a study would, and print the scalar "
    "metrics it declares (the columns a study records; docs/studies.md lists them). KIND is one "
    f"of the analyses in the registry: {', '.join(KINDS)}; an analysis module that declares "
    "STUDY is one here, in studies and in the docs' tables without an edit elsewhere. --option "
    "NAME=VALUE sets an option of [analysis] (a TOML value; the same names and rules as in a "
    "study file)."))
@click.argument("kind", metavar="KIND", type=click.Choice(KINDS))
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--option", "-o", "options", multiple=True, metavar="NAME=VALUE",
              help="An option of the analysis (repeatable), e.g. -o t_end=50 or "
                   "-o 'controllers=[\"nested\", \"droop\"]'.")
@click.option("--out", default=None, type=SafePath(dir_okay=False),
              help="Also write the metrics to this JSON file (atomically).")
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
@guard
def metrics_cmd(kind, case, scheme, sets, options, out, as_json):
    import math
    from pathlib import Path

    from ..casefile import parse_cli_value
    from ..io import check_output_file, to_json, write_text
    from ..studies.analyses import (
        check_options,
        coerce,
        metric_types,
        run_analysis,
        validated_options,
    )

    given = {}
    for text in options:
        name, eq, value = text.partition("=")
        name = name.strip()
        if not eq or not name:
            raise InputError(f"--option {text!r}: expected NAME=VALUE (for example t_end=50)")
        if name in given:
            raise InputError(f"--option {name}: given twice")
        given[name] = parse_cli_value(value)
    opts = validated_options(kind, given, f"dcmg metrics {kind}: --option")
    if out is not None:
        check_output_file(out)              # before the computation, not after it
    c = load(case, scheme, sets)
    check_options(kind, opts, c)
    types = metric_types(kind, opts.model_dump())
    values = {k: coerce(v, types[k])        # as a study stores them
              for k, v in run_analysis(kind, c, opts.model_dump()).items()}
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
             for k, v in values.items()}
    doc = {"case": c.name, "scheme": c.variant, "kind": kind, "options": opts.model_dump(),
           "metrics": clean}
    if out is not None:
        write_text(Path(out), to_json(doc))
    if as_json:
        click.echo(to_json(doc))
        return
    width = max(len(k) for k in values)
    click.echo(f"{kind} of {c.name}" + (f" scheme {c.variant}" if c.variant else "") + ":")
    for k, v in values.items():
        shown = f"{v:.6g}" if types[k] == "float" else str(v)
        click.echo(f"  {k:<{width}s}  {shown}")


@cli.command("study-plot")
@click.argument("directory", type=SafePath(file_okay=False))
@click.argument("metric")
@click.option("--x", "x", default=None, metavar="PARAM", help="Parameter on the x axis (lines).")
@click.option("--y", "y", default=None, metavar="PARAM",
              help="Second parameter (with --x: a heat map of the mean).")
@click.option("--by", default=None, metavar="PARAM", help="One line per value of this parameter.")
@click.option("--out", default=None, type=SafePath(dir_okay=False),
              help="Figure file (default: DIRECTORY/plots/METRIC.png, with -X, -Y and -BY "
                   "appended for the parameters given); the aggregated table is written beside "
                   "it as a .csv of the same name.")
@click.option("--interactive", is_flag=True,
              help="Also write the figure interactive (plotly, offline) as a .html of the same "
                   "name.")
@guard
def study_plot_cmd(directory, metric, x, y, by, out, interactive):
    """Plot METRIC of the study in DIRECTORY against one parameter (--x; lines, one per --by
    value, with the min-max band over the other parameters), two (--x and --y: a heat map of the
    mean) or none (a histogram over the points). The aggregated table (mean, min, max, count)
    goes to a CSV beside the figure; it is printed when it has at most 20 rows, else a summary:
    min, median and max of the mean and the three lowest and highest rows."""
    from pathlib import Path

    from ..io import check_output_file, save_figure, write_frame
    from ..studies import open_study

    if y is not None and x is None:
        raise InputError("--y needs --x")
    if y is not None and by is not None:
        raise InputError("--by goes with a line plot (--x without --y)")
    if out is not None and Path(out).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise InputError(f"--out {out}: give a figure file ending in .png, .pdf or .svg")
    res = open_study(directory)
    agg = res.aggregate(metric, x, y, by)
    fig = res.plot(metric, x, y, by)
    name = "-".join(k.replace("/", "_") for k in (metric, x, y, by) if k)
    path = Path(out) if out is not None else Path(directory) / "plots" / f"{name}.png"
    table = path.with_suffix(".csv")
    check_output_file(table)
    page = path.with_suffix(".html")
    if interactive:
        check_output_file(page)
    save_figure(fig, check_output_file(path))
    write_frame(agg, table)
    if interactive:
        from ..plotting import write_page

        write_page(page, [res.plot(metric, x, y, by, interactive=True)],
                   f"dcmg study-plot: {res.info.get('name', '')} {metric}")
    click.echo(res.describe(agg, metric))
    click.echo(f"table: {table} ({len(agg)} rows: mean, min, max, count)")
    click.echo(f"figure: {path}" + (f" and {page} (interactive)" if interactive else ""))


def _study_bar():
    """The study's progress: a live bar with done, failed and remaining on a terminal, else one
    line on stderr at every tenth of the points (for batch-job logs)."""
    if not sys.stderr.isatty():
        class _Lines:
            step = None

            def __enter__(self):
                return self

            def __call__(self, done, failed, total):
                k = (10 * done) // max(total, 1)
                if k != self.step:
                    self.step = k
                    click.echo(f"study: {done}/{total} done, {failed} failed, {total - done} "
                               "remaining", err=True)

            def __exit__(self, *exc):
                return False

        return _Lines()

    class _Bar:
        def __enter__(self):
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.p = Progress(TextColumn("study"), BarColumn(),
                              TextColumn("{task.fields[done]} done, {task.fields[failed]} failed, "
                                         "{task.fields[left]} remaining"), TimeElapsedColumn(),
                              transient=True, console=Console(stderr=True))
            self.p.__enter__()
            self.task = self.p.add_task("study", total=1, done=0, failed=0, left=0)
            return self

        def __call__(self, done, failed, total):
            self.p.update(self.task, completed=done, total=max(total, 1), done=done,
                          failed=failed, left=total - done)

        def __exit__(self, *exc):
            return self.p.__exit__(*exc)

    return _Bar()


@cli.command("reproduce")
@click.option("--out", default="out/reproduce", show_default=True, type=SafePath(file_okay=False))
@click.option("--only", default=None,
              help="Comma-separated case studies: CS1,CS2,CS3,CS4,GES,INTRO,BEYOND,CERTIFIED,FIELD.")
@click.option("--quick", is_flag=True,
              help="Coarser certificate grids and sweeps (measured on a quiet 2-core machine, "
                   "warm: about 87 s instead of 130 s).")
@click.option("--no-sensitivity", is_flag=True,
              help="Skip rerunning the unreproduced claims under the alternative completions.")
@guard
def reproduce_cmd(out, only, quick, no_sensitivity):
    """Run the paper's case studies 1-4, check every claim and write the report (index.html,
    figures, tables): the conclusion, the claims with their rules and verdicts, and how each
    unreproduced verdict moves under the alternative completions of the paper's open choices."""
    import time

    from ..io import check_output_dir
    from ..reproduce import reproduce

    check_output_dir(out)
    names = only.split(",") if only else None
    t0 = time.perf_counter()
    with StepProgress() as progress:
        r = reproduce(out, only=names, quick=quick, progress=progress,
                      sensitivity=not no_sensitivity)
    df = r.claims_frame()
    for _, c in df.iterrows():
        click.echo(f"{c['verdict']:15s} {c['id']:22s} {c['measured'][:90]}")
    click.echo(r.headline.summary())
    if r.sources_summary():
        click.echo(r.sources_summary())
    click.echo(f"{time.perf_counter() - t0:.0f} s; report: {out}/index.html")
