"""How many threads the BLAS/LAPACK and OpenMP pools run inside dcmg's analyses.

dcmg's dense linear algebra is small (eigenvalues of Jacobians and delay generators of tens to a
few thousand rows, SVDs, batched solves), and a BLAS pool of one thread per core makes such
problems slower, not faster, as soon as the cores are shared: on a 2-core machine with other work
running, a 1,225 x 1,225 ``eigvals`` took an order of magnitude longer with the default pool than
with one thread (``benchmarks/bench_threads.py``). So every public analysis runs its dense algebra
with **one** thread by default, through threadpoolctl, and puts the pools back as they were when
it returns.

More threads: set the environment variable ``DCMG_BLAS_THREADS`` (a positive integer, read at each
call) or call :func:`set_blas_threads` (``None`` goes back to the variable or the default). The
limit applies to every BLAS and OpenMP library loaded in the process (OpenBLAS, MKL, BLIS,
OpenMP runtimes) for the duration of the outermost dcmg call; nested calls reuse it.

numba's own threading layer is not involved: dcmg compiles no ``parallel=True`` function.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from .arguments import Integer, checked
from .errors import InputError

__all__ = [
    "DEFAULT", "ENV", "blas_threads", "dense_threads", "limited", "set_blas_threads",
]

#: the environment variable that sets the thread count
ENV = "DCMG_BLAS_THREADS"

#: the thread count when neither :func:`set_blas_threads` nor ``DCMG_BLAS_THREADS`` says otherwise
DEFAULT = 1

_setting: int | None = None
_controller: tuple[int, object] | None = None
_lock = threading.RLock()
#: the outermost block's limiter, its thread count and how many blocks are open (process-wide:
#: the pools are process-wide)
_active: dict = {"depth": 0, "n": None, "limiter": None}

F = TypeVar("F", bound=Callable)


def _check(n, where: str) -> int:
    raw = n
    if isinstance(n, str):
        try:
            n = int(n.strip())
        except ValueError:
            n = None
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"{where} = {raw!r}: must be a positive integer (threads for dense "
                         "linear algebra)")
    return n


@checked(n=Integer(1, 4096, none=True))
def set_blas_threads(n: int | None) -> None:
    """Threads for dcmg's dense linear algebra from now on in this process (``None``: the
    ``DCMG_BLAS_THREADS`` variable, else one).

    Examples
    --------
    >>> import dcmg
    >>> dcmg.set_blas_threads(2)                   # e.g. for a large feeder's dense eigenvalues
    >>> dcmg.blas_threads()
    2
    >>> dcmg.eig(dcmg.load_case("paper4", scheme="4")).A.shape    # runs on 2 BLAS threads
    (25, 25)
    >>> dcmg.set_blas_threads(None)                # back to DCMG_BLAS_THREADS, else one
    """
    global _setting
    _setting = n


@checked()
def blas_threads() -> int:
    """The thread count dcmg's analyses use: :func:`set_blas_threads`, else ``DCMG_BLAS_THREADS``,
    else one.

    Examples
    --------
    >>> import dcmg
    >>> dcmg.set_blas_threads(3)
    >>> dcmg.blas_threads()
    3
    >>> dcmg.set_blas_threads(None)
    >>> dcmg.blas_threads() >= 1                   # DCMG_BLAS_THREADS, else one
    True
    """
    if _setting is not None:
        return _setting
    raw = os.environ.get(ENV)
    if raw is None or not raw.strip():
        return DEFAULT
    return _check(raw, ENV)


def _pools():
    """A threadpoolctl controller of the libraries loaded now (rebuilt after new imports, which
    are how a new BLAS or OpenMP library gets loaded)."""
    global _controller
    from threadpoolctl import ThreadpoolController

    key = len(sys.modules)
    with _lock:
        if _controller is None or _controller[0] != key:
            _controller = (key, ThreadpoolController())
        return _controller[1]


@contextmanager
def limited(n: int | None = None) -> Iterator[int]:
    """Run the block with the BLAS and OpenMP pools limited to ``n`` threads (default
    :func:`blas_threads`); the outermost block sets the limit, nested ones keep it. Yields the
    thread count in force."""
    with _lock:
        if not _active["depth"]:
            n = blas_threads() if n is None else _check(n, "limited: n")
            _active.update(limiter=_pools().limit(limits=n, user_api=None), n=n)
        _active["depth"] += 1
        n = _active["n"]
    try:
        yield n
    finally:
        with _lock:
            _active["depth"] -= 1
            if not _active["depth"]:
                _active["limiter"].restore_original_limits()
                _active.update(limiter=None, n=None)


def dense_threads(fn: F) -> F:
    """Decorator: run ``fn`` inside :func:`limited` (the entry points of dcmg's analyses)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with limited():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
