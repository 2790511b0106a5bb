"""Exceptions raised by dcmg, and the CLI's exit code for each.

:class:`InputError` is a user mistake (bad case file, unknown name, invalid parameter, a wrong type
passed to the Python API): the CLI prints its one-line message and exits with code 2.
:class:`ModelError` is raised by the numerical core for an inconsistent model (for example a
disconnected communication graph); the input layer turns it into an :class:`InputError` that names
the file. :class:`NonUniqueEquilibrium` (exit 1) and :class:`SolverError` (exit 3) are numerical
answers that are not results. Anything else reaching the CLI is a bug in dcmg: one line, exit 4.
"""

__all__ = [
    "DcmgError", "InputError", "InputTypeError", "ModelError", "NonUniqueEquilibrium",
    "SolverError", "WriteError", "interrupted",
]

#: CLI exit codes
EXIT_OK, EXIT_NON_UNIQUE, EXIT_INPUT, EXIT_SOLVER, EXIT_INTERNAL = 0, 1, 2, 3, 4


def interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, an interrupt (Ctrl-C, or SIGTERM turned into one): an
    interrupt that lands inside compiled code comes back as a ``SystemError`` ("returned a result
    with an exception set") whose cause is the ``KeyboardInterrupt``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


class DcmgError(Exception):
    """Base class of all dcmg errors."""


class ModelError(DcmgError, ValueError):
    """The model is inconsistent (raised by the pure core, no file context)."""


class InputError(DcmgError, ValueError):
    """Bad user input: one line naming the file, field, value and the rule it breaks."""


class InputTypeError(InputError, TypeError):
    """A Python API call with an argument of the wrong type."""


class WriteError(InputError):
    """A result could not be written: the file system refused (full, a file-size limit,
    read-only, a vanished directory). Exit code 2, like bad input: the remedy is the user's."""


class NonUniqueEquilibrium(DcmgError):
    """The equilibrium is not isolated: a direction of states is left undetermined."""


class SolverError(DcmgError, RuntimeError):
    """A numerical solve failed (integrator step failure, non-finite state, Newton divergence)."""
