"""The BLAS/OpenMP threads of dcmg's dense solves (dcmg.threads): one by default, more on request,
the pools restored afterwards, bad settings refused in one line."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from click.testing import CliRunner
from threadpoolctl import threadpool_info, threadpool_limits

import dcmg
from dcmg.cli import cli
from dcmg.errors import InputError
from dcmg.threads import ENV, blas_threads, limited, set_blas_threads


def blas_counts() -> set[int]:
    """The thread counts the loaded BLAS libraries report now."""
    return {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}


@pytest.fixture
def two_threads_outside():
    """The process' BLAS pools at two threads, as an unlimited pool on a 2-core machine is (skip
    where the library cannot run two)."""
    with threadpool_limits(limits=2, user_api="blas"):
        if blas_counts() != {2}:
            pytest.skip("the BLAS library here cannot run two threads")
        yield


@pytest.fixture
def spy(monkeypatch):
    """Record the BLAS thread counts seen from inside dense eigenvalue solves."""
    seen: list[set[int]] = []

    def wrap(fn):
        def inner(*a, **kw):
            seen.append(blas_counts())
            return fn(*a, **kw)
        return inner

    monkeypatch.setattr(np.linalg, "eigvals", wrap(np.linalg.eigvals))
    monkeypatch.setattr(scipy.linalg, "eig", wrap(scipy.linalg.eig))
    return seen


@pytest.fixture(autouse=True)
def _default_setting(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    set_blas_threads(None)
    yield
    set_blas_threads(None)


def test_dense_solves_run_on_one_thread_by_default(two_threads_outside, spy):
    """Inside the delayed characteristic roots (the generator's eigenvalues), the modes and the
    certificate's fast-subsystem eigenvalues the BLAS pool has one thread, although the process
    runs two outside; afterwards it has two again."""
    c = dcmg.load_case("paper4", scheme="4")
    dcmg.delay_eig(c, 0.5)
    dcmg.eig(c)
    dcmg.certify(c, points=5, samples=5, search=False)
    assert len(spy) >= 3
    assert all(s == {1} for s in spy), spy
    assert blas_counts() == {2}


def test_more_threads_on_request(two_threads_outside, spy, monkeypatch):
    """DCMG_BLAS_THREADS=2 lets the solves use two threads; set_blas_threads wins over it."""
    c = dcmg.load_case("paper4", scheme="4")
    monkeypatch.setenv(ENV, "2")
    assert blas_threads() == 2
    dcmg.eig(c)
    assert spy and all(s == {2} for s in spy)
    spy.clear()
    dcmg.set_blas_threads(1)
    dcmg.eig(c)
    assert spy and all(s == {1} for s in spy)


def test_nested_blocks_keep_the_outer_limit():
    with limited(1) as n:
        assert n == 1 and blas_counts() == {1}
        with limited(2) as inner:
            assert inner == 1 and blas_counts() == {1}
        assert blas_counts() == {1}


@pytest.mark.parametrize("bad", ["0", "-3", "two", "1.5"])
def test_a_bad_thread_count_is_refused_in_one_line(bad, monkeypatch, tmp_path):
    monkeypatch.setenv(ENV, bad)
    with pytest.raises(InputError, match=ENV):
        blas_threads()
    r = CliRunner().invoke(cli, ["eig", "paper4"])
    assert r.exit_code == 2
    assert r.output.strip().count("\n") == 0 and ENV in r.output and repr(bad) in r.output
    with pytest.raises(InputError, match="n = 0: must be an integer"):
        set_blas_threads(0)
