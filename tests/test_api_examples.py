"""Every public object of dcmg (``dcmg.__all__`` and the interactive-figure functions of
``dcmg.plotting``) has a numpydoc "Examples" section, and its examples run: each object's own
docstring (not its methods') through the standard library's doctest, in a temporary working
directory, with matplotlib on the Agg backend."""

from __future__ import annotations

import doctest
import inspect
import re

import matplotlib
import pytest

import dcmg
from dcmg import plotting, plugins
from dcmg.controllers import registry

#: the functions of dcmg.plotting whose docstrings carry examples too
PLOTTING = ("decimate", "write_page", "page_limit", "trajectory_figure", "comparison_figure",
            "sweep_figure", "study_figure")
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
#: a numpydoc section heading "Examples" underlined with dashes, and the section's text after it
SECTION = re.compile(r"^Examples\n-+\n(?P<body>.*?)(?=^\S[^\n]*\n-+\n|\Z)", re.M | re.S)


def _objects() -> dict:
    out = {n: getattr(dcmg, n) for n in dcmg.__all__ if n != "__version__"}
    out.update({f"plotting.{n}": getattr(plotting, n) for n in PLOTTING})
    return out


OBJECTS = _objects()


def test_the_objects_are_the_public_api():
    assert "case_study_1" in OBJECTS and "CaseStudy1" in OBJECTS and "cases" in OBJECTS
    assert len(OBJECTS) == len(dcmg.__all__) - 1 + len(PLOTTING)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_every_public_object_has_an_examples_section(name):
    doc = inspect.getdoc(OBJECTS[name]) or ""
    m = SECTION.search(doc)
    assert m, f"{name}: no numpydoc 'Examples' section"
    assert any(line.lstrip().startswith(">>> ") for line in m["body"].splitlines()), \
        f"{name}: its Examples section has no '>>>' line"


@pytest.fixture
def registry_restored():
    """The controllers an example registers (and the plug-ins it reads) are removed again: the
    registry is process-wide."""
    controllers, params = dict(registry.CONTROLLERS), dict(registry.PARAMS)
    origins, sources = dict(plugins.ORIGINS), dict(plugins.SOURCES)
    yield
    plugins.ORIGINS.clear()
    plugins.ORIGINS.update(origins)
    plugins.SOURCES.clear()
    plugins.SOURCES.update(sources)
    registry.CONTROLLERS.clear()
    registry.CONTROLLERS.update(controllers)
    registry.PARAMS.clear()
    registry.PARAMS.update(params)
    registry.VERSION[0] += 1                 # a schema built with the example's controller is stale


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_the_examples_run(name, tmp_path, monkeypatch, registry_restored):
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    obj = OBJECTS[name]
    # recurse=False: the object's own docstring, not its methods' or attributes'; a decorated
    # function unwrapped (the same docstring), so that a failure names its line in the source
    tests = doctest.DocTestFinder(recurse=False).find(inspect.unwrap(obj), name, globs={})
    assert len(tests) == 1 and tests[0].examples, f"{name}: no doctest found"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report: list[str] = []
    try:
        for t in tests:
            runner.run(t, out=report.append)
    finally:
        plt.close("all")
        dcmg.set_blas_threads(None)
    assert runner.failures == 0, "".join(report)
