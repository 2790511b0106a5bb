"""A case: a grid, its controller and a scenario, ready for the numerical core."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from .control import Controller
from .events import Scenario
from .network import Network


@dataclass(frozen=True)
class Case:
    """Everything needed to simulate or analyse one grid.

    ``params`` records the resolved input values (after the variant and overrides) for reports.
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

    def replace(self, **kw) -> Case:
        return replace(self, **kw)

    @property
    def label(self) -> str:
        return f"{self.name}" + (f" (scheme {self.variant})" if self.variant else "")
