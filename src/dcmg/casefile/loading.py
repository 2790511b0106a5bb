"""A case by name or file, with its variant and ``--set`` overrides (:func:`load_case`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..arguments import AnyOf, FilePath, Integer, Table, Text, Unchecked, checked
from ..model.case import Case
from .build import build_case
from .reading import parse_cli_value, read_toml


def variant_names(case: str | Path) -> list[str]:
    """Names of the variants a built-in case or case file defines."""
    from ..cases import builtin_names, builtin_raw

    raw = builtin_raw(str(case)) if str(case) in builtin_names() else read_toml(case)
    return [str(k) for k in (raw.get("variants") or {})]


@checked(case=FilePath(), scheme=AnyOf(Text(max_len=200), Integer(0, 10**9), none=True),
         overrides=Table(Unchecked(), none=True))
def load_case(case: str | Path, scheme: str | None = None,
              overrides: dict[str, Any] | None = None) -> Case:
    """Load a built-in case by name or a TOML case file by path.

    Parameters
    ----------
    case : str or Path
        Built-in name (see :func:`dcmg.cases`) or path to a ``.toml`` file.
    scheme : str, optional
        Variant to apply (for ``paper4``: ``"1"``..``"5"``, ``"pi"``).
    overrides : dict, optional
        Dotted path -> value (the CLI's ``--set``); strings are parsed as TOML literals.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="5", overrides={"controller.tau_p": 20.0})
    >>> case.label, case.network.n_dg
    ('paper4 (scheme 5)', 4)
    >>> case.controller.tau_p.tolist()
    [20.0, 20.0, 20.0, 20.0]
    >>> dcmg.load_case("ieee33").network.n_bus                  # the IEEE 33-bus feeder
    33
    >>> dcmg.load_case("paper4", overrides={"controller.type": "droop"}).controller.types
    ('droop', 'droop', 'droop', 'droop')
    >>> try:
    ...     dcmg.load_case("paper4", scheme="9")
    ... except dcmg.InputError as e:                          # one line naming the variants
    ...     print("pi" in str(e))
    True
    """
    from ..cases import builtin_names, builtin_raw

    p = Path(case)
    if str(case) in builtin_names() and not p.suffix:
        raw, source = builtin_raw(str(case)), str(case)
    elif p.suffix == ".toml" or p.exists():
        raw, source = read_toml(p), str(p)
    else:
        raw, source = builtin_raw(str(case)), str(case)  # raises the unknown-case error
    ov = {k: (parse_cli_value(v) if isinstance(v, str) else v)
          for k, v in (overrides or {}).items()}
    return build_case(raw, source, None if scheme is None else str(scheme), ov)
