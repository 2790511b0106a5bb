"""Controller parameters and the voltage band: the declarations a controller module makes.

A controller (:mod:`dcmg.controllers.base`) declares its parameters as :class:`Param` entries; the
registry (:mod:`dcmg.controllers.registry`) gathers them into the case-file schema, its docs, the
``--set`` help, sweeps and figure labels. The band (:class:`Band`) is common to every controller.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

#: symbols a symbolic value may use (resolved against the band, :meth:`Band.symbols`)
SYMBOLS = ("V*", "V_max", "V_min", "V_n", "D")


@dataclass(frozen=True)
class Band:
    """The voltage band ``[V_min, V_max] = [(1 - mu) V_n, (1 + mu) V_n]``, its centre ``V*`` and its
    half-width ``D`` (the paper's Delta). The one home of these constants."""

    V_n: float
    mu: float

    @cached_property
    def V_max(self) -> float:
        return (1.0 + self.mu) * self.V_n

    @cached_property
    def V_min(self) -> float:
        return (1.0 - self.mu) * self.V_n

    @cached_property
    def V_star(self) -> float:
        return 0.5 * (self.V_max + self.V_min)

    @cached_property
    def D(self) -> float:
        return 0.5 * (self.V_max - self.V_min)

    def symbols(self) -> dict[str, float]:
        """Values of the symbols a case file may use (``V*``, ``V_max``, ``V_min``, ``V_n``, ``D``)."""
        return {"V*": self.V_star, "V_max": self.V_max, "V_min": self.V_min, "V_n": self.V_n,
                "D": self.D}


@dataclass(frozen=True)
class Param:
    """One controller parameter.

    Attributes
    ----------
    name : str
        Field name in ``[controller]`` and in ``--set controller.<name>``.
    symbol : str
        The paper's symbol as LaTeX (figure labels).
    unit : str
        SI unit ("" for dimensionless).
    default : float, str or None
        Default value (a string is a symbolic value; None: computed by ``derive``).
    lo, hi : float
        Plausibility bounds; ``lo_open`` excludes ``lo``.
    per_dg : bool
        A number for all DGs or a list with one entry per DG; else one number.
    symbolic : bool
        Symbolic values ``"<factor> <symbol>"`` allowed (symbols: :data:`SYMBOLS`).
    doc : str
        What it does.
    rule : str
        A rule beyond the bounds (shown in the docs; the controller that declares it checks it in
        :meth:`~dcmg.controllers.base.ControllerType.check`).
    derive : callable or None
        The default as a function of the band, for ``default = None``.
    hi_symbol : str
        A band symbol (:data:`SYMBOLS`) whose value is an open upper bound beside ``hi``.

    Examples
    --------
    >>> import dcmg
    >>> k_r = dcmg.Param("k_r", "k_r", "1/s", 5.0, 0.0, 1e6, True,
    ...                  "integral gain of the voltage restoration", lo_open=True)
    >>> k_r.path, k_r.bounds_text, k_r.label
    ('controller.k_r', '(0, 1e+06] 1/s', '$k_r$ [1/s]')
    >>> k_r.check(5.0), k_r.check(0.0)                  # 0 is outside the open lower bound
    (True, False)
    >>> m_d = dcmg.controllers.PARAMS["m_d"]             # a shipped one: droop's slope, "D"
    >>> band = dcmg.load_case("paper4").controller.band
    >>> m_d.default, m_d.default_for(band) == band.D
    ('D', True)
    """

    name: str
    symbol: str
    unit: str
    default: float | str | None
    lo: float
    hi: float
    per_dg: bool
    doc: str
    lo_open: bool = False
    symbolic: bool = False
    rule: str = ""
    hi_open: bool = False
    derive: Callable[[Band], float] | None = None
    hi_symbol: str = ""

    @property
    def path(self) -> str:
        return f"controller.{self.name}"

    @property
    def bounds_text(self) -> str:
        if self.hi_symbol:
            return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi_symbol})"
                    + (f" {self.unit}" if self.unit else ""))
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}" \
            + (f" {self.unit}" if self.unit else "")

    def check(self, value: float, band: Band | None = None) -> bool:
        """Whether a resolved value lies within the plausibility bounds (and below the band symbol
        ``hi_symbol`` when ``band`` is given)."""
        ok = ((value > self.lo if self.lo_open else value >= self.lo)
              and (value < self.hi if self.hi_open else value <= self.hi))
        if ok and self.hi_symbol and band is not None:
            ok = value < band.symbols()[self.hi_symbol]
        return ok

    def bounds_for(self, band: Band) -> str:
        """The bounds as a user reads them in an error, with the band symbol's value."""
        if not self.hi_symbol:
            return self.bounds_text
        lo = f"{'(' if self.lo_open else '['}{self.lo:g}"
        unit = f" {self.unit}" if self.unit else ""
        return f"{lo}, {self.hi_symbol} = {band.symbols()[self.hi_symbol]:g}{unit})"

    @property
    def label(self) -> str:
        """Axis label: ``$\\tau_p$ [s]``."""
        return f"${self.symbol}$" + (f" [{self.unit}]" if self.unit else " [-]")



    def default_for(self, band: Band) -> float:
        """The default's value for ``band`` (a symbolic default resolved, a derived one computed)."""
        if self.default is None:
            return float(self.derive(band))
        if isinstance(self.default, str):
            return resolve_symbolic(self.default, band)
        return float(self.default)


#: a symbolic value: an optional factor and a symbol (``"2 D"``, ``"0.7*D"``, ``"V*"``)
SYMBOLIC = re.compile(
    r"^\s*(?:(?P<f>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*\*?\s*)?"
    r"(?P<s>V\*|V_star|V_max|V_min|V_n|D)\s*$"
)


def resolve_symbolic(text: str, band: Band) -> float | None:
    """The value of a symbolic value ``"<factor> <symbol>"`` for ``band`` (None: not one)."""
    m = SYMBOLIC.match(str(text))
    if not m:
        return None
    sym = "V*" if m["s"] == "V_star" else m["s"]
    return (float(m["f"]) if m["f"] else 1.0) * band.symbols()[sym]
