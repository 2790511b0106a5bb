"""The package's structure rules that a test can check (issue 25 adds the layers): no private name
(one underscore) is imported from, or looked up in, another dcmg module, and no dcmg module is
private."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "dcmg"


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_private_name_crosses_a_module():
    crossings = []
    for f in sorted(SRC.rglob("*.py")):
        if _private(f.stem) and f.stem != "__init__":
            crossings.append(f"{f.relative_to(SRC)}: a private module")
        tree = ast.parse(f.read_text(encoding="utf-8"))
        modules = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or
                                                     (node.module or "").startswith("dcmg")):
                for a in node.names:
                    if _private(a.name):
                        crossings.append(f"{f.relative_to(SRC)}:{node.lineno}: imports {a.name}")
                    modules.add(a.asname or a.name)
            elif isinstance(node, ast.Import):
                modules |= {a.asname or a.name for a in node.names if a.name.startswith("dcmg")}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and _private(node.attr)
                    and isinstance(node.value, ast.Name) and node.value.id in modules):
                crossings.append(f"{f.relative_to(SRC)}:{node.lineno}: "
                                 f"{node.value.id}.{node.attr}")
    assert not crossings, crossings


def test_no_private_attribute_of_a_model_is_read_outside_its_module():
    """Model's internals (its Jacobian pattern, its cached coefficients) are read through its
    public properties elsewhere."""
    import re

    pattern = re.compile(r"\b(model|m)\._[a-zA-Z]")
    hits = [f"{f.relative_to(SRC)}:{k}" for f in sorted(SRC.rglob("*.py")) if f.name != "model.py"
            for k, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1)
            if pattern.search(line)]
    assert not hits, hits
