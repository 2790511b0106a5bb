"""Studies: sweeps and Monte Carlo over any dotted path, one analysis per point, run serially or on
Dask, written to a Parquet store as points finish, resumable (docs/studies.md)."""

from .analyses import run_analysis
from .result import StudyResult, open_study
from .run import study
from .spec import Study, load_study, parse_study

__all__ = ["Study", "StudyResult", "load_study", "open_study", "parse_study", "run_analysis",
           "study"]
