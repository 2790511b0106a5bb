"""Case files (TOML): schema, validation, variants, ``--set`` overrides, and the build into core objects.

This is the input edge. Every mistake becomes one :class:`~dcmg.errors.InputError` line naming the
file, the field, the value and the rule it breaks. The full reference is ``docs/case-file.md``.

Modules: :mod:`.schema` (the tables' pydantic models), :mod:`.reading` (TOML, ``--set`` paths,
error lines), :mod:`.network` (the grid, converters and links from the tables), :mod:`.build`
(variants, overrides and the case), :mod:`.loading` (a case by name or file).
"""

from .build import build_case, rebuild
from .loading import load_case, variant_names
from .reading import MAX_CASE_BYTES, flatten_paths, parse_cli_value, read_text, read_toml, set_path
from .schema import case_model

__all__ = ["MAX_CASE_BYTES", "build_case", "case_model", "flatten_paths", "load_case",
           "parse_cli_value", "read_text", "read_toml", "rebuild", "set_path", "variant_names"]
