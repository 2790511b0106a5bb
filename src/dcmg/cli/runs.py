"""Commands that run one case: ``cases``, ``controllers``, ``simulate``, ``compare``, ``equilibrium``."""

from __future__ import annotations

import click
import numpy as np

from ..controllers.registry import SHIPPED
from ..errors import InputError, NonUniqueEquilibrium, SolverError
from .common import SET_HELP, SafePath, cli, guard, load, load_plugins, progress_bar, tolerances


@cli.command("cases")
@guard
def cases_cmd():
    """List the built-in cases."""
    from .. import cases

    for name, desc in cases().items():
        click.echo(f"{name:10s} {desc}")


@cli.command("controllers")
@click.option("--plugin", multiple=True, metavar="FILE.py", is_eager=True, expose_value=False,
              callback=lambda c, p, v: load_plugins(c, p, v),
              help="A Python file defining controllers of your own; repeatable.")
@click.option("--markdown", is_flag=True, help="The docs' tables (Markdown) instead of text.")
@guard
def controllers_cmd(markdown):
    """List the controllers (shipped and from --plugin files): states, parameters and source.

    The parameter table is the one docs/case-file.md shows, generated from the registry, so a
    plug-in's parameters are documented the same way: `dcmg controllers --plugin FILE.py
    --markdown`."""
    from ..controllers.registry import CONTROLLERS, controllers_table, markdown_table

    if markdown:
        click.echo(controllers_table() + "\n\n" + markdown_table())
        return
    for c in CONTROLLERS.values():
        states = ", ".join(f"{st.name} [{st.unit}]" for st in c.states) or "none"
        params = ", ".join(p.name for p in c.params) or "none"
        click.echo(f"{c.name}: {c.title}\n  states: {states}\n  parameters: {params}\n"
                   f"  communicates: {'yes' if c.communicates else 'no'}; certificate: "
                   f"{'applies' if not c.certificate else 'not applicable'}\n  after: {c.source}")


@cli.command("simulate")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--t-end", type=float, default=None, help="Stop time [s] (default: the scenario's).")
@click.option("--out", "out", default=None, type=SafePath(file_okay=False),
              help="Output directory (default: out/<case>-<scheme>).")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet"]), default="csv",
              show_default=True, help="Time-series table format.")
@tolerances
@click.option("--method", type=click.Choice(["auto", "rodas4", "rodas3", "ros34pw2", "radau",
                                            "bdf"]),
              default="auto", show_default=True,
              help="Integrator: dcmg's Rosenbrock methods (auto = rodas4), or scipy's Radau or "
                   "BDF with the same analytic Jacobian as a cross-check (slower).")
@click.option("--max-steps", type=click.IntRange(min=1), default=1_000_000, show_default=True,
              help="Step limit per event window.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG panels.")
@click.option("--interactive", is_flag=True,
              help="Also write trajectory.html: every panel interactive (plotly, works offline; "
                   "each series keeps the extremes of 1,200 time bins).")
@click.option("--save", "select", default=None, metavar="QUANTITY,...",
              help="Columns of the time series (default: all): groups dg (u, integration_error, "
                   "I_G), buses (V_N), lines (I_E), controllers (v, lambda, zeta), converters, "
                   "links, or single quantities (u, I_G, V_N, lambda, ...). summary.json and the "
                   "figures still use every state.")
@click.option("--every", type=click.IntRange(min=1), default=None, metavar="N",
              help="Keep every N-th output time of each event window in the time series (the "
                   "first and last time of every window always kept).")
@click.option("--dt-out", "dt_out", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="T", help="Keep the first output time in each interval of T seconds "
                                "(window ends kept); not with --every.")
@click.option("--json", "as_json", is_flag=True, help="Print summary.json to stdout.")
@guard
def simulate_cmd(case, scheme, sets, t_end, out, fmt, rtol, atol, method, max_steps, no_figures,
                 interactive, select, every, dt_out, as_json):
    """Simulate CASE (built-in name or TOML file) through its event scenario. The time series
    holds every state at every output time unless --save, --every or --dt-out say otherwise
    (a generated 3,000-bus feeder: 6,180 columns, 261 MB of Parquet; docs/model.md)."""
    from pathlib import Path

    from ..io import check_output_dir, to_json
    from ..simulate import simulate

    if every is not None and dt_out is not None:
        raise InputError("--every and --dt-out: give one of them")
    c = load(case, scheme, sets)
    out = Path(out) if out is not None else Path("out") / (c.name + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)                 # before the computation, not after it
    if select is not None:                # the names, before the computation
        from ..trajectory import output_quantities

        output_quantities(c, select)
    progress = progress_bar(c.scenario.t_end if t_end is None else t_end)
    try:
        with progress as cb:
            traj = simulate(c, t_end=t_end, rtol=rtol, atol=atol, progress=cb, method=method,
                            max_steps=max_steps)
    except SolverError as e:  # keep what was computed, marked incomplete, and say where
        part = getattr(e, "partial", None)
        if part is not None and part.t.size:
            from ..io import save

            save(out, lambda d: part.write(d, fmt=fmt, figures=False, select=select, every=every,
                                           dt=dt_out), complete=False)
            raise SolverError(f"{e} (the trajectory up to t = {part.t[-1]:.6g} s is in {out}/, "
                              "marked incomplete in its manifest)") from None
        raise
    paths = traj.save(out, fmt=fmt, figures=not no_figures, select=select, every=every,
                      dt=dt_out, interactive=interactive)
    s = traj.summary()
    if as_json:
        click.echo(to_json(s))
        return
    st = s["stats"]
    extra = (f"; plus {st['compile_s']:.1f} s one-time compilation of the kernels"
             if st.get("compile_s", 0) > 0.5 else "")
    click.echo(f"{c.label}: simulated 0-{s['t_end']:g} s in {st['wall_s']:.2f} s "
               f"({st['steps']} steps, {st['rhs_evals']} RHS, {st['jac_evals']} Jacobians{extra}; "
               f"{st['method']})")
    click.echo(f"DG voltage containment: {'yes' if s['voltage_containment'] else 'NO'} "
               f"(u in [{s['u_min']:.3f}, {s['u_max']:.3f}] V, band "
               f"[{s['V_min']:.3f}, {s['V_max']:.3f}] V)")
    cs = s.get("converters")
    if cs:
        click.echo(f"converter outputs (averaged: {', '.join(cs['dgs'])}) within the band: "
                   f"{'yes' if cs['voltage_containment'] else 'NO'} (v_C in [{cs['v_C_min']:.3f}, "
                   f"{cs['v_C_max']:.3f}] V; duty cycle in [{cs['duty_min']:.3f}, "
                   f"{cs['duty_max']:.3f}])")
    bv = s["bus_voltages"]
    click.echo(f"bus voltages within the band: {'yes' if bv['within_band'] else 'NO'} "
               f"(V_N in [{bv['min']:.3f}, {bv['max']:.3f}] V"
               + (f"; outside for up to {bv['time_outside_s']:.3g} s at one bus" if not
                  bv["within_band"] else "") + ")")
    click.echo(f"{'window [s]':>16s}  {'events':32s} {'sharing spread':>14s} {'lambda spread':>13s}"
               "  saturated (leakage active): during the window / at its end")
    for w in s["windows"]:
        ev = "; ".join(w["events"]) or "-"
        lam = w["lambda_spread_end"]
        lam = f"{lam:13.3e}" if np.isfinite(lam) else f"{'-':>13s}"
        click.echo(f"{w['start']:7g}-{w['end']:<8g}  {ev[:32]:32s} {w['sharing_spread_end']:14.3e} "
                   f"{lam}  {','.join(w['saturated_during']) or '-'} / "
                   f"{','.join(w['saturated_end']) or '-'}")
    from ..plotting import PANELS

    click.echo(f"results in {out}/ (timeseries.{fmt}, summary.json"
               + ("".join(f", {k}.png" for k in PANELS) if not no_figures else "")
               + (", trajectory.html" if interactive else "") + ")")
    ts = next(p for p in paths if p.name == f"timeseries.{fmt}")
    rows, cols = traj.output_shape(select, every, dt_out)
    qs = traj.output_quantities(select)
    thin = (f"1 in {every} times of each window" if every else f"one time per {dt_out:g} s"
            if dt_out else "every output time")
    click.echo(f"timeseries.{fmt}: {ts.stat().st_size / 1e6:.3g} MB, {rows} of {traj.t.size} "
               f"output times ({thin}{', window ends kept' if every or dt_out else ''}) x {cols} "
               f"columns ({', '.join(qs) if select else 'every state'})")
    if select is None and every is None and dt_out is None and rows * cols > 10_000_000:
        click.echo("note: a large table; --save (columns, e.g. --save dg,buses) and --every N or "
                   "--dt-out T (times) write less; summary.json is computed from the whole run "
                   "either way")


@cli.command("compare")
@click.argument("case")
@click.option("--controllers", "-c", default=",".join(ct.name for ct in SHIPPED), show_default=True,
              help="Comma-separated controller specs: a controller (one of `dcmg controllers`, "
                   "a plug-in's too) for every DG, 'case' for the case's own, or one name per DG "
                   "joined by '/' (nested/droop/nested/droop). Default: every shipped "
                   "controller.")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--t-end", type=float, default=None, help="Stop time [s] (default: the scenario's).")
@click.option("--out", "out", default=None, type=SafePath(file_okay=False),
              help="Output directory (default: out/compare-<case>-<scheme>).")
@tolerances
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--interactive", is_flag=True,
              help="Also write comparison.html: every quantity interactive (plotly, offline).")
@click.option("--json", "as_json", is_flag=True, help="Print comparison.json to stdout.")
@guard
def compare_cmd(case, controllers, scheme, sets, t_end, out, rtol, atol, no_figures, interactive,
                as_json):
    """Simulate CASE under each controller (same grid, same events) and tabulate the metrics:
    DG-voltage and bus-voltage containment, sharing spread, settling, current peaks and the
    average-voltage error. Four controllers over paper4's 400 s take about 0.2 s after the
    one-time compilation (about 5.4 s wall and CPU from the shell, figures included, on a quiet
    2-core machine)."""
    from pathlib import Path

    from ..analysis.compare import compare
    from ..io import check_output_dir, to_json

    c = load(case, scheme, sets)
    specs = [x.strip() for x in controllers.split(",") if x.strip()]
    out = Path(out) if out is not None else Path("out") / ("compare-" + c.name
                                                + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)
    cmp = compare(c, specs, t_end=t_end, rtol=rtol, atol=atol)
    cmp.save(out, figures=not no_figures, interactive=interactive)
    if as_json:
        click.echo(to_json(cmp.to_dict()))
        return
    df = cmp.to_frame()
    click.echo(f"{c.label}: {len(specs)} controllers, band [{c.controller.V_min:.6g}, "
               f"{c.controller.V_max:.6g}] V; {sum(cmp.wall_s.values()):.2f} s of simulation")
    cols = [("u in band", "u_contained", "{}"), ("u min", "u_min", "{:.5g}"),
            ("u max", "u_max", "{:.5g}"), ("buses in band", "bus_contained", "{}"),
            ("spread max", "sharing_spread_max", "{:.2e}"),
            ("settling max [s]", "settling_max_s", "{:.3g}"),
            ("overshoot [pu]", "current_overshoot_pu", "{:.3g}"),
            ("|avg V err| [V]", "avg_voltage_error_max", "{:.3g}"),
            ("wall [s]", "wall_s", "{:.3f}"), ("certificate", "certificate", "{}")]
    click.echo(f"{'controller':26s}" + "".join(f"{h:>17s}" for h, _, _ in cols))
    for spec, r in df.iterrows():
        cells = []
        for _, key, f in cols:
            v = r.get(key)
            missing = v is None or (isinstance(v, float) and np.isnan(v))
            cells.append(f"{'-' if missing else f.format(v):>17s}")
        click.echo(f"{spec[:26]:26s}" + "".join(cells))
        if r["error"]:
            err = str(r["error"])
            click.echo(f"  {spec}: " + (err if err.startswith("not run:") else f"run failed: {err}"))
    click.echo(f"results in {out}/ (comparison.csv, comparison_windows.csv, comparison.json"
               + (", compare_<quantity>.png" if not no_figures else "")
               + (", comparison.html" if interactive else "") + ")")


@cli.command("equilibrium")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--at", type=float, default=None,
              help="Operating state of the scenario at this time [s] (default: normal operation).")
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
@click.option("--out", default=None, type=SafePath(file_okay=False),
              help="Also write equilibrium.json and equilibrium.csv here.")
@guard
def equilibrium_cmd(case, scheme, sets, at, as_json, out):
    """Equilibrium of CASE by a Newton-type solve of the full model."""
    from ..analysis.equilibrium import equilibrium
    from ..io import check_output_dir, to_json

    c = load(case, scheme, sets)
    if out:
        check_output_dir(out)
    try:
        eq = equilibrium(c, at=at)
    except NonUniqueEquilibrium as e:
        if as_json:
            click.echo(to_json({"case": c.name, "scheme": c.variant, "unique": False,
                                "message": str(e)}))
        raise
    if out:
        eq.save(out)
    d = eq.to_dict()
    if as_json:
        click.echo(to_json(d))
        return
    df = eq.to_frame()
    click.echo(f"{c.label}: equilibrium ({'normal operation' if at is None else f't = {at:g} s'}); "
               f"residual {d['residual']:.2e} (max abs RHS), solver {d['solver']['method']}")
    click.echo(df.to_string(float_format=lambda x: f"{x:.6g}"))
    click.echo(f"sharing spread {d['sharing_spread']:.3e}, lambda spread {d['lambda_spread']:.3e}, "
               f"DG voltages within band: {'yes' if d['voltage_ok'] else 'NO'}, bus voltages: "
               f"{'yes' if d['bus_voltage_ok'] else 'NO'}")
    if d["conditioning"]:
        click.echo(f"note: {d['conditioning']}")
    for line in eq.constant_power_lines():
        click.echo(line)
