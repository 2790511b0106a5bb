"""Tables of the docs generated from the code (the parameter registry, the controllers).

``python -m dcmg.docgen`` rewrites the generated blocks of ``docs/**/*.md`` in place; a test fails when
a block is stale. A block is delimited by ``<!-- BEGIN generated:<name> -->`` and
``<!-- END generated:<name> -->``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from .controllers.registry import controllers_table, markdown_table

DOCS = Path(__file__).resolve().parents[2] / "docs"


def converter_table() -> str:
    """One row per averaged-converter parameter (:data:`dcmg.components.converter.PARAMS`)."""
    from .components.converter import MODELS, PARAMS

    rows = ["| field | unit | default | bounds | what |", "|---|---|---|---|---|",
            f"| `model` | | `\"{MODELS[0]}\"` | {', '.join(f'`{m}`' for m in MODELS)} | the "
            "converter model: one name, or one per DG |"]
    for p in PARAMS.values():
        default = "none" if p.default is None else f"{p.default:g}"
        rows.append(f"| `{p.name}` | {p.unit} | {default} | {p.bounds_text} | {p.doc} (a number or "
                    "a per-DG list) |")
    return "\n".join(rows)


def study_analyses_table() -> str:
    """One row per study analysis: the function it calls and its options with their defaults."""
    from .analysis.registry import study_analyses

    rows = ["| `kind` | calls | options (default) |", "|---|---|---|"]
    for k, a in study_analyses().items():
        opts = ", ".join(f"`{n}` ({_toml(f.default)})" for n, f in a.options.model_fields.items())
        rows.append(f"| `{k}` | `{a.call}` | {opts} |")
    return "\n".join(rows)


def _toml(v) -> str:
    """A default as it is written in TOML (none: not set, the function's own default)."""
    if v is None:
        return "not set"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return f"{v:g}" if isinstance(v, float) else str(v)


def study_metrics_table() -> str:
    """One row per study metric: analysis, name, type, meaning."""
    from .analysis.registry import study_analyses

    rows = ["| analysis | metric | type | what |", "|---|---|---|---|"]
    kinds = study_analyses().values()
    for a in [a for a in kinds if not a.per_controller] + [a for a in kinds if a.per_controller]:
        for name, (t, what) in a.metrics.items():
            if a.per_controller:
                rows.append(f"| `{a.kind}` | `<controller>.{name}` | {t} | {what}, per compared "
                            "controller |")
            else:
                rows.append(f"| `{a.kind}` | `{name}` | {t} | {what} |")
    return "\n".join(rows)


BLOCKS = {"controller-parameters": lambda: markdown_table(shipped=True),
          "controllers": lambda: controllers_table(shipped=True),
          "converter-parameters": converter_table, "study-analyses": study_analyses_table,
          "study-metrics": study_metrics_table}
_RE = re.compile(r"(<!-- BEGIN generated:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END generated:"
                 r"(?P=name) -->)", re.S)


def render(text: str) -> str:
    """``text`` with every generated block replaced by its current content."""
    return _RE.sub(lambda m: m.group(1) + BLOCKS[m["name"]]() + "\n" + m.group(4), text)


def stale(docs: Path = DOCS) -> list[str]:
    """The docs files whose generated blocks differ from the code."""
    return [p.relative_to(docs).as_posix() for p in sorted(docs.rglob("*.md"))
            if render(p.read_text()) != p.read_text()]


def main() -> int:
    changed = 0
    for p in sorted(DOCS.rglob("*.md")):
        old = p.read_text()
        new = render(old)
        if new != old:
            p.write_text(new)
            print(f"updated {p}")
            changed += 1
    return 0 if changed >= 0 else 1


if __name__ == "__main__":
    sys.exit(main())
