"""Built-in cases shipped as TOML data inside the package."""

from __future__ import annotations

import tomllib
from importlib import resources

from ..errors import InputError

__all__ = [
    "builtin_names", "builtin_raw",
]


def builtin_names() -> list[str]:
    """Names of the built-in cases."""
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir()
                  if p.name.endswith(".toml"))


def builtin_raw(name: str) -> dict:
    """Parsed TOML of the built-in case ``name``."""
    if name not in builtin_names():
        raise InputError(f"unknown case '{name}': not a built-in case ({', '.join(builtin_names())})"
                         " nor an existing .toml file")
    return tomllib.loads(resources.files(__name__).joinpath(f"{name}.toml").read_text("utf-8"))
