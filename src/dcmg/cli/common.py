"""What every command shares: the command group, the one-line error guard and its exit codes,
case loading with ``--set``, path and tolerance options, progress bars and ``--plugin``.

Exit codes: 0 success; 1 a non-unique equilibrium (an answer, not a result); 2 bad input (one line
on stderr naming the file, field, value and rule, no traceback); 3 a solver failure; 4 an internal
error (a bug: one line, please report it); 130 interrupted.
"""

from __future__ import annotations

import functools
import sys

import click
import numpy as np

from ..components.converter import PARAMS as CONVERTER_PARAMS
from ..controllers.registry import set_help
from ..errors import (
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
from ..version import __version__

SET_HELP = ("Override a parameter: dotted PATH=VALUE, e.g. controller.tau_p=20, "
            "controller.type=droop, scale.G=5, dg.DG1.I_rated=10 (see docs/case-file.md). "
            f"Controller fields: type, {set_help()}. Converter fields (docs/model.md, Converters): "
            f"model (zero-order or averaged), {', '.join(CONVERTER_PARAMS)}. Repeatable.")


class SafePath(click.Path):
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


def on_sigterm(signum, frame):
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
            fail(" ".join(f"{cmd}: {e.format_message()} (see {cmd} --help)".split()), EXIT_INPUT)
        except click.ClickException as e:
            fail(" ".join(e.format_message().split()), e.exit_code)
        except click.exceptions.Abort:
            fail("interrupted", 130)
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


def fail(msg: str, code: int):
    click.echo(f"dcmg: error: {msg}", err=True)
    sys.exit(code)


def guard(fn):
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
            fail(str(e), EXIT_INPUT)
        except NonUniqueEquilibrium as e:
            fail(str(e), EXIT_NON_UNIQUE)
        except SolverError as e:
            fail(f"solver: {e}", EXIT_SOLVER)
        except DcmgError as e:
            fail(str(e), EXIT_SOLVER)
        except KeyboardInterrupt:
            if _TERMINATED:
                fail("terminated (SIGTERM): what was finished is kept", 128 + _TERMINATED[0])
            fail("interrupted", 130)
        except BrokenPipeError:  # the reader went away (dcmg ... | head): stop quietly
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(141)
        except OSError as e:
            if not _environmental(e):
                fail(f"internal error ({type(e).__name__}: {e}); please report it with the "
                      "command line", EXIT_INTERNAL)
            where = f"{e.filename}: " if getattr(e, "filename", None) else ""
            fail(f"{where}{e.strerror or e} ({type(e).__name__}: the system refused)", EXIT_INPUT)
        except (RecursionError, MemoryError) as e:
            fail(f"the input is too large or too deeply nested to process ({type(e).__name__})",
                  EXIT_INPUT)
        except Exception as e:  # a bug in dcmg: one line, never a traceback
            if interrupted(e):  # an interrupt that landed inside compiled code
                if _TERMINATED:
                    fail("terminated (SIGTERM): what was finished is kept", 128 + _TERMINATED[0])
                fail("interrupted", 130)
            fail(f"internal error ({type(e).__name__}: {e}); please report it with the command "
                  "line", EXIT_INTERNAL)

    return wrapper


def overrides(pairs: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for p in pairs:
        if "=" not in p:
            raise InputError(f"--set {p!r}: expected PATH=VALUE (for example controller.tau_p=20)")
        k, v = p.split("=", 1)
        out[k.strip()] = v
    return out


def load(case, scheme, sets):
    from ..casefile import load_case

    return load_case(case, scheme=scheme, overrides=overrides(sets))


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
        from ..model.integrate import atol_keys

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


def tolerances(f):
    """The integrator's ``--rtol`` / ``--atol`` options (one declaration for every command that
    simulates)."""
    f = click.option("--atol", type=_Atol(), default=1e-6, show_default=True,
                     help="Absolute tolerance [SI units of each state], in [1e-15, 1]; or per "
                          "state group: A=1e-6,V=1e-5,ctrl=1e-8 (amperes, volts, controller "
                          "states; block names such as lambda or V_N too), the rest 1e-6.")(f)
    return click.option("--rtol", type=float, default=1e-6, show_default=True,
                        help="Relative tolerance, in [1e-12, 1e-2].")(f)


class StepProgress:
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


def fmt_lam(x):
    if x is None or (isinstance(x, float) and x != x):
        return "-"
    return "[" + ", ".join(f"{v:.3f}" for v in x) + "]"


class _NoBar:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


class _RichBar:
    def __init__(self, total, label="simulating", unit="s"):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.total = total
        self.p = Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed:.0f}/"
                          "{task.total:.0f} " + unit), TimeElapsedColumn(), transient=True,
                          console=Console(stderr=True))

    def __enter__(self):
        self.p.__enter__()
        self.task = self.p.add_task("sim", total=self.total)
        return lambda t, T: self.p.update(self.task, completed=t)

    def __exit__(self, *exc):
        return self.p.__exit__(*exc)


def progress_bar(total, label: str = "simulating", unit: str = "s"):
    """A rich progress bar on a terminal (None elsewhere): ``with progress_bar(n) as cb``, then
    ``cb(done, total)``."""
    return _RichBar(total, label, unit) if sys.stderr.isatty() else _NoBar()


class PluginError(click.ClickException):
    exit_code = EXIT_INPUT


def load_plugins(ctx, param, values):
    """``--plugin FILE.py``: register the file's controllers before anything else is read."""
    from ..plugins import load_plugin

    for v in values or ():
        try:
            load_plugin(v)
        except InputError as e:
            raise PluginError(str(e)) from None


PLUGIN_HELP = ("A Python file defining controllers of your own (docs/controllers.md, Writing a "
               "controller): they become controller types like the shipped ones. Repeatable.")
