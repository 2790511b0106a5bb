"""The argument rules of the public API, declared beside each function and checked by one decorator.

Every public function carries ``@checked(name=Rule, ...)`` with one rule per parameter; the
decorator binds a call's arguments to the signature and checks each given one before the function
runs: a wrong type is an :class:`~dcmg.errors.InputTypeError`, a value out of range an
:class:`~dcmg.errors.InputError`, both one line ``function: name = value: rule``. Defaults are not
re-checked. The same rules check a study file's ``[analysis]`` options at parse
(:func:`check_arguments`), so an option a call would refuse is refused before any point runs.

Why by hand: pydantic's ``validate_call`` either coerces (lax mode takes ``"3"`` for 3 and
``"yes"`` for True) or refuses numpy scalars (strict mode refuses ``np.int64(3)`` for an int); the
API needs numpy scalars taken as numbers, strings never, NaN refused, and lengths bounded before
a sequence is materialized (``range(10**9)``).
"""

from __future__ import annotations

import functools
import inspect
import math
import numbers
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from .errors import InputError, InputTypeError

__all__ = ["AnyOf", "Callback", "Choice", "FilePath", "Flag", "Instance", "Integer", "Items", "Real",
           "Reals", "Rule", "Table", "Text", "Unchecked", "check_arguments", "checked", "rules_of"]


def _show(value: Any) -> str:
    return f"{value!r:.60}"


class Rule(ABC):
    """One parameter's rule: ``check(value, name, where)`` returns the value to use or raises."""

    none: bool = False

    def check(self, value: Any, name: str, where: str) -> Any:
        if value is None:
            if self.none:
                return None
            raise InputTypeError(f"{where}: {name} = None: must be {self.what()}")
        return self.test(value, name, where)

    @abstractmethod
    def test(self, value: Any, name: str, where: str) -> Any:
        """The value to use for a value that is not None (or an InputError/InputTypeError)."""

    def fits(self, value: Any) -> bool:
        """Whether ``value`` has this rule's type (the choice of :class:`AnyOf`)."""
        try:
            self.test(value, "", "")
        except InputTypeError:
            return False
        except InputError:
            return True
        return True

    @abstractmethod
    def what(self) -> str:
        """What the rule takes, for messages ("a number", "a list", ...)."""

    def type_error(self, value: Any, name: str, where: str) -> InputTypeError:
        return InputTypeError(f"{where}: {name} = {_show(value)}: must be {self.what()}, got "
                              f"{type(value).__name__}")


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool, unit: str) -> str:
    return (f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
            + (f" {unit}" if unit else ""))


class Real(Rule):
    """A real number (numpy scalars included, bool and strings not), never NaN; infinite only with
    ``inf``; within ``[lo, hi]`` (open ends with ``lo_open`` / ``hi_open``)."""

    def __init__(self, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
                 hi_open: bool = False, none: bool = False, inf: bool = False, unit: str = ""):
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open
        self.none, self.inf, self.unit = none, inf, unit

    def what(self) -> str:
        return "a number" + (" or None" if self.none else "")

    def test(self, value, name, where):
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
            raise self.type_error(value, name, where)
        v = float(value)
        bad = (math.isnan(v) or (math.isinf(v) and not self.inf)
               or v < self.lo or v > self.hi
               or (self.lo_open and v == self.lo) or (self.hi_open and v == self.hi))
        if bad:
            rng = _interval(self.lo, self.hi, self.lo_open, self.hi_open, self.unit)
            raise InputError(f"{where}: {name} = {value!r}: must be "
                             + ("finite and " if not self.inf else "") + f"in {rng}")
        return v


class Integer(Rule):
    """An integer (numpy integers included, bool and floats not) in ``[lo, hi]``."""

    def __init__(self, lo: int, hi: int, *, none: bool = False):
        self.lo, self.hi, self.none = lo, hi, none

    def what(self) -> str:
        return "an integer" + (" or None" if self.none else "")

    def test(self, value, name, where):
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
            raise self.type_error(value, name, where)
        v = int(value)
        if not self.lo <= v <= self.hi:
            raise InputError(f"{where}: {name} = {value!r}: must be an integer in "
                             f"[{self.lo:g}, {self.hi:g}]")
        return v


class Flag(Rule):
    """True or False (numpy bools included; 0, 1 and strings not)."""

    def __init__(self, *, none: bool = False):
        self.none = none

    def what(self) -> str:
        return "True or False"

    def test(self, value, name, where):
        if not isinstance(value, bool | np.bool_):
            raise self.type_error(value, name, where)
        return bool(value)


class Choice(Rule):
    """One of the given names."""

    def __init__(self, *options: str, none: bool = False):
        self.options, self.none = options, none

    def what(self) -> str:
        return "one of " + ", ".join(map(repr, self.options))

    def test(self, value, name, where):
        if not isinstance(value, str):
            raise self.type_error(value, name, where)
        if value not in self.options:
            raise InputError(f"{where}: {name} = {_show(value)}: must be {self.what()}")
        return value


class Text(Rule):
    """A non-empty string of at most ``max_len`` characters."""

    def __init__(self, *, none: bool = False, max_len: int = 10_000):
        self.none, self.max_len = none, max_len

    def what(self) -> str:
        return "a non-empty string" + (" or None" if self.none else "")

    def test(self, value, name, where):
        if not isinstance(value, str):
            raise self.type_error(value, name, where)
        if not value.strip() or len(value) > self.max_len or "\0" in value:
            raise InputError(f"{where}: {name} = {_show(value)}: must be a non-empty string of at "
                             f"most {self.max_len} characters")
        return value


class FilePath(Rule):
    """A path (str or os.PathLike), non-empty, without NUL, each part at most 255 bytes and the
    whole at most 4096 (the limits of common file systems, so that an impossible path is refused
    before any work rather than after it)."""

    def __init__(self, *, none: bool = False):
        self.none = none

    def what(self) -> str:
        return "a path (str or Path)" + (" or None" if self.none else "")

    def test(self, value, name, where):
        if not isinstance(value, str | os.PathLike):
            raise self.type_error(value, name, where)
        s = os.fspath(value)
        if not isinstance(s, str):
            raise self.type_error(value, name, where)
        parts = s.split(os.sep)
        if (not s.strip() or "\0" in s or len(s.encode()) > 4096
                or any(len(p.encode()) > 255 for p in parts)):
            raise InputError(f"{where}: {name} = {_show(value)}: must be a non-empty path of at most "
                             "4096 bytes, each part at most 255, without NUL")
        return value


class Callback(Rule):
    """A callable (``none``: or None)."""

    def __init__(self, *, none: bool = True):
        self.none = none

    def what(self) -> str:
        return "a callable" + (" or None" if self.none else "")

    def test(self, value, name, where):
        if not callable(value):
            raise self.type_error(value, name, where)
        return value


class Instance(Rule):
    """An instance of ``cls`` (``what`` says which, for the message)."""

    def __init__(self, cls: type | tuple[type, ...], what: str, *, none: bool = False):
        self.cls, self.label, self.none = cls, what, none

    def what(self) -> str:
        return self.label + (" or None" if self.none else "")

    def test(self, value, name, where):
        if not isinstance(value, self.cls):
            raise self.type_error(value, name, where)
        return value


class Reals(Rule):
    """Real numbers (a sequence or an array of any shape, flattened to 1-D floats unless not
    ``flat``), all finite,
    each in ``[lo, hi]``, between ``min_len`` and ``max_len`` of them; the length is checked before
    the values are read, so ``range(10**9)`` is refused without building it."""

    def __init__(self, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
                 min_len: int = 1, max_len: int = 100_000, none: bool = False, unit: str = "",
                 flat: bool = True):
        self.lo, self.hi, self.lo_open, self.unit, self.flat = lo, hi, lo_open, unit, flat
        self.min_len, self.max_len, self.none = min_len, max_len, none

    def what(self) -> str:
        return "numbers (a sequence or an array)" + (" or None" if self.none else "")

    def fits(self, value) -> bool:
        return isinstance(value, Iterable | np.ndarray) and not isinstance(value, str | bytes | dict)

    def test(self, value, name, where):
        if isinstance(value, str | bytes | dict) or not isinstance(value, Iterable | np.ndarray):
            if isinstance(value, numbers.Real) and not isinstance(value, bool):
                value = [value]
            else:
                raise self.type_error(value, name, where)
        n = np.size(value) if isinstance(value, np.ndarray) else (
            len(value) if hasattr(value, "__len__") else None)
        if n is not None and not self.min_len <= n <= self.max_len:
            raise InputError(f"{where}: {name}: {n} values: must be {self.min_len} to "
                             f"{self.max_len}")
        if n is None:                           # an iterator: read at most max_len + 1
            import itertools

            value = list(itertools.islice(value, self.max_len + 1))
            if not self.min_len <= len(value) <= self.max_len:
                raise InputError(f"{where}: {name}: {len(value)}{'+' * (len(value) > self.max_len)}"
                                 f" values: must be {self.min_len} to {self.max_len}")
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError):
            raise self.type_error(value, name, where) from None
        if arr.dtype == object or arr.dtype.kind not in "iuf":
            raise InputTypeError(f"{where}: {name} = {_show(value)}: must be real numbers")
        arr = arr.astype(float)
        lo_bad = arr <= self.lo if self.lo_open else arr < self.lo
        if not np.all(np.isfinite(arr)) or np.any(lo_bad | (arr > self.hi)):
            rng = _interval(self.lo, self.hi, self.lo_open, False, self.unit)
            raise InputError(f"{where}: {name} = {_show(value)}: every value must be finite and in "
                             f"{rng}")
        return arr.ravel() if self.flat else arr


class Items(Rule):
    """A list, a tuple or another iterable (an array, dict keys; not a string, bytes or a dict) of
    ``min_len`` to ``max_len`` items, each checked by ``item``; the length is checked before an
    iterator is read past it. Returns a tuple for a tuple, else a list."""

    def __init__(self, item: Rule, *, min_len: int = 0, max_len: int = 10_000,
                 none: bool = False):
        self.item, self.min_len, self.max_len, self.none = item, min_len, max_len, none

    def what(self) -> str:
        return "a list" + (" or None" if self.none else "")

    def fits(self, value) -> bool:
        return isinstance(value, Iterable | np.ndarray) and not isinstance(value, str | bytes | dict)

    def test(self, value, name, where):
        if not self.fits(value):
            raise self.type_error(value, name, where)
        kind = tuple if isinstance(value, tuple) else list
        if hasattr(value, "__len__"):
            n = len(value)
        else:
            import itertools

            value = list(itertools.islice(value, self.max_len + 1))
            n = len(value)
        if not self.min_len <= n <= self.max_len:
            raise InputError(f"{where}: {name}: {n} items: must be {self.min_len} to "
                             f"{self.max_len}")
        return kind(self.item.check(v, f"{name}[{k}]", where) for k, v in enumerate(value))


class Table(Rule):
    """A dict of string keys whose values obey ``value``."""

    def __init__(self, value: Rule, *, none: bool = False, max_len: int = 10_000):
        self.value, self.none, self.max_len = value, none, max_len

    def what(self) -> str:
        return "a dict" + (" or None" if self.none else "")

    def fits(self, value) -> bool:
        return isinstance(value, dict)

    def test(self, value, name, where):
        if not isinstance(value, dict):
            raise self.type_error(value, name, where)
        if len(value) > self.max_len:
            raise InputError(f"{where}: {name}: {len(value)} entries: at most {self.max_len}")
        for k in value:
            if not isinstance(k, str):
                raise InputTypeError(f"{where}: {name}: key {_show(k)}: must be a string")
        return {k: self.value.check(v, f"{name}[{k!r}]", where) for k, v in value.items()}


class AnyOf(Rule):
    """The first of ``rules`` whose type fits; a value that fits none is a type error."""

    def __init__(self, *rules: Rule, none: bool = False):
        self.rules, self.none = rules, none

    def what(self) -> str:
        return " or ".join(r.what() for r in self.rules)

    def test(self, value, name, where):
        for r in self.rules:
            if r.fits(value):
                return r.check(value, name, where)
        raise self.type_error(value, name, where)


class Unchecked(Rule):
    """Checked by the function itself (a value whose rule depends on other arguments, such as
    ``**params`` named by the case); the decorator passes it on."""

    none = True

    def what(self) -> str:
        return "anything"

    def test(self, value, name, where):
        return value


def checked(**rules: Rule) -> Callable:
    """Decorate a public function with one rule per parameter (every parameter must have one: a
    missing rule is a programming error, raised at import)."""

    def decorate(fn: Callable) -> Callable:
        sig = inspect.signature(fn)
        named = {p.name for p in sig.parameters.values()
                 if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
        if named != set(rules):
            raise TypeError(f"{fn.__qualname__}: rules for {sorted(set(rules) - named)} but not "
                            f"for {sorted(named - set(rules))}")
        where = fn.__name__

        @functools.wraps(fn)
        def call(*args, **kwargs):
            try:
                bound = sig.bind(*args, **kwargs)
            except TypeError as e:
                raise InputTypeError(f"{where}: {e}") from None
            given = bound.arguments
            for name, rule in rules.items():
                if name in given:
                    given[name] = rule.check(given[name], name, where)
            return fn(*bound.args, **bound.kwargs)

        call.rules = rules
        return call

    return decorate


def check_arguments(fn: Callable, values: dict[str, Any], where: str | None = None) -> dict:
    """Check ``values`` (keyword arguments of the decorated ``fn``) by its rules, without calling
    it; returns the checked values. Unknown names are an InputError."""
    rules = fn.rules
    where = where or fn.__name__
    out = {}
    for name, value in values.items():
        if name not in rules:
            raise InputError(f"{where}: unknown option {name!r} (known: {', '.join(rules)})")
        out[name] = rules[name].check(value, name, where)
    return out


def rules_of(fn: Callable) -> dict[str, Rule] | None:
    """The rules a public function was declared with (None for an undecorated one)."""
    return getattr(fn, "rules", None)


def default_of(fn: Callable, name: str) -> Any:
    """The default of parameter ``name`` of ``fn`` (through its decorators): an analysis' defaults
    are written once, in its function's signature, and its study options and command-line options
    read them from there."""
    p = inspect.signature(fn).parameters[name]
    if p.default is inspect.Parameter.empty:
        raise TypeError(f"{getattr(fn, '__name__', fn)}: parameter {name!r} has no default")
    return p.default
