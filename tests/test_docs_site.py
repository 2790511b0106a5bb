"""The documentation site: it builds strictly (no broken link, no missing reference) with every
tutorial executed within its minute, documents every public object and every command, and its
pages open in headless Chromium without a console error or a request off the machine."""

from __future__ import annotations

import functools
import http.server
import json
import subprocess
import sys
import threading
from pathlib import Path

import nbformat
import pytest

import dcmg

from .conftest import open_page

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.ipynb"))


def test_the_tutorials_are_kept_without_outputs():
    """The repository holds the notebooks as written; the build executes them."""
    assert len(TUTORIALS) >= 7
    for path in TUTORIALS:
        nb = nbformat.read(path, as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code, path.name
        assert not any(c.get("outputs") or c.get("execution_count") for c in code), path.name


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """``mkdocs build --strict`` into a scratch directory, run from another directory (nothing
    is written into the repository)."""
    out = tmp_path_factory.mktemp("site")
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                          str(ROOT / "mkdocs.yml"), "-d", str(out / "site")],
                         cwd=out, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-6000:]
    return out / "site", run.stderr


def test_every_page_is_built_and_every_tutorial_ran_within_its_minute(site):
    path, log = site
    pages = [p for p in DOCS.rglob("*") if p.suffix in (".md", ".ipynb")
             and "hooks" not in p.parts]
    for p in pages:
        html = path / p.relative_to(DOCS).with_suffix(".html")
        assert html.is_file(), html
    t = json.loads((path / "tutorials" / "timings.json").read_text())
    runs = {k: v for k, v in t["seconds"].items() if k.startswith("tutorials/")}
    assert set(runs) == {f"tutorials/{p.name}" for p in TUTORIALS}
    assert t["budget_s"] == 60 and all(s < 60 for s in runs.values()), t
    for p in TUTORIALS:                    # the executed copy is what the page shows
        html = (path / "tutorials" / p.with_suffix(".html").name).read_text()
        assert "Out[" in html or "output_area" in html or "jp-OutputArea" in html, p.name


_MINI = """site_name: hook test
docs_dir: docs
use_directory_urls: false
plugins:
  - mkdocs-jupyter
hooks:
  - {hook}
"""


def _notebook(path: Path, code: str) -> None:
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# A tutorial"), nbformat.v4.new_code_cell(code)]
    nbformat.write(nb, path)


@pytest.mark.parametrize("code, says", [
    ("raise ValueError('no such grid')", "no such grid"),
    ("import time\ntime.sleep(300)", "over its budget of 4 s"),
])
def test_a_tutorial_that_raises_or_overruns_fails_the_build(tmp_path, code, says):
    """The hook fails the build on a raising cell, and stops a notebook over its budget (a
    watchdog kills its kernel) instead of waiting for it."""
    import os
    import time

    (tmp_path / "docs" / "tutorials").mkdir(parents=True)
    (tmp_path / "docs" / "index.md").write_text("# Home\n")
    _notebook(tmp_path / "docs" / "tutorials" / "bad.ipynb", code)
    (tmp_path / "examples").mkdir()
    (tmp_path / "mkdocs.yml").write_text(_MINI.format(hook=DOCS / "hooks" / "notebooks.py"))
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "-d", str(tmp_path / "site")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "DCMG_DOCS_BUDGET_S": "4"})
    assert run.returncode != 0
    assert "bad.ipynb" in run.stderr and says in run.stderr, run.stderr[-2000:]
    # stopped at its budget, not after the cell's 300 s (the kernels' load before it takes 2 s,
    # or about 40 s where they are compiled first)
    assert time.perf_counter() - t0 < 150


def _api_id(name: str) -> str:
    obj = getattr(dcmg, name)
    if name == "cases":
        return "dcmg.cases"
    return f"{obj.__module__}.{obj.__qualname__}"


def test_the_api_reference_documents_every_public_object(site):
    path, _ = site
    html = (path / "reference" / "api.html").read_text()
    names = [n for n in dcmg.__all__ if n != "__version__"]
    missing = [n for n in names if f'id="{_api_id(n)}"' not in html]
    assert not missing, missing
    assert ":func:" not in html and ":class:" not in html      # the roles are shown as code


def test_the_cli_reference_documents_every_command(site):
    from dcmg.cli import cli

    path, _ = site
    html = (path / "reference" / "cli.html").read_text()
    missing = [c for c in cli.commands if f"dcmg {c}" not in html]
    assert not missing, missing


@pytest.fixture(scope="module")
def served(site):
    """The site over HTTP on localhost (its search runs in a web worker, which file:// pages
    may not start)."""
    path, _ = site
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(path))
    handler.log_message = lambda *a, **k: None
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()


class _Url:
    """What :func:`open_page` needs of a path: its URI."""

    def __init__(self, url: str):
        self.url = url

    def as_uri(self) -> str:
        return self.url


@pytest.mark.parametrize("page", ["index.html", "reference/api.html", "reference/cli.html",
                                  "reference/tables.html", "interactive.html",
                                  *[f"tutorials/{p.with_suffix('.html').name}" for p in TUTORIALS]])
def test_pages_open_in_chromium_without_errors(served, browser, page):
    pg, errors = open_page(browser, _Url(f"{served}/{page}"),
                           "document.readyState === 'complete'")
    pg.wait_for_load_state("networkidle")
    assert pg.locator("article h1").count() >= 1
    assert not errors, errors
    pg.close()


def test_prose_references_to_pages_are_links_on_the_site(site):
    path, _ = site
    html = (path / "model.html").read_text()
    assert 'href="robustness.html"' in html or 'href="case-file.html"' in html
