"""Case files a person can read: TOML laid out like the shipped cases.

A header of comments (how the file was made), then the tables in the order docs/case-file.md
documents them: ``[case]``, ``[per_unit]``, one ``[[bus]]``, ``[[line]]``, ``[[dg]]`` and ``[[load]]``
block per element, ``[communication]``, ``[controller]``, ``[converter]``, ``[scale]``,
``[scenario]``, one ``[[event]]`` block per event, ``[operating_points.<name>]`` and
``[variants.<name>]``. Keys keep their order within a table. Values are written by tomli-w, so
numbers round-trip exactly: writing, loading and writing again gives the same text.

tomli-w writes a list of tables as one inline array; the ``[[...]]`` layout is why this module
exists.
"""

from __future__ import annotations

from pathlib import Path

#: the order of the top-level tables (docs/case-file.md); anything else follows in its own order
ORDER = ("case", "per_unit", "bus", "line", "dg", "load", "communication", "controller",
         "converter", "scale", "scenario", "event", "operating_points", "variants")
#: the lists of tables written as one ``[[name]]`` block per element
BLOCKS = ("bus", "line", "dg", "load", "event")


#: arrays longer than this are wrapped, several elements per line
WIDTH = 100


def _scalar(v) -> str:
    import tomli_w

    return tomli_w.dumps({"x": v})[4:].rstrip("\n")


def _value(v) -> str:
    """A value on one line: scalars as tomli-w writes them, arrays and tables inline."""
    if isinstance(v, dict):
        parts = [f"{_key(k)} = {_value(x)}" for k, x in v.items()]
        return "{ " + ", ".join(parts) + " }" if parts else "{}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return _scalar(v)


def _key(key: str) -> str:
    import tomli_w

    return tomli_w.dumps({key: 0}).rsplit(" = ", 1)[0]


def _pair(key: str, value) -> str:
    """``key = value``; an array too long for one line is wrapped, whole elements per line."""
    k = _key(key)
    one = f"{k} = {_value(value)}"
    if len(one) <= WIDTH or not isinstance(value, list | tuple) or not value:
        return one
    lines, cur = [f"{k} = ["], "   "
    for x in value:
        item = f" {_value(x)},"
        if len(cur) + len(item) > WIDTH and cur.strip():
            lines.append(cur)
            cur = "   "
        cur += item
    lines += [cur, "]"]
    return "\n".join(lines)


def _table(name: str, body: dict) -> list[str]:
    """A ``[name]`` table: its plain keys, then its sub-tables as ``[name.sub]``."""
    plain = {k: v for k, v in body.items() if not isinstance(v, dict)}
    subs = {k: v for k, v in body.items() if isinstance(v, dict)}
    out = [f"[{name}]", *(_pair(k, v) for k, v in plain.items())] if plain or not subs else []
    for k, v in subs.items():
        if out:
            out.append("")
        out += _table(f"{name}.{_key(k)}", v)
    return out


def _is_blocks(key: str, value) -> bool:
    return (key in BLOCKS and isinstance(value, list) and bool(value)
            and all(isinstance(e, dict) for e in value))


def case_text(raw: dict, header: str = "") -> str:
    """The TOML text of a raw case, laid out like the shipped cases (see the module docstring).

    ``header`` lines are written as comments at the top (a leading ``#`` is kept as given).
    """
    lines: list[str] = []
    for h in header.splitlines():
        lines.append(h if h.startswith("#") else f"# {h}" if h else "#")
    keys = [k for k in ORDER if k in raw] + [k for k in raw if k not in ORDER]
    # top-level plain keys first: after a table header a key would belong to that table
    plain = [k for k in keys if not isinstance(raw[k], dict) and not _is_blocks(k, raw[k])]
    if plain:
        lines += ["", *(_pair(k, raw[k]) for k in plain)]
    for k in keys:
        v = raw[k]
        if _is_blocks(k, v):
            for e in v:
                lines += ["", f"[[{k}]]", *(_pair(a, b) for a, b in e.items())]
        elif isinstance(v, dict):
            lines += ["", *_table(_key(k), v)]
    return "\n".join(lines).lstrip("\n") + "\n"


def write_case(raw: dict, path: str | Path, header: str = "") -> Path:
    """Write a raw case as readable TOML (atomically)."""
    from .io import write_text

    return write_text(Path(path), case_text(raw, header))
