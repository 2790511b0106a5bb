"""A case: a grid, its controller and a scenario, ready for the numerical core."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

from ..controllers import Controller
from .events import Scenario
from .network import Network


@dataclass(frozen=True)
class Case:
    """Everything needed to simulate or analyse one grid.

    ``params`` records the resolved input values (after the variant and overrides) for reports.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="5")
    >>> case.label
    'paper4 (scheme 5)'
    >>> case.network.dgs, case.network.buses
    (('DG1', 'DG2', 'DG3', 'DG4'), ('B1', 'B2', 'B3', 'B4'))
    >>> case.scenario.t_end, list(case.operating_points)
    (400.0, ['outage'])
    >>> slower = case.with_overrides({"controller.tau_p": 20.0})    # rebuilt, validated like --set
    >>> slower.controller.tau_p.tolist(), slower.variant
    ([20.0, 20.0, 20.0, 20.0], '5')
    """

    name: str
    network: Network
    controller: Controller
    scenario: Scenario
    description: str = ""
    variant: str | None = None
    source: str = ""
    params: dict = field(default_factory=dict, compare=False)
    #: how the case was made (raw TOML dict, variant, overrides), so it can be rebuilt with more
    #: overrides (parameter sweeps)
    origin: dict = field(default_factory=dict, compare=False, repr=False)
    #: named operating points: name -> {"description", "disconnect": [(kind, index), ...]}
    operating_points: dict = field(default_factory=dict, compare=False)
    #: the function that builds this case again with more dotted-path overrides (set by the input
    #: layer that made it, so that analyses can vary a case without knowing where it came from)
    builder: Callable[[dict], Case] | None = field(default=None, compare=False, repr=False)
    #: the changes made to the built case (:func:`dcmg.with_converter`,
    #: :func:`dcmg.with_constant_power`), applied again, in order, to a rebuild with overrides
    transforms: tuple = field(default=(), compare=False, repr=False)

    def replace(self, **kw) -> Case:
        return replace(self, **kw)

    def transformed(self, change: Callable[[Case], Case]) -> Case:
        """``change(self)``, remembered: :meth:`with_overrides` applies it again to the rebuilt
        case, so that a sweep of any path composes with the change."""
        return change(self).replace(transforms=self.transforms + (change,))

    def with_overrides(self, overrides: dict) -> Case:
        """This case built again with extra dotted-path overrides (``{"controller.tau_p": 20}``),
        validated like ``--set``."""
        if self.builder is None:
            from ..errors import InputError

            raise InputError(f"{self.source or self.name}: this case cannot be rebuilt with "
                             "overrides (it was not made from a case file)")
        out = self.builder(dict(overrides))
        for change in self.transforms:
            out = change(out)
        return out.replace(transforms=self.transforms)

    @property
    def label(self) -> str:
        return f"{self.name}" + (f" (scheme {self.variant})" if self.variant else "")


def case_rule():
    """The API's rule for a ``case`` argument (:mod:`dcmg.arguments`)."""
    from ..arguments import Instance

    return Instance(Case, "a dcmg Case (from dcmg.load_case)")
