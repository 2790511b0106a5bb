"""Where numba keeps dcmg's compiled kernels: one cache directory per version of their sources.

numba invalidates a cached function when *its own* source file changes, not when a function it
calls from another file does: the compiled integrator loop (:mod:`dcmg.numerics.rosenbrock`)
inlines the kernels (:mod:`dcmg.model.kernels`), which inline the components' compiled terms
(:mod:`dcmg.controllers.nested` with :mod:`dcmg.controllers.nested_functions`,
:mod:`dcmg.components.loads`, :mod:`dcmg.components.converter`), so after an edit of those it
would keep running the old kernels. Keying the cache directory on a hash of all these sources
makes every version compile (or load) its own consistent set. Must run before numba decorates
them (the modules with compiled functions import this one first).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

SOURCES = ("controllers/nested_functions.py", "controllers/nested.py", "components/loads.py",
           "components/converter.py", "model/kernels.py", "numerics/sparselu.py",
           "numerics/dense_lu.py", "numerics/history.py", "numerics/rosenbrock.py",
           "numba_cache.py")


def cache_dir() -> Path:
    """The cache directory for the present kernel sources."""
    here = Path(__file__).parent
    h = hashlib.sha256(b"".join((here / f).read_bytes() for f in SOURCES)).hexdigest()[:16]
    root = os.environ.get("DCMG_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "dcmg")
    return Path(root) / f"numba-{numba.__version__}-{h}"


def configure() -> None:
    """Point numba's cache at :func:`cache_dir` unless the user set ``NUMBA_CACHE_DIR``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    try:
        d = cache_dir()
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return      # unwritable home: numba falls back to its own locations
    numba.config.CACHE_DIR = str(d)


configure()
