"""Exceptions raised by dcmg.

:class:`InputError` is a user mistake (bad case file, unknown name, invalid parameter): the CLI prints
its one-line message and exits with code 2. :class:`ModelError` is raised by the numerical core for an
inconsistent model (for example a disconnected communication graph); the input layer turns it into an
:class:`InputError` that names the file.
"""


class DcmgError(Exception):
    """Base class of all dcmg errors."""


class ModelError(DcmgError, ValueError):
    """The model is inconsistent (raised by the pure core, no file context)."""


class InputError(DcmgError, ValueError):
    """Bad user input: one line naming the file, field, value and the rule it breaks."""


class NonUniqueEquilibrium(DcmgError):
    """The equilibrium is not isolated: a direction of states is left undetermined."""


class SolverError(DcmgError, RuntimeError):
    """A numerical solve failed (integrator step failure, Newton divergence)."""
