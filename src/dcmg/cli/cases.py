"""Making cases: ``import`` (MATPOWER, pandapower) and ``generate`` (synthetic feeders)."""

from __future__ import annotations

import click

from ..errors import InputError
from ..version import __version__
from .common import SafePath, cli, guard


@cli.command("import")
@click.argument("file", type=SafePath(dir_okay=False))
@click.option("--dg", "dgs", multiple=True, required=True, metavar="BUS:RATING_VA",
              help="A DG on BUS rated RATING_VA; repeatable. BUS is the source's own bus "
                   "identifier: MATPOWER's bus number (BUS_I), pandapower's bus index "
                   "(net.bus.index, from 0).")
@click.option("--comm", default="ring", show_default=True,
              help="Communication graph over the DGs: ring, path, complete, or a file of 1-based "
                   "DG position pairs.")
@click.option("--out", required=True, type=SafePath(dir_okay=False), help="Case file to write.")
@click.option("--name", default=None, help="Case name (default: the file's stem).")
@click.option("--f-hz", type=float, default=60.0, show_default=True, help="L = X / (2 pi f).")
@click.option("--r-dg", type=float, default=None,
              help="DG filter R [ohm] of every DG (default: per DG, 0.5 % of its base impedance "
                   "V_n / I_rated, at any voltage level).")
@click.option("--l-dg", type=float, default=None,
              help="DG filter L [H] of every DG (default: per DG, R x 2 ms).")
@click.option("--c-bus", type=float, default=10e-6, show_default=True, help="Bus capacitance [F].")
@click.option("--branch-units", type=click.Choice(["pu", "ohm"]), default=None,
              help="MATPOWER branch R, X units (default: detected, else pu).")
@click.option("--load-units", type=click.Choice(["MW", "kW"]), default=None,
              help="MATPOWER load units (default: detected, else MW).")
@click.option("--zip", "zip_", default="1,0,0", show_default=True, metavar="Z,I,P",
              help="Shares of each load's |S| at V_n drawn as constant conductance, constant "
                   "current and constant power (>= 0, summing to 1).")
@guard
def import_cmd(file, dgs, comm, out, name, f_hz, r_dg, l_dg, c_bus, branch_units, load_units,
               zip_):
    """Import a MATPOWER case (.m, parsed as data) or a pandapower network (.json) as a DC case."""
    from ..importers import import_case, parse_dg

    kw = {k: v for k, v in (("branch_units", branch_units), ("load_units", load_units)) if v}
    from ..io import check_output_file

    check_output_file(out)
    parts = zip_.split(",")
    try:
        shares = tuple(float(x) for x in parts)
    except ValueError:
        raise InputError(f"--zip {zip_!r}: expected three numbers Z,I,P") from None
    if len(shares) != 3:
        raise InputError(f"--zip {zip_!r}: expected three numbers Z,I,P")
    raw = import_case(file, [parse_dg(d) for d in dgs], comm=comm, out=out, name=name, f_hz=f_hz,
                      R_dg=r_dg, L_dg=l_dg, C_bus=c_bus, zip_shares=shares, **kw)
    click.echo(f"wrote {out}: {len(raw['bus'])} buses, {len(raw['line'])} lines, {len(raw['dg'])} "
               f"DGs, V_n = {raw['case']['V_n']:g} V")


@cli.command("generate")
@click.option("--buses", type=int, required=True)
@click.option("--dgs", type=int, required=True)
@click.option("--meshed", type=int, default=0, show_default=True,
              help="Tie lines between neighbouring DG regions.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--t-end", type=float, default=10.0, show_default=True)
@click.option("--style", type=click.Choice(["overhead", "cable"]), default="overhead",
              show_default=True, help="overhead: chains with laterals (Baran & Wu); cable: "
                                      "many short spurs (Schweitzer's MV cable feeders).")
@click.option("--loading", type=float, default=1.0, show_default=True,
              help="Factor on every load after the design (> 1: a stressed grid).")
@click.option("--dg-ratio", type=float, default=None,
              help="Total DG rating over the load current at V_n (default: drawn in 1.3-1.8; "
                   "< 1: DGs short of the load).")
@click.option("--out", required=True, type=SafePath(dir_okay=False), help="Case file to write.")
@guard
def generate_cmd(buses, dgs, meshed, seed, t_end, style, loading, dg_ratio, out):
    """Generate a synthetic radial (or meshed) feeder a planner would accept (docs/feeders.md):
    published degree, load, conductor and DG-rating statistics, and DGs placed and sized for two
    promises. (1) The nominal equilibrium has no saturated DG, every DG and bus voltage within
    the band and a sharing spread below 1e-3. (2) The scenario's run (control from t = 1 s,
    started warm at that equilibrium's lambda and zeta; the largest load x1.25 at half time),
    at the default --t-end of 10 s, saturates no DG after the activation and ends with a sharing
    spread below 1e-2. Bus voltages in the run are not promised (the load step lowers them).
    --loading > 1 or --dg-ratio < 1 stress the grid on purpose, with no promise; when the DGs are
    loaded beyond their ratings the controller starts from lambda = 0."""
    from ..casefile import build_case
    from ..generate import feeder_statistics, generate
    from ..importers import write_case
    from ..io import check_output_file

    check_output_file(out)
    raw = generate(buses, dgs, meshed=meshed, seed=seed, t_end=t_end, style=style,
                   loading=loading, dg_ratio=dg_ratio)
    build_case(raw, out)
    st = feeder_statistics(raw)
    opts = (f"--buses {buses} --dgs {dgs} --meshed {meshed} --seed {seed} --t-end {t_end:g} "
            f"--style {style} --loading {loading:g}"
            + (f" --dg-ratio {dg_ratio:g}" if dg_ratio is not None else ""))
    ev = raw["event"][-1]
    warm = raw["scenario"].get("lambda0") == "equilibrium"
    start = ("lambda and zeta from the nominal equilibrium (scenario.lambda0)" if warm else
             "lambda from zero (the DGs loaded beyond their ratings)")
    stressed = loading > 1 or (dg_ratio is not None and dg_ratio < 1)
    promise = ("stressed on purpose (--loading > 1 or --dg-ratio < 1): nothing promised" if stressed
               else "promised (docs/feeders.md): the nominal equilibrium has no saturated DG, "
                    "every voltage in the band, a sharing\n#   spread < 1e-3; the run, with "
                    "--t-end 10, saturates no DG after t = 1 s and ends with a spread < 1e-2")
    write_case(raw, out, f"# Generated by dcmg {__version__}: dcmg generate {opts}\n"
                         f"# {raw['case']['description']} (docs/feeders.md)\n"
                         f"# scenario: control from t = 1 s with {start}; "
                         f"{ev['target'].split('.')[1]} x{ev['factor']:g} at t = {ev['t']:g} s\n"
                         f"# {promise}\n"
                         f"# degrees 1/2/3/4+: {st['degree_1']:.2f}/{st['degree_2']:.2f}/"
                         f"{st['degree_3']:.2f}/{st['degree_4_plus']:.2f}, load "
                         f"{st['load_total_kW']:.0f} kW (median {st['load_median_kW']:.0f} kW per "
                         f"bus), DG rating / load {st['dg_ratio']:.2f}")
    click.echo(f"wrote {out}: {buses} buses, {len(raw['line'])} lines, {dgs} DGs, load "
               f"{st['load_total_kW']:.0f} kW, DG rating / load {st['dg_ratio']:.2f}")
