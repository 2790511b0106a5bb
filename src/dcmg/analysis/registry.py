"""The registry of the analyses a study can run: every module of :mod:`dcmg.analysis` that
exports ``STUDY`` (:class:`~dcmg.analysis.protocol.StudyAnalysis`)."""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache
from pathlib import Path

from .protocol import StudyAnalysis


@cache
def study_analyses() -> dict[str, StudyAnalysis]:
    """Kind -> its declaration, in the declared order."""
    here = str(Path(__file__).parent)
    names = [f"{__package__}.{m.name}" for m in pkgutil.iter_modules([here])]
    found = [getattr(importlib.import_module(n), "STUDY", None) for n in names]
    kinds = sorted((s for s in found if isinstance(s, StudyAnalysis)), key=lambda s: s.order)
    return {s.kind: s for s in kinds}
