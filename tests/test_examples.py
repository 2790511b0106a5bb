"""Every Python example of README.md and docs/**/*.md runs as written (in a scratch directory, with
the repository's examples/ at hand), so that what a user copies works. A block whose first line
is a comment starting with "# not run by the tests:" says why it cannot run here (a cluster it
needs) and is skipped, visibly."""

from __future__ import annotations

import os
import re
from pathlib import Path

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SKIP = "# not run by the tests:"


def _blocks():
    out = []
    for f in FILES:
        text = f.read_text(encoding="utf-8")
        for m in re.finditer(r"^( *)```python\n(.*?)^\1```", text, re.S | re.M):
            indent, body = m.group(1), m.group(2)
            code = "\n".join(line[len(indent):] for line in body.splitlines())
            line = text[:m.start()].count("\n") + 1
            out.append(pytest.param(code, id=f"{f.name}:{line}"))
    return out


BLOCKS = _blocks()


def test_the_docs_have_python_examples():
    assert any("README.md" in p.id for p in BLOCKS) and len(BLOCKS) >= 3


@pytest.mark.parametrize("code", BLOCKS)
def test_example_runs(code, tmp_path, monkeypatch):
    first = code.lstrip().splitlines()[0] if code.strip() else ""
    if first.startswith(SKIP):
        pytest.skip(first[len(SKIP):].strip())
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    os.symlink(ROOT / "examples", tmp_path / "examples")
    import matplotlib.pyplot as plt

    try:
        exec(compile(code, "<example>", "exec"), {"__name__": "__example__"})
    finally:
        plt.close("all")
