"""Command line: parse, call the public function of the same name, print.

Exit codes: 0 success; 1 a non-unique equilibrium (an answer, not a result); 2 bad input (one line
on stderr naming the file, field, value and rule, no traceback); 3 a solver failure; 4 an internal
error (a bug: one line, please report it); 130 interrupted.
"""

from __future__ import annotations

import functools
import sys

import click
import numpy as np

from . import __version__
from .controllers.registry import set_help
from .converter import PARAMS as CONVERTER_PARAMS
from .errors import (
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_NON_UNIQUE,
    EXIT_SOLVER,
    DcmgError,
    InputError,
    ModelError,
    NonUniqueEquilibrium,
    SolverError,
    interrupted,
)

SET_HELP = ("Override a parameter: dotted PATH=VALUE, e.g. controller.tau_p=20, "
            "controller.type=droop, scale.G=5, dg.DG1.I_rated=10 (see docs/case-file.md). "
            f"Controller fields: type, {set_help()}. Converter fields (docs/model.md, Converters): "
            f"model (zero-order or averaged), {', '.join(CONVERTER_PARAMS)}. Repeatable.")


class _Path(click.Path):
    """``click.Path`` that refuses a NUL byte (the OS calls would raise ValueError) and an empty
    path (which would silently mean the current directory), in one line."""

    def convert(self, value, param, ctx):
        if isinstance(value, str) and "\x00" in value:
            self.fail(f"{value!r}: a path cannot contain a NUL byte", param, ctx)
        if isinstance(value, str) and not value.strip():
            self.fail(f"{value!r}: an empty path (give a file or directory name)", param, ctx)
        return super().convert(value, param, ctx)


#: the signal that ended the run, when one did (SIGTERM is turned into an interrupt by main())
_TERMINATED: list[int] = []


def _on_sigterm(signum, frame):
    """SIGTERM as an interrupt: the running command unwinds (locks released, finished work
    kept, clusters closed) and exits 143 with one line."""
    _TERMINATED.append(signum)
    raise KeyboardInterrupt


#: click's "no arguments: show the help" (click >= 8.2; none before)
_NO_ARGS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


class _Group(click.Group):
    """The command group, with click's usage errors (an unknown option, a missing argument, a value
    of the wrong type) in the project's one-line format, exit 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _NO_ARGS_HELP as e:      # bare `dcmg`: the help, as click shows it
            e.show()
            sys.exit(e.exit_code)
        except click.UsageError as e:
            cmd = e.ctx.command_path if e.ctx is not None else (prog_name or "dcmg")
            _fail(" ".join(f"{cmd}: {e.format_message()} (see {cmd} --help)".split()), EXIT_INPUT)
        except click.ClickException as e:
            _fail(" ".join(e.format_message().split()), e.exit_code)
        except click.exceptions.Abort:
            _fail("interrupted", 130)
        code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
        if standalone_mode:
            sys.exit(code)
        return rv


def _environmental(e: OSError) -> bool:
    """An OSError the machine caused, not dcmg: a full disk or quota, a file-size or open-file
    limit, a read-only file system, permissions, an I/O error, the network."""
    import errno

    return isinstance(e, ConnectionError | TimeoutError) or e.errno in {
        errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM,
        errno.EIO, errno.EMFILE, errno.ENFILE, errno.ENAMETOOLONG, errno.ENOMEM}


def _fail(msg: str, code: int):
    click.echo(f"dcmg: error: {msg}", err=True)
    sys.exit(code)


def _guard(fn):
    """Turn every failure into one line on stderr with its exit code (errors.py); numpy's
    floating-point warnings and other warnings never reach the terminal (the solvers check their
    results for non-finite values themselves)."""

    @functools.wraps(fn)
    def wrapper(*a, **kw):
        import warnings

        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                return fn(*a, **kw)
        except (InputError, ModelError) as e:
            _fail(str(e), EXIT_INPUT)
        except NonUniqueEquilibrium as e:
            _fail(str(e), EXIT_NON_UNIQUE)
        except SolverError as e:
            _fail(f"solver: {e}", EXIT_SOLVER)
        except DcmgError as e:
            _fail(str(e), EXIT_SOLVER)
        except KeyboardInterrupt:
            if _TERMINATED:
                _fail("terminated (SIGTERM): what was finished is kept", 128 + _TERMINATED[0])
            _fail("interrupted", 130)
        except BrokenPipeError:  # the reader went away (dcmg ... | head): stop quietly
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(141)
        except OSError as e:
            if not _environmental(e):
                _fail(f"internal error ({type(e).__name__}: {e}); please report it with the "
                      "command line", EXIT_INTERNAL)
            where = f"{e.filename}: " if getattr(e, "filename", None) else ""
            _fail(f"{where}{e.strerror or e} ({type(e).__name__}: the system refused)", EXIT_INPUT)
        except (RecursionError, MemoryError) as e:
            _fail(f"the input is too large or too deeply nested to process ({type(e).__name__})",
                  EXIT_INPUT)
        except Exception as e:  # a bug in dcmg: one line, never a traceback
            if interrupted(e):  # an interrupt that landed inside compiled code
                if _TERMINATED:
                    _fail("terminated (SIGTERM): what was finished is kept", 128 + _TERMINATED[0])
                _fail("interrupted", 130)
            _fail(f"internal error ({type(e).__name__}: {e}); please report it with the command "
                  "line", EXIT_INTERNAL)

    return wrapper


def _overrides(pairs: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for p in pairs:
        if "=" not in p:
            raise InputError(f"--set {p!r}: expected PATH=VALUE (for example controller.tau_p=20)")
        k, v = p.split("=", 1)
        out[k.strip()] = v
    return out


def _load(case, scheme, sets):
    from .casefile import load_case

    return load_case(case, scheme=scheme, overrides=_overrides(sets))


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="dcmg")
def cli():
    """dcmg: cyber-physical DC microgrids with nested nonlinear distributed control."""


def sweep_values(spec: str, source: str = "", option: str = "--sweep",
                 max_n: int = 100_000) -> tuple[str, np.ndarray]:
    """Parse ``PATH=START:STOP:N[:log]`` into ``(path, values)``, with at most ``max_n`` values
    (checked before they are made); errors name ``option`` (``--shares`` gives ``START:STOP:N``)."""
    shown = spec if option == "--sweep" else spec.split("=", 1)[-1]
    where = f"{source}: {option} {shown!r}" if source else f"{option} {shown!r}"
    if "=" not in spec:
        raise InputError(f"{where}: expected PATH=START:STOP:N[:log]")
    path, rng = spec.split("=", 1)
    parts = rng.split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("log", "lin")):
        raise InputError(f"{where}: expected PATH=START:STOP:N[:log]")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise InputError(f"{where}: START and STOP must be numbers and N an integer") from None
    if n < 1 or not (np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{where}: need finite START, STOP and N >= 1")
    if n > max_n:
        raise InputError(f"{where}: N = {n}: at most {max_n} values")
    if len(parts) == 4 and parts[3] == "log":
        if a <= 0 or b <= 0:
            raise InputError(f"{where}: a log sweep needs START > 0 and STOP > 0")
        return path.strip(), np.geomspace(a, b, n)
    return path.strip(), np.linspace(a, b, n)





class _Atol(click.ParamType):
    """``--atol``: a number, or per state group ``A=1e-6,V=1e-5,ctrl=1e-8`` (block names too)."""

    name = "ATOL"

    def convert(self, value, param, ctx):
        if isinstance(value, (float, int, dict)):
            return value
        from .integrate import atol_keys

        try:
            return float(value)
        except ValueError:
            pass
        out = {}
        for item in str(value).split(","):
            key, eq, num = item.partition("=")
            key = key.strip()
            if not eq or key not in atol_keys():
                self.fail(f"{item.strip()!r}: give a number or GROUP=NUMBER pairs, GROUP one of "
                          f"{', '.join(atol_keys())}", param, ctx)
            try:
                out[key] = float(num)
            except ValueError:
                self.fail(f"{item.strip()!r}: {num.strip()!r} is not a number", param, ctx)
        return out


def _tolerances(f):
    """The integrator's ``--rtol`` / ``--atol`` options (one declaration for every command that
    simulates)."""
    f = click.option("--atol", type=_Atol(), default=1e-6, show_default=True,
                     help="Absolute tolerance [SI units of each state], in [1e-15, 1]; or per "
                          "state group: A=1e-6,V=1e-5,ctrl=1e-8 (amperes, volts, controller "
                          "states; block names such as lambda or V_N too), the rest 1e-6.")(f)
    return click.option("--rtol", type=float, default=1e-6, show_default=True,
                        help="Relative tolerance, in [1e-12, 1e-2].")(f)


@cli.command("cases")
@_guard
def cases_cmd():
    """List the built-in cases."""
    from . import cases

    for name, desc in cases().items():
        click.echo(f"{name:10s} {desc}")


@cli.command("controllers")
@click.option("--plugin", multiple=True, metavar="FILE.py", is_eager=True, expose_value=False,
              callback=lambda c, p, v: _load_plugins(c, p, v),
              help="A Python file defining controllers of your own; repeatable.")
@click.option("--markdown", is_flag=True, help="The docs' tables (Markdown) instead of text.")
@_guard
def controllers_cmd(markdown):
    """List the controllers (shipped and from --plugin files): states, parameters and source.

    The parameter table is the one docs/case-file.md shows, generated from the registry, so a
    plug-in's parameters are documented the same way: `dcmg controllers --plugin FILE.py
    --markdown`."""
    from .controllers.registry import CONTROLLERS, controllers_table, markdown_table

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
@click.option("--out", "out", default=None, type=_Path(file_okay=False),
              help="Output directory (default: out/<case>-<scheme>).")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet"]), default="csv",
              show_default=True, help="Time-series table format.")
@_tolerances
@click.option("--method", type=click.Choice(["auto", "rodas4", "rodas3", "ros34pw2", "radau",
                                            "bdf"]),
              default="auto", show_default=True,
              help="Integrator: dcmg's Rosenbrock methods (auto = rodas4), or scipy's Radau or "
                   "BDF with the same analytic Jacobian as a cross-check (slower).")
@click.option("--max-steps", type=click.IntRange(min=1), default=1_000_000, show_default=True,
              help="Step limit per event window.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG panels.")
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
@_guard
def simulate_cmd(case, scheme, sets, t_end, out, fmt, rtol, atol, method, max_steps, no_figures,
                 select, every, dt_out, as_json):
    """Simulate CASE (built-in name or TOML file) through its event scenario. The time series
    holds every state at every output time unless --save, --every or --dt-out say otherwise
    (a generated 3,000-bus feeder: 6,180 columns, 261 MB of Parquet; docs/model.md)."""
    from pathlib import Path

    from .io import check_output_dir, to_json
    from .simulate import simulate

    if every is not None and dt_out is not None:
        raise InputError("--every and --dt-out: give one of them")
    c = _load(case, scheme, sets)
    out = Path(out) if out is not None else Path("out") / (c.name + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)                 # before the computation, not after it
    if select is not None:                # the names, before the computation
        from .trajectory import output_quantities

        output_quantities(c, select)
    progress = _progress_bar(c.scenario.t_end if t_end is None else t_end)
    try:
        with progress as cb:
            traj = simulate(c, t_end=t_end, rtol=rtol, atol=atol, progress=cb, method=method,
                            max_steps=max_steps)
    except SolverError as e:  # keep what was computed, marked incomplete, and say where
        part = getattr(e, "partial", None)
        if part is not None and part.t.size:
            from .io import save

            save(out, lambda d: part.write(d, fmt=fmt, figures=False, select=select, every=every,
                                           dt=dt_out), complete=False)
            raise SolverError(f"{e} (the trajectory up to t = {part.t[-1]:.6g} s is in {out}/, "
                              "marked incomplete in its manifest)") from None
        raise
    paths = traj.save(out, fmt=fmt, figures=not no_figures, select=select, every=every,
                      dt=dt_out)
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
    from .plotting import PANELS

    click.echo(f"results in {out}/ (timeseries.{fmt}, summary.json"
               + ("".join(f", {k}.png" for k in PANELS) + ")" if not no_figures else ")"))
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


@cli.command("cpl-sweep")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--shares", default="0:1:11", show_default=True, metavar="START:STOP:N",
              help="Constant-power shares of every load's nominal demand, in [0, 1].")
@click.option("--no-simulate", is_flag=True, help="Skip the scenario runs (equilibria and modes "
                                                  "only).")
@click.option("--no-limit", is_flag=True, help="Skip the bisection for the stability limit.")
@click.option("--out", "out", default=None, type=_Path(file_okay=False),
              help="Output directory (default: out/cpl-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print cpl_sweep.json to stdout.")
@_guard
def cpl_sweep_cmd(case, scheme, sets, shares, no_simulate, no_limit, out, as_json):
    """Turn a growing share of every load of CASE into constant power (same demand at V_n) and
    report, per share, the equilibrium's loadability limit, the rightmost mode and the scenario's
    containment and sharing, and the share where small-signal stability is lost. paper4 Scheme 4
    with 11 shares takes about 15 s wall and CPU on a quiet 2-core machine."""
    from pathlib import Path

    from .analysis.constant_power import cpl_sweep
    from .io import check_output_dir, to_json

    c = _load(case, scheme, sets)
    from .analysis.constant_power import SHARES_MAX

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


@cli.command("converter-sweep")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--f-v", "f_v", default="0.01:300:16", show_default=True, metavar="START:STOP:N",
              help="Voltage-loop bandwidths [Hz], log-spaced (below converter.f_i).")
@click.option("--no-simulate", is_flag=True, help="Skip the scenario runs.")
@click.option("--out", "out", default=None, type=_Path(file_okay=False),
              help="Output directory (default: out/converter-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print converter_sweep.json to stdout.")
@_guard
def converter_sweep_cmd(case, scheme, sets, f_v, no_simulate, out, as_json):
    """Put every DG of CASE on the averaged buck converter with inner voltage and current loops
    and sweep the voltage-loop bandwidth: per bandwidth the rightmost mode and the fast
    subsystem's slowest time constant epsilon (Assumption 2) beside the zero-order model's, the
    bandwidth below which the inner loops slow it by more than 10 %, and the scenario with either
    converter model. paper4 Scheme 4 with the defaults takes about 5 s wall and CPU on a quiet
    2-core machine."""
    from pathlib import Path

    from .analysis.inner_loops import converter_sweep
    from .io import check_output_dir, to_json

    c = _load(case, scheme, sets)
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
@click.option("--d-max", type=float, default=10.0, show_default=True,
              help="Largest common link delay searched [s].")
@click.option("--no-simulate", is_flag=True, help="Skip the simulation checks at 0.9 and 1.1 "
                                                  "times the margin.")
@click.option("--out", "out", default=None, type=_Path(file_okay=False),
              help="Output directory (default: out/delay-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print delay_margin.json to stdout.")
@_guard
def delay_margin_cmd(case, scheme, sets, d_max, no_simulate, out, as_json):
    """The common transport delay of every communication link at which CASE loses small-signal
    stability: rightmost roots of the delayed characteristic equation over a scan of delays, then
    bisection, and nudged simulations with the delayed links just below and above the margin.
    paper4 Scheme 4 takes about 4 s wall and CPU on a quiet 2-core machine (no margin up to
    10 s), and so does --set controller.tau_d=0.2 (a margin of 0.79 s, checked by simulation)."""
    from pathlib import Path

    from .analysis.delays import delay_margin
    from .io import check_output_dir, to_json

    c = _load(case, scheme, sets)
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
@click.option("--samples", type=click.IntRange(1, 100_000), default=16, show_default=True,
              help="Random initial states.")
@click.option("--box", default=None, metavar="GROUP=HALF,...",
              help="Half-widths of the box around the equilibrium in units of each state's scale "
                   "(default I=1,V=0.5,v=1,lambda=2,zeta=2,x=0: currents in ratings, voltages in "
                   "V_n, v in D; docs/studies.md).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--t-end", type=float, default=None,
              help="Length of each run [s] (default: 10 slowest time constants, 10 s to 1e7 s).")
@click.option("--reach-tol", type=float, default=1e-3, show_default=True,
              help="Final scaled RMS distance below which a sample has reached the equilibrium.")
@click.option("--no-certificate", is_flag=True, help="Skip the certificate set beside.")
@click.option("--out", "out", default=None, type=_Path(file_okay=False),
              help="Output directory (default: out/probe-<case>-<scheme>).")
@click.option("--json", "as_json", is_flag=True, help="Print probe.json to stdout.")
@_guard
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

    from .analysis.probe import DEFAULT_BOX, probe
    from .io import check_output_dir, to_json

    c = _load(case, scheme, sets)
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


@cli.command("study")
@click.argument("study_file", metavar="STUDY.toml", type=_Path(dir_okay=False))
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="A running Dask scheduler (tcp://host:8786); default: a local cluster.")
@click.option("--workers", type=click.IntRange(1, 4096), default=None,
              help="Workers of the local cluster (default: one per core).")
@click.option("--serial", is_flag=True, help="Run every point in this process, without Dask.")
@click.option("--out", default=None, type=_Path(file_okay=False),
              help="Results directory (default: out/study-<name>).")
@click.option("--resume", is_flag=True, help="Continue the study in --out: compute only the "
                                               "points without a row.")
@click.option("--chunk", type=click.IntRange(1, 10_000), default=None,
              help="Points per task (default: the study's, 'auto' = about 20 tasks per worker).")
@click.option("--connect-timeout", type=click.FloatRange(0.1, 3600), default=15.0,
              show_default=True,
              help="How long to try reaching --scheduler, to wait for its first worker, and to "
                   "wait when it has none left [s].")
@_guard
def study_cmd(study_file, scheduler, workers, serial, out, resume, chunk, connect_timeout):
    """Run the study in STUDY.toml (docs/studies.md): a base case, parameters to vary over a grid
    or at random (any dotted path, the scheme, or an analysis option), one analysis per point
    (simulate, equilibrium, certify, eig, compare, probe) and the metrics to keep. Points run on a
    Dask local cluster (or at --scheduler ADDRESS), and each finished point is written to a
    partitioned Parquet store in --out with its parameters, metrics, status, error and run time;
    a failing point is recorded and the study goes on; --resume skips what is done. A 2,000-point
    eigenvalue study of paper4 takes about 42 s wall on 2 workers on a quiet 2-core machine
    (python benchmarks/bench_study.py)."""
    from .studies import load_study, study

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


@cli.command("study-plot")
@click.argument("directory", type=_Path(file_okay=False))
@click.argument("metric")
@click.option("--x", "x", default=None, metavar="PARAM", help="Parameter on the x axis (lines).")
@click.option("--y", "y", default=None, metavar="PARAM",
              help="Second parameter (with --x: a heat map of the mean).")
@click.option("--by", default=None, metavar="PARAM", help="One line per value of this parameter.")
@click.option("--out", default=None, type=_Path(dir_okay=False),
              help="Figure file (default: DIRECTORY/plots/<metric>[-<x>][-<y>].png); the "
                   "aggregated table is written beside it as a .csv of the same name.")
@_guard
def study_plot_cmd(directory, metric, x, y, by, out):
    """Plot METRIC of the study in DIRECTORY against one parameter (--x; lines, one per --by
    value, with the min-max band over the other parameters), two (--x and --y: a heat map of the
    mean) or none (a histogram over the points). The aggregated table (mean, min, max, count)
    goes to a CSV beside the figure; it is printed when it has at most 20 rows, else a summary:
    min, median and max of the mean and the three lowest and highest rows."""
    from pathlib import Path

    from .io import check_output_file, save_figure, write_frame
    from .studies import open_study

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
    save_figure(fig, check_output_file(path))
    write_frame(agg, table)
    click.echo(res.describe(agg, metric))
    click.echo(f"table: {table} ({len(agg)} rows: mean, min, max, count)")
    click.echo(f"figure: {path}")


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


@cli.command("compare")
@click.argument("case")
@click.option("--controllers", "-c", default=",".join(("nested", "predecessor", "droop",
                                                       "secondary")), show_default=True,
              help="Comma-separated controller specs: a controller (nested, predecessor, droop, "
                   "secondary) for every DG, 'case' for the case's own, or one name per DG "
                   "joined by '/' (nested/droop/nested/droop).")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--t-end", type=float, default=None, help="Stop time [s] (default: the scenario's).")
@click.option("--out", "out", default=None, type=_Path(file_okay=False),
              help="Output directory (default: out/compare-<case>-<scheme>).")
@_tolerances
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--json", "as_json", is_flag=True, help="Print comparison.json to stdout.")
@_guard
def compare_cmd(case, controllers, scheme, sets, t_end, out, rtol, atol, no_figures, as_json):
    """Simulate CASE under each controller (same grid, same events) and tabulate the metrics:
    DG-voltage and bus-voltage containment, sharing spread, settling, current peaks and the
    average-voltage error. Four controllers over paper4's 400 s take about 0.2 s after the
    one-time compilation (about 5.4 s wall and CPU from the shell, figures included, on a quiet
    2-core machine)."""
    from pathlib import Path

    from .analysis.compare import compare
    from .io import check_output_dir, to_json

    c = _load(case, scheme, sets)
    specs = [x.strip() for x in controllers.split(",") if x.strip()]
    out = Path(out) if out is not None else Path("out") / ("compare-" + c.name
                                                + (f"-{c.variant}" if c.variant else ""))
    check_output_dir(out)
    cmp = compare(c, specs, t_end=t_end, rtol=rtol, atol=atol)
    cmp.save(out, figures=not no_figures)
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
            click.echo(f"  {spec}: run failed: {r['error']}")
    click.echo(f"results in {out}/ (comparison.csv, comparison_windows.csv, comparison.json"
               + (", compare_<quantity>.png)" if not no_figures else ")"))


@cli.command("equilibrium")
@click.argument("case")
@click.option("--scheme", "-s", default=None, help="Variant of the case (paper4: 1..5, pi).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--at", type=float, default=None,
              help="Operating state of the scenario at this time [s] (default: normal operation).")
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
@click.option("--out", default=None, type=_Path(file_okay=False),
              help="Also write equilibrium.json and equilibrium.csv here.")
@_guard
def equilibrium_cmd(case, scheme, sets, at, as_json, out):
    """Equilibrium of CASE by a Newton-type solve of the full model."""
    from .analysis.equilibrium import equilibrium
    from .io import check_output_dir, to_json

    c = _load(case, scheme, sets)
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


@cli.command("certify")
@click.argument("case")
@click.option("--scheme", "-s", default=None,
              help="Variant of the case; 'all' runs every numbered scheme (Case Study 1).")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help=SET_HELP)
@click.option("--lambda-min", type=float, default=-2.0, show_default=True)
@click.option("--lambda-max", type=float, default=2.0, show_default=True)
@click.option("--points", type=int, default=201, show_default=True,
              help="Points on the consensus line and on each one-DG sweep.")
@click.option("--samples", type=int, default=2000, show_default=True, help="Random points in the box.")
@click.option("--no-search", is_flag=True, help="Skip the worst-case search.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--threshold", type=float, default=10.0, show_default=True,
              help="Required min(tau_p, tau_d) / epsilon for Assumption 2.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
@click.option("--out", default=None, type=_Path(file_okay=False),
              help="Write certificate.json, points.csv and monotonicity.png here.")
@_guard
def certify_cmd(case, scheme, sets, lambda_min, lambda_max, points, samples, no_search, seed,
                threshold, as_json, out):
    """Check the stability certificate (Assumptions 1, 2, 4, Theorem 2 bounds) of CASE."""
    from .analysis.certificate import certify
    from .io import check_output_dir, to_json
    from .paper.studies import case_study_1

    if out:
        check_output_dir(out)

    kw = dict(lambda_min=lambda_min, lambda_max=lambda_max, points=points, samples=samples,
              search=not no_search, seed=seed, threshold=threshold)
    if scheme == "all":
        cs = case_study_1(case, overrides=_overrides(sets), **kw)
        if out:
            cs.save(out)
        if as_json:
            click.echo(to_json(cs.to_dict()))
            return
        df = cs.to_frame()
        for s, r in df.iterrows():
            click.echo(f"scheme {s}: Assumption 4 {r['assumption4']} (min eig {r['min_eig']:.3e}, "
                       f"witness {_fmt_lam(r['witness_lambda'])}); Assumption 2 {r['assumption2']} "
                       f"(epsilon {r['epsilon_s']:.3g} s)")
            click.echo(f"          paper: {r['paper_says'] or '-'} -> {r['agreement']}")
        return
    c = _load(case, scheme, sets)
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
               f"{a4['min_eig']:.3e} at {_fmt_lam(a4['min_lambda'])}, diagonal-dominance margin "
               f"{a4['diag_dominance_margin']:.3e}, {a4['points']} points"
               + (f", {a4['not_converged']} not converged" if a4["not_converged"] else ""))
    for name, st in a4["sets"].items():
        if "min_eig" in st:
            click.echo(f"      {name:11s} {st['points']:6d} points, min eigenvalue {st['min_eig']:.3e}")
    click.echo(f"  Theorem 2 bounds: nu = {b['nu']:.3g}, Phi = {b['Phi']:.3g}, gamma = {b['gamma']:.3g}, "
               f"rate = {b['rate']:.3g} (at the equilibrium: nu = {b['at_equilibrium']['nu']:.3g}, "
               f"Phi = {b['at_equilibrium']['Phi']:.3g}, rate = {b['at_equilibrium']['rate']:.3g}); "
               "the rate is the fast (boundary-layer) subsystem's, not the whole loop's; the "
               "verdict covers Assumptions 1, 2 and 4, the bounds are reported beside it")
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
@click.option("--out", default=None, type=_Path(file_okay=False),
              help="Write eigen.json, modes.csv, participation.csv, linear_model.npz/.mat and plots.")
@_guard
def eig_cmd(case, scheme, sets, sweep_spec, tie, opname, at, state_at, delay, as_json, out):
    """Small-signal analysis of CASE: modes at the equilibrium, eigenvalue loci of a sweep, or
    with --delay the rightmost roots with every communication link delayed."""
    from .analysis.eigen import eig, sweep
    from .io import check_output_dir, save, to_json

    c = _load(case, scheme, sets)
    if out:
        check_output_dir(out)
    if delay is not None:
        if sweep_spec or at is not None or state_at is not None or opname != "normal":
            raise InputError(f"{c.source}: --delay takes the normal operating point, without "
                             "--sweep, --at or --state-at")
        from .analysis.delays import delay_eig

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
        return
    er = eig(c, operating_point=opname, at=at, state_at=state_at)
    if not c.network.link_model.ideal_links.all() and not as_json:
        click.echo("note: the case's links are sampled or delayed; these modes are for ideal "
                   "links (--delay case analyses its links)", err=True)
    sw = None
    if sweep_spec:
        path, values = sweep_values(sweep_spec, c.source)
        from .casefile import rebuild

        for p in (path, *tie):  # validate the paths and the range ends before the sweep
            for v in (values[0], values[-1]):
                rebuild(c, {p: float(v)})
        with _progress_bar(values.size) as cb:
            sw = sweep(c, path, values, tie=list(tie), operating_point=opname, at=at,
                       state_at=state_at, progress=(lambda k, n: cb(k, n)) if cb else None)
    if out:  # one output unit for the modes and the sweep
        save(out, er.write, *([sw.write] if sw else []))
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
    click.echo(("equilibrium:  " if er.equilibrium else "state:        ")
               + "  ".join(f"lambda[{k}] = {v:.4f}" for k, v in eqt["lambda"].items()))
    click.echo("              " + "  ".join(f"zeta[{k}] = {v:.2f}" for k, v in eqt["zeta"].items()))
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


@cli.command("import")
@click.argument("file", type=_Path(dir_okay=False))
@click.option("--dg", "dgs", multiple=True, required=True, metavar="BUS:RATING_VA",
              help="A DG on BUS rated RATING_VA; repeatable. BUS is the source's own bus "
                   "identifier: MATPOWER's bus number (BUS_I), pandapower's bus index "
                   "(net.bus.index, from 0).")
@click.option("--comm", default="ring", show_default=True,
              help="Communication graph over the DGs: ring, path, complete, or a file of 1-based "
                   "DG position pairs.")
@click.option("--out", required=True, type=_Path(dir_okay=False), help="Case file to write.")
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
@_guard
def import_cmd(file, dgs, comm, out, name, f_hz, r_dg, l_dg, c_bus, branch_units, load_units,
               zip_):
    """Import a MATPOWER case (.m, parsed as data) or a pandapower network (.json) as a DC case."""
    from .importers import import_case, parse_dg

    kw = {k: v for k, v in (("branch_units", branch_units), ("load_units", load_units)) if v}
    from .io import check_output_file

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
@click.option("--out", required=True, type=_Path(dir_okay=False), help="Case file to write.")
@_guard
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
    from .casefile import build_case
    from .generate import feeder_statistics, generate
    from .importers import write_case
    from .io import check_output_file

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


@cli.command("reproduce")
@click.option("--out", default="out/reproduce", show_default=True, type=_Path(file_okay=False))
@click.option("--only", default=None, help="Comma-separated case studies: CS1,CS2,CS3,CS4,GES,INTRO,BEYOND.")
@click.option("--quick", is_flag=True,
              help="Coarser certificate grids and sweeps (measured on a quiet 2-core machine, "
                   "warm: about 87 s instead of 130 s).")
@click.option("--no-sensitivity", is_flag=True,
              help="Skip rerunning the unreproduced claims under the alternative completions.")
@_guard
def reproduce_cmd(out, only, quick, no_sensitivity):
    """Run the paper's case studies 1-4, check every claim and write the report (index.html,
    figures, tables): the conclusion, the claims with their rules and verdicts, and how each
    unreproduced verdict moves under the alternative completions of the paper's open choices."""
    import time

    from .io import check_output_dir
    from .reproduce import reproduce

    check_output_dir(out)
    names = only.split(",") if only else None
    t0 = time.perf_counter()
    with _StepProgress() as progress:
        r = reproduce(out, only=names, quick=quick, progress=progress,
                      sensitivity=not no_sensitivity)
    df = r.claims_frame()
    for _, c in df.iterrows():
        click.echo(f"{c['verdict']:15s} {c['id']:22s} {c['measured'][:90]}")
    click.echo(r.headline.summary())
    click.echo(f"{time.perf_counter() - t0:.0f} s; report: {out}/index.html")


class _StepProgress:
    """Progress of ``reproduce``'s steps: a rich bar per step on a terminal, one line per finished
    step otherwise (CI logs)."""

    def __init__(self):
        import time

        self._time = time.perf_counter
        self.tty = sys.stderr.isatty()
        self.tasks, self.started, self.finished = {}, {}, set()
        self.last = self._time()    # steps run one after another: one starts when the last ended

    def __enter__(self):
        if self.tty:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                Progress,
                TaskProgressColumn,
                TextColumn,
                TimeElapsedColumn,
            )

            self.p = Progress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(),
                              TimeElapsedColumn(), console=Console(stderr=True), transient=False)
            self.p.__enter__()
        return self

    def __exit__(self, *exc):
        if self.tty:
            return self.p.__exit__(*exc)
        return False

    def __call__(self, task: str, done: float, total: float):
        if task in self.finished and done < total:   # the same step run again
            self.finished.discard(task)
            del self.started[task]
        if task not in self.started:
            self.started[task] = self.last
            if self.tty:
                self.tasks[task] = self.p.add_task(task, total=max(float(total), 1e-12))
        if self.tty and task not in self.finished:
            self.p.update(self.tasks[task], completed=float(done), total=max(float(total), 1e-12))
        if done >= total and task not in self.finished:
            self.finished.add(task)
            line = f"  {task}: {self._time() - self.started[task]:.1f} s"
            if self.tty:  # the finished step leaves a line above the live bars
                self.p.remove_task(self.tasks[task])
                self.p.console.print(line, highlight=False)
            else:
                click.echo(line, err=True)
        self.last = self._time()


def _fmt_lam(x):
    if x is None or (isinstance(x, float) and x != x):
        return "-"
    return "[" + ", ".join(f"{v:.3f}" for v in x) + "]"


class _NoBar:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


class _RichBar:
    def __init__(self, total):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.total = total
        self.p = Progress(TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.0f}/"
                          "{task.total:.0f} s"), TimeElapsedColumn(), transient=True,
                          console=Console(stderr=True))

    def __enter__(self):
        self.p.__enter__()
        self.task = self.p.add_task("sim", total=self.total)
        return lambda t, T: self.p.update(self.task, completed=t)

    def __exit__(self, *exc):
        return self.p.__exit__(*exc)


def _progress_bar(total):
    return _RichBar(total) if sys.stderr.isatty() else _NoBar()


class _PluginError(click.ClickException):
    exit_code = EXIT_INPUT


def _load_plugins(ctx, param, values):
    """``--plugin FILE.py``: register the file's controllers before anything else is read."""
    from .plugins import load_plugin

    for v in values or ():
        try:
            load_plugin(v)
        except InputError as e:
            raise _PluginError(str(e)) from None


PLUGIN_HELP = ("A Python file defining controllers of your own (docs/controllers.md, Writing a "
               "controller): they become controller types like the shipped ones. Repeatable.")

for _cmd in cli.commands.values():      # every command that reads a case, and study
    if _cmd.name == "study" or any(p.name == "sets" for p in _cmd.params):
        _cmd.params.insert(1, click.Option(["--plugin"], multiple=True, metavar="FILE.py",
                                           is_eager=True, expose_value=False,
                                           callback=_load_plugins, help=PLUGIN_HELP))


def main(argv=None):
    """Entry point of the ``dcmg`` console script (SIGTERM unwinds like Ctrl-C: :func:`_on_sigterm`)."""
    import signal

    signal.signal(signal.SIGTERM, _on_sigterm)
    cli.main(args=argv, prog_name="dcmg")


if __name__ == "__main__":
    main()
