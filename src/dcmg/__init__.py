"""dcmg: cyber-physical DC microgrids with nested nonlinear distributed control.

Public API::

    case = dcmg.load_case("paper4", scheme="4", overrides={"controller.tau_p": 20})
    traj = dcmg.simulate(case)           # Trajectory: .summary() .to_frame() .save() .plot()
    eq = dcmg.equilibrium(case)          # Equilibrium: .to_dict() .to_frame() .save() .plot()
    cert = dcmg.certify(case)            # Certificate: Assumptions 1, 2, 4 and Theorem 2 bounds
    cmp = dcmg.compare(case, ["nested", "droop", "secondary"])   # Comparison: controllers side by side
    cps = dcmg.cpl_sweep(case)           # ConstantPowerSweep: a growing constant-power share
    ex = dcmg.cpl_existence(nahata)      # CplExistence: Nahata et al.'s condition, loadability
    cvs = dcmg.converter_sweep(case)     # ConverterSweep: averaged converters, voltage-loop bandwidth
    dm = dcmg.delay_margin(case)         # DelayMargin: the common link delay that destabilizes
    pr = dcmg.probe(case)                # Probe: random far initial states, the global claim tested
    st = dcmg.study("study.toml")        # StudyResult: sweeps and Monte Carlo, serial or on Dask
    dcmg.set_blas_threads(2)             # BLAS threads of the dense solves (default 1; docs/model.md)
"""

from .analysis.certificate import Certificate, certify
from .analysis.compare import Comparison, compare
from .analysis.constant_power import ConstantPowerSweep, cpl_sweep, stability_limit, with_constant_power
from .analysis.delays import DelayMargin, DelayModes, delay_eig, delay_margin
from .analysis.eigen import EigenResult, SweepResult, eig, sweep
from .analysis.equilibrium import Equilibrium, equilibrium
from .analysis.existence import CplExistence, cpl_existence
from .analysis.inner_loops import ConverterSweep, converter_sweep, with_converter
from .analysis.probe import Probe, probe
from .analysis.protocol import NotApplicable
from .analysis.tune import TuneResult, tune
from .casefile import load_case
from .cases import builtin_names
from .controllers import Assembly, ControllerType, Param, Part, State, register_controller
from .errors import DcmgError, InputError, ModelError, NonUniqueEquilibrium, SolverError
from .generate import generate
from .importers import import_case
from .model.case import Case
from .plugins import load_plugin
from .simulate import simulate
from .studies import StudyResult, open_study, study
from .threads import blas_threads, set_blas_threads
from .trajectory import Trajectory
from .version import __version__


def __getattr__(name: str):
    """``dcmg.case_study_1`` (:func:`dcmg.paper.studies.case_study_1`) and its result
    ``dcmg.CaseStudy1``, imported on first use: the paper layer sits above the package."""
    if name in ("case_study_1", "CaseStudy1"):
        from .paper import studies

        return getattr(studies, name)
    raise AttributeError(f"module 'dcmg' has no attribute {name!r}")


def cases() -> dict[str, str]:
    """Built-in cases and their one-line descriptions.

    Examples
    --------
    >>> import dcmg
    >>> sorted(dcmg.cases())
    ['ieee33', 'nahata-cpl', 'paper4', 'tucci6', 'zip-ring4']
    >>> dcmg.cases()["paper4"]
    '4-DG 48 V meshed DC microgrid of the paper (case studies 1-3), events 0-400 s'
    >>> all(dcmg.load_case(name).name == name for name in dcmg.cases())
    True
    """
    from .cases import builtin_raw

    return {n: builtin_raw(n)["case"].get("description", "") for n in builtin_names()}


__all__ = [
    "Assembly", "Case", "CaseStudy1", "ControllerType", "Param", "Part", "State", "Certificate",
    "Comparison", "ConstantPowerSweep", "ConverterSweep", "CplExistence",
    "DcmgError", "DelayMargin", "DelayModes",
    "EigenResult", "Equilibrium",
    "InputError", "ModelError", "NonUniqueEquilibrium", "NotApplicable", "Probe", "SolverError",
    "StudyResult", "SweepResult", "Trajectory", "TuneResult", "__version__", "blas_threads",
    "case_study_1", "cases",
    "certify", "compare",
    "converter_sweep", "cpl_existence", "cpl_sweep", "delay_eig", "delay_margin", "eig",
    "equilibrium", "generate",
    "import_case", "load_case", "load_plugin", "open_study", "probe", "register_controller",
    "set_blas_threads", "simulate", "study",
    "stability_limit", "sweep", "tune", "with_constant_power", "with_converter",
]
