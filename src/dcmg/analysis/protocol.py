"""What an analysis module declares so that studies (and their docs) can run it: its options, its
scalar metrics and how one point is run (:class:`StudyAnalysis`).

Each analysis module that a study can run exports ``STUDY``, one :class:`StudyAnalysis`; the
registry (:mod:`dcmg.analysis.registry`) finds them, and ``[analysis] kind``, the options' schema
and checks, the metric columns of a study's store and the tables of docs/studies.md all come from
it. A new analysis for studies is its module (with ``STUDY``) and its tests.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from ..io import save, to_json, write_text
from ..model.case import Case


class Options(BaseModel):
    """Base of an analysis' study options: strict (a string or a bool is not read as a number,
    nor a float as an integer) and no unknown option."""

    model_config = ConfigDict(extra="forbid", strict=True)


@dataclass(frozen=True)
class StudyAnalysis:
    """One analysis as a study runs it.

    Attributes
    ----------
    kind : str
        Its name in ``[analysis] kind``.
    order : int
        Its place in the list of kinds and in the docs.
    function : callable
        The public function it calls (its argument rules check the options before any point).
    call : str
        That function's public name, for the docs (``"dcmg.eig"``).
    options : type of Options
        The options ``[analysis]`` may give, with their defaults.
    metrics : dict
        Metric name -> (type, meaning), type one of ``float``, ``int``, ``bool``, ``str``; with
        ``per_controller`` the columns of each compared controller (``<controller>.<name>``).
    run : callable
        ``run(case, options) -> dict``: exactly the declared metrics of one point.
    check : callable or None
        ``check(options, case)``: what depends on the base case (an InputError), before any point.
    fixed : tuple of str
        Options a parameter may not vary (the metric columns depend on them).
    per_controller : bool
        The metrics repeat for each of ``options.controllers``.
    """

    kind: str
    order: int
    function: Callable
    call: str
    options: type[Options]
    metrics: dict[str, tuple[str, str]]
    run: Callable[[Any, Options], dict]
    check: Callable[[Options, Any], None] | None = None
    fixed: tuple[str, ...] = ()
    per_controller: bool = False

    def metric_types(self, options: dict) -> dict[str, str]:
        """Every metric (with these options) and its type."""
        if self.per_controller:
            ctrls = options.get("controllers", self.options().controllers)
            return {f"{c}.{k}": t for c in ctrls for k, (t, _) in self.metrics.items()}
        return {k: t for k, (t, _) in self.metrics.items()}


def number(x) -> float:
    """A metric's float: NaN for None."""
    return float("nan") if x is None else float(x)


@dataclass(eq=False)
class NotApplicable:
    """Result of :func:`dcmg.certify` for a case the paper's certificate does not cover (a DG on
    another controller than the paper's): ``reason`` says why.

    Examples
    --------
    >>> import dcmg
    >>> na = dcmg.certify(dcmg.load_case("tucci6"))           # Tucci et al.'s consensus layer
    >>> type(na).__name__, na.applicable, na.passed
    ('NotApplicable', False, False)
    >>> na.reason.startswith("DGU1, DGU2, DGU3, DGU4, DGU5, DGU6 run tucci_consensus")
    True
    >>> mixed = dcmg.load_case("paper4", overrides={"controller.type": ["nested", "nested",
    ...                                                                "droop", "droop"]})
    >>> dcmg.certify(mixed).to_dict()["controllers"]
    {'DG1': 'nested', 'DG2': 'nested', 'DG3': 'droop', 'DG4': 'droop'}
    >>> sorted(p.name for p in na.save("out/cert"))
    ['certificate.json', 'manifest.json']
    """

    case: Case
    reason: str
    applicable = False
    passed = False

    def to_dict(self) -> dict:
        return {"case": self.case.name, "scheme": self.case.variant, "applicable": False,
                "passed": False, "reason": self.reason,
                "controllers": dict(zip(self.case.network.dgs, self.case.controller.types,
                                        strict=True))}

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"set": [], "reason": []})

    def save(self, out: str | Path) -> list[Path]:
        """``certificate.json`` into ``out``."""
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        return [write_text(out / "certificate.json", to_json(self.to_dict()))]

    def plot(self, ax=None):
        """A panel that states the reason (nothing to draw)."""
        from ..plotting import plot_not_applicable

        return plot_not_applicable(self, ax=ax)
