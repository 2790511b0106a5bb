"""Plug-in files: a user's own controllers, read from a Python file (``--plugin FILE.py``).

A plug-in file is a Python module that defines one or more subclasses of
:class:`dcmg.ControllerType` (docs/controllers.md, Writing a controller). :func:`load_plugin` runs
it as a module of its own and registers every concrete controller class it defines with
:func:`dcmg.register_controller`; from then on ``controller.type = "<name>"`` works in case files,
``--set``, ``dcmg compare --controllers``, sweeps and studies like a shipped controller. Reading
the same file again replaces its controllers (a study's workers read it once per task); a name
registered by another file is refused. A file that cannot be read, raises while it runs or defines
no controller is a one-line :class:`~dcmg.errors.InputError` naming the file (and the line).

A study carries its plug-ins' text to the workers (:func:`load_plugin_source`), so a worker on
another machine needs no copy of the file.
"""

from __future__ import annotations

import hashlib
import inspect
import sys
import traceback
import types
from pathlib import Path

from .arguments import FilePath, Text, checked
from .controllers.base import ControllerType
from .controllers.registry import CONTROLLERS, register_controller
from .errors import InputError

#: the origin (file) of each controller a plug-in registered
ORIGINS: dict[str, str] = {}
#: the source text of every plug-in read, by origin (a study sends them to its workers)
SOURCES: dict[str, str] = {}
#: largest plug-in file read
MAX_PLUGIN_BYTES = 4 * 2 ** 20


@checked(path=FilePath())
def load_plugin(path: str | Path) -> list[str]:
    """Register the controllers a plug-in file defines.

    Parameters
    ----------
    path : str or Path
        A Python file (``.py``) defining :class:`dcmg.ControllerType` subclasses.

    Returns
    -------
    list of str
        The names of the controllers registered, in the order the file defines them.

    Raises
    ------
    InputError
        The file is missing, not a ``.py`` file, fails to run or defines no controller (one line).

    Examples
    --------
    >>> import dcmg
    >>> from pathlib import Path
    >>> _ = Path("hold.py").write_text('''
    ... import dcmg
    ... from dcmg.controllers.droop import V_REF
    ...
    ... class Hold(dcmg.ControllerType):
    ...     name = "hold"
    ...     params = (V_REF,)
    ...
    ...     def assemble(self, asm):
    ...         part = dcmg.Part()
    ...         part.u0 = [(asm.idx, asm.ctrl.V_ref[asm.idx])]
    ...         return part
    ... ''')
    >>> dcmg.load_plugin("hold.py")
    ['hold']
    >>> case = dcmg.load_case("paper4", overrides={"controller.type": "hold"})
    >>> dcmg.equilibrium(case).u.tolist() == case.controller.V_ref.tolist()
    True
    """
    p = Path(path)
    if p.suffix != ".py":
        raise InputError(f"{path}: a plug-in is a Python file (.py)")
    try:
        if p.stat().st_size > MAX_PLUGIN_BYTES:
            raise InputError(f"{path}: a plug-in file is at most {MAX_PLUGIN_BYTES} bytes")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such plug-in file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read the plug-in: {e}") from None
    if not text.strip():
        raise InputError(f"{path}: defines no controller (the file is empty)")
    return load_plugin_source(text, str(p.resolve()))


@checked(text=Text(max_len=MAX_PLUGIN_BYTES), origin=Text(max_len=4096))
def load_plugin_source(text: str, origin: str) -> list[str]:
    """Register the controllers a plug-in's source ``text`` defines (``origin``: its file, named in
    messages and tracebacks). See :func:`load_plugin`."""
    digest = hashlib.sha256(origin.encode()).hexdigest()[:12]
    modname = f"dcmg_plugin_{Path(origin).stem.replace('-', '_')}_{digest}"
    module = types.ModuleType(modname)
    module.__file__ = origin
    sys.modules[modname] = module          # dataclasses and pickling look the module up
    try:
        code = compile(text, origin, "exec")
        exec(code, module.__dict__)
    except SyntaxError as e:
        sys.modules.pop(modname, None)
        raise InputError(f"{origin}: line {e.lineno}: SyntaxError: {e.msg}") from None
    except InputError as e:
        sys.modules.pop(modname, None)
        raise InputError(f"{origin}: {e}") from None
    except Exception as e:                  # the plug-in's own error: its line, one message
        sys.modules.pop(modname, None)
        line = next((f.lineno for f in reversed(traceback.extract_tb(e.__traceback__))
                     if f.filename == origin), None)
        at = f"line {line}: " if line is not None else ""
        raise InputError(f"{origin}: {at}{type(e).__name__}: {e}") from None
    found = [c for c in vars(module).values()
             if inspect.isclass(c) and issubclass(c, ControllerType) and c.__module__ == modname
             and not inspect.isabstract(c) and c.name]
    if not found:
        sys.modules.pop(modname, None)
        raise InputError(f"{origin}: defines no controller (a subclass of dcmg.ControllerType "
                         "with a name)")
    names = []
    for cls in found:
        name = cls.name
        other = ORIGINS.get(name)
        if name in CONTROLLERS and other != origin and other is not None:
            by = f"by {other}" if other else "already"
            raise InputError(f"{origin}: controller {name!r} is registered {by}")
        try:
            ct = cls()
        except Exception as e:
            raise InputError(f"{origin}: {cls.__name__}(): {type(e).__name__}: {e}") from None
        try:
            register_controller(ct, replace=name in CONTROLLERS)
        except InputError as e:
            raise InputError(f"{origin}: {e}") from None
        ORIGINS[name] = origin
        names.append(name)
    SOURCES[origin] = text
    return names
