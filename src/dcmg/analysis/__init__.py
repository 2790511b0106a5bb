"""The analyses, one module each: its public function, its result class and, when a study can run
it, its options and ``STUDY`` declaration (:mod:`.protocol`, found by :mod:`.registry`).

The functions are dcmg's top-level ones (``dcmg.certify``, ``dcmg.eig``, ...; not re-exported
here, where ``compare``, ``equilibrium`` and ``probe`` would hide their modules). This package
exports the rest of the analyses' public API: the result and option classes, the study protocol
and the helpers a caller of an analysis may need (:func:`dM_sym`, :data:`DEFAULT_BOX`). The
paper's reproduction (:mod:`dcmg.paper`) uses only these names and the other packages'
``__all__`` (a test checks it).
"""

from __future__ import annotations

from .certificate import Certificate, CertifyOptions, dM_sym
from .compare import CompareOptions, Comparison
from .constant_power import ConstantPowerSweep
from .delays import DelayMargin, DelayModes
from .eigen import EigenResult, EigOptions, SweepResult
from .equilibrium import Equilibrium, EquilibriumOptions
from .inner_loops import ConverterSweep
from .probe import DEFAULT_BOX, Probe, ProbeOptions
from .protocol import NotApplicable, Options, StudyAnalysis
from .registry import study_analyses
from .simulation import SimulateOptions

__all__ = [
    "DEFAULT_BOX", "Certificate", "CertifyOptions", "CompareOptions", "Comparison",
    "ConstantPowerSweep", "ConverterSweep", "DelayMargin", "DelayModes", "EigOptions",
    "EigenResult", "Equilibrium", "EquilibriumOptions", "NotApplicable", "Options", "Probe",
    "ProbeOptions", "SimulateOptions", "StudyAnalysis", "SweepResult", "dM_sym",
    "study_analyses",
]
