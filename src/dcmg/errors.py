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
    """Base class of all dcmg errors.

    Examples
    --------
    >>> import dcmg
    >>> try:
    ...     dcmg.load_case("no-such-case")
    ... except dcmg.DcmgError as e:            # every dcmg error, one except clause
    ...     print(type(e).__name__, str(e).startswith("unknown case 'no-such-case'"))
    InputError True
    >>> all(issubclass(E, dcmg.DcmgError) for E in (dcmg.InputError, dcmg.ModelError,
    ...                                            dcmg.NonUniqueEquilibrium, dcmg.SolverError))
    True
    """


class ModelError(DcmgError, ValueError):
    """The model is inconsistent (raised by the pure core, no file context).

    Examples
    --------
    >>> import dcmg
    >>> net = dcmg.load_case("paper4").network
    >>> net.index("dg", "DG2")                  # position of a unit by its case-file name
    1
    >>> try:
    ...     net.index("dg", "DG9")
    ... except dcmg.ModelError as e:
    ...     print(e)
    unknown dg 'DG9' (known: DG1, DG2, DG3, DG4)
    """


class InputError(DcmgError, ValueError):
    """Bad user input: one line naming the file, field, value and the rule it breaks.

    Examples
    --------
    >>> import dcmg
    >>> try:
    ...     dcmg.load_case("paper4", overrides={"controller.tau_p": -1.0})
    ... except dcmg.InputError as e:
    ...     print("tau_p" in str(e), "\\n" in str(e))     # names the field, in one line
    True False
    >>> issubclass(dcmg.InputError, ValueError)
    True
    """


class InputTypeError(InputError, TypeError):
    """A Python API call with an argument of the wrong type."""


class WriteError(InputError):
    """A result could not be written: the file system refused (full, a file-size limit,
    read-only, a vanished directory). Exit code 2, like bad input: the remedy is the user's."""


class NonUniqueEquilibrium(DcmgError):
    """The equilibrium is not isolated: a direction of states is left undetermined.

    Examples
    --------
    Without the leakage ``B_v`` the common mode of the inner integrators ``v`` is free:

    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4", overrides={"controller.B_v": 0.0})
    >>> try:
    ...     dcmg.equilibrium(case)
    ... except dcmg.NonUniqueEquilibrium as e:
    ...     print("v[DG1]" in str(e))          # names the undetermined states
    True
    """


class SolverError(DcmgError, RuntimeError):
    """A numerical solve failed (integrator step failure, non-finite state, Newton divergence).

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> try:
    ...     dcmg.simulate(case, t_end=20.0, max_steps=3)     # far too few steps
    ... except dcmg.SolverError as e:
    ...     print("max_steps" in str(e))
    True
    """
