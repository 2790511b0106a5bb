"""Reading a case file: the TOML text (size-limited), ``--set`` values and dotted paths applied to the
raw tables, and pydantic's errors turned into one line naming the field and value."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..errors import InputError, InputTypeError
from .schema import LISTS, TABLES, EventIn, case_model

#: largest case file read (the 10,000-bus generated feeders are about 3 MB)
MAX_CASE_BYTES = 64 * 2 ** 20


def read_text(path: str | Path, what: str = "case file") -> str:
    """A TOML file's text: readable, at most :data:`MAX_CASE_BYTES`, UTF-8 (one-line
    :class:`InputError` naming the file otherwise)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read {what} ({e.strerror or e})") from None
    if len(data) > MAX_CASE_BYTES:
        raise InputError(f"{p}: {len(data)} bytes: a {what} may have at most {MAX_CASE_BYTES} "
                         "bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError(f"{p}: line {line}: not UTF-8 text (byte {data[e.start]:#04x}); TOML files "
                         "are UTF-8") from None


def read_toml(path: str | Path) -> dict:
    """Parse a TOML case file (one-line :class:`InputError` on failure)."""
    p = Path(path)
    text = read_text(p)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{p}: malformed TOML: {e}") from None
    except RecursionError:
        raise InputError(f"{p}: malformed TOML: nested too deeply") from None


def parse_cli_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (number, array, bool, quoted string) or a bare word."""
    try:
        return tomllib.loads(f"x = {text}")["x"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def flatten_paths(d: dict, where: str, prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted paths (``{"a": {"b": 1}}`` -> ``{"a.b": 1}``). A path given twice,
    as a quoted key (``"a.b" = 1``) and as a dotted one (``a.b = 2``), is an InputError naming
    ``where``: TOML allows both in one table, and one would silently win."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        items = flatten_paths(v, where, key + ".").items() if isinstance(v, dict) else [(key, v)]
        for path, val in items:
            if path in out:
                raise InputError(f"{where}.{path}: given twice (as a quoted and as a dotted key): "
                                 "give it once")
            out[path] = val
    return out


def _model_fields(model) -> dict[str, str]:
    """Map accepted keys (names and aliases) to field names."""
    keys = {}
    for name, f in model.model_fields.items():
        keys[f.alias or name] = name
        keys[name] = name
    return keys


def set_path(raw: dict, path: str, value: Any, source: str, origin: str = "--set") -> None:
    """Set ``value`` at dotted ``path`` in the raw case dictionary (validated against the schema).

    Paths: ``controller.<field>``, ``scale.<field>``, ``scenario.t_end``, ``case.V_n``,
    ``per_unit.<R|L>``, ``<bus|line|dg|load>.<name>.<field>``, ``communication.<field>``,
    ``event.<index>.<field>`` (events by their 0-based index in the file, as validation errors
    name them: ``event.1.factor`` is the second ``[[event]]``'s factor).
    """
    if not isinstance(path, str):
        raise InputTypeError(f"{source}: {origin} {path!r}: a parameter path is a dotted string")
    parts = path.split(".")
    bad = f"{source}: {origin} {path}"
    head = parts[0]
    case_model()
    if head in TABLES and len(parts) == 2:
        fields = _model_fields(TABLES[head])
        if parts[1] not in fields:
            raise InputError(
                f"{bad}: unknown field '{parts[1]}' in [{head}] "
                f"(known: {', '.join(sorted(set(fields.values())))})"
            )
        raw.setdefault(head, {})[parts[1]] = value
        return
    if head in LISTS and head != "event" and len(parts) == 3:
        items = raw.get(head, [])
        match = [it for it in items if str(it.get("name")) == parts[1]]
        if not match:
            names = ", ".join(str(it.get("name")) for it in items)
            raise InputError(f"{bad}: no {head} named '{parts[1]}' (known: {names})")
        fields = _model_fields(LISTS[head])
        if parts[2] not in fields or parts[2] == "name":
            raise InputError(
                f"{bad}: unknown field '{parts[2]}' for a {head} "
                f"(known: {', '.join(sorted(set(fields.values()) - {'name'}))})"
            )
        match[0][parts[2]] = value
        return
    if head == "event" and len(parts) == 3:     # events have no names: their index in the file
        items = raw.get("event", [])
        if not (parts[1].isdigit() and int(parts[1]) < len(items)):
            raise InputError(f"{bad}: no event {parts[1]!r}: events are addressed by their index "
                             f"in the file, 0 to {len(items) - 1}" if items else
                             f"{bad}: the case has no [[event]]")
        fields = _model_fields(EventIn)
        if parts[2] not in fields:
            raise InputError(f"{bad}: unknown field '{parts[2]}' for an event "
                             f"(known: {', '.join(sorted(set(fields.values())))})")
        items[int(parts[1])][parts[2]] = value
        return
    known = ", ".join([f"{t}.<field>" for t in TABLES] + [f"{t}.<name>.<field>" for t in LISTS
                                                            if t != "event"] + ["event.<index>.<field>"])
    raise InputError(f"{bad}: unknown path (known forms: {known})")


def _loc_text(loc: tuple, raw: dict) -> str:
    out, node = [], raw
    for part in loc:
        if isinstance(part, int):
            name = node[part].get("name") if isinstance(node, list) and isinstance(
                node[part], dict) else None
            out[-1] = f"{out[-1]}[{name if name is not None else part}]" if out else str(part)
            node = node[part] if isinstance(node, list) else node
        else:
            out.append(str(part))
            node = node.get(part, {}) if isinstance(node, dict) else {}
    return ".".join(out)


def _loc_value(loc: tuple, raw: Any) -> Any:
    node = raw
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def first_error(e: ValidationError, raw: dict, source: str) -> InputError:
    err = e.errors()[0]
    # drop the union-branch tags pydantic appends to a location ('float', 'str', 'list[...]')
    loc = tuple(p for p in err["loc"]
                if not (isinstance(p, str) and ("[" in p or p in ("float", "str"))))
    path = _loc_text(loc, raw)
    msg = err["msg"]
    if err["type"] == "missing":
        return InputError(f"{source}: {path}: required field is missing")
    if err["type"] == "extra_forbidden":
        return InputError(f"{source}: {path}: unknown field")
    val = err.get("input", _loc_value(loc, raw))
    return InputError(f"{source}: {path} = {val!r}: {msg[0].lower() + msg[1:]}")
