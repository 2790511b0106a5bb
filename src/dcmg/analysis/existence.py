"""The existence condition of Nahata and Ferrari-Trecate for equilibria with constant-power loads
under the consensus layer of Tucci et al. (:mod:`dcmg.controllers.tucci`), beside dcmg's
loadability limit for the same grid (docs/cases.md, nahata-cpl).

Nahata and Ferrari-Trecate, "On existence of equilibria, voltage balancing, and current sharing in
consensus-based DC microgrids", ECC 2020 (arXiv 2005.00068): with one DG per bus, ``W =
diag(I_rated)``, ``D = W^-1``, ``L_e`` the lines' conductance Laplacian, ``Y``, ``I_l``, ``P`` the
buses' load conductances, currents and powers and ``V_ref`` the DGs' references, the steady state
(proportional sharing ``D I = alpha 1`` and ``1^T W V = 1^T W V_ref``) of the grid without its
constant-power part solves ``cL V = cI`` with::

    L_t  = W - W 1 1^T W / (1^T W 1)
    cL   = [L_e + L_t D Y; 1^T W],   cLt = [L_t D; 0],   cI = [-L_t D I_l; 1^T W V_ref]
    V*   = pinv(cL) cI
    Pcri = 4 diag(V*)^-1 pinv(cL) cLt diag(V*)^-1,       Delta = ||Pcri P||_inf

If ``Delta < 1`` the source states that an equilibrium exists with every bus voltage in
``[(1 - d) V*, (1 + d) V*]``, ``d = (1 - sqrt(1 - Delta)) / 2``. ``Delta`` is linear in ``P``: the
condition holds for every factor on the constant powers below ``1 / Delta``, so ``1 / Delta``
cannot exceed the loadability limit (the factor where the equilibrium branch ends,
:func:`dcmg.equilibrium`) if the condition is sufficient.

``Delta`` is computed as in the source's public script, with the signed entries of ``Pcri``.
``Pcri`` has entries of both signs (the consensus couples every bus), and the contraction argument
behind such conditions needs their magnitudes: with ``x = V / V* - 1`` the steady state is the
fixed point ``x = -(Pcri / 4) diag(1 / (1 + x)) P``, which maps ``|x|_inf <= d`` into itself when
``|| |Pcri| P ||_inf / (4 (1 - d)) <= d``, i.e. ``4 d (1 - d) >= Delta_abs``, so
``Delta_abs = || |Pcri| P ||_inf < 1`` proves an equilibrium within ``d_abs`` (Brouwer). On that
ball the map's Lipschitz constant is at most ``q = Delta_abs / (4 (1 - d_abs)^2) = d_abs / (1 -
d_abs) < 1``: the equilibrium in the ball is unique (and every equilibrium within a smaller
interval, such as the source's, is that one). dcmg reports both forms; ``Delta <= Delta_abs``,
with equality when every row of ``Pcri`` weighting ``P`` has one sign.

dcmg's loadability limit is the fold of the equilibrium branch through ``V*`` (the high-voltage
branch); beyond it, equilibria far from ``V*`` may still exist, so a factor bound above the fold
is not, by itself, a claim of equilibria that do not exist: what it claims is an equilibrium
within its interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..arguments import Flag, checked
from ..errors import InputError
from ..io import save, to_json, write_frame, write_text
from ..model.case import Case, case_rule
from ..steady.constant_power import LOADABILITY_MAX
from .protocol import Options, StudyAnalysis, number

#: the controller whose steady state the condition is derived for
CONTROLLER = "tucci_consensus"
#: the loadability limit is the last factor the continuation solved, to about this share
LOADABILITY_RTOL = 2e-3
#: the most buses the condition takes: its pseudo-inverse is dense (n^2 memory, n^3 time)
BUSES_MAX = 2000


def _problem(case: Case) -> str | None:
    """Why the condition does not apply to ``case`` (None: it does)."""
    net, types = case.network, case.controller.types
    bad = sorted({t for t in types if t != CONTROLLER})
    if bad:
        return (f"controller.type = {', '.join(bad)}: the existence condition is derived for "
                f"the steady state of {CONTROLLER} on every DG")
    if len(net.buses) > BUSES_MAX:
        return (f"{len(net.buses)} buses: the existence condition's dense pseudo-inverse takes at "
                f"most {BUSES_MAX} buses (memory and time grow as n^2 and n^3)")
    counts = np.bincount(net.dg_bus, minlength=len(net.buses))
    if np.any(counts != 1):
        b = net.buses[int(np.flatnonzero(counts != 1)[0])]
        return (f"bus.{b}: the existence condition needs exactly one DG on every bus "
                f"(bus {b} has {int(counts[np.flatnonzero(counts != 1)[0]])})")
    return None


def condition_matrices(net, V_ref: np.ndarray) -> dict:
    """``V*``, ``Pcri`` and the bus vectors of :func:`cpl_existence` for the network ``net`` (one DG
    per bus, every unit connected) and the DGs' references ``V_ref`` [V], in bus order."""
    nb = len(net.buses)
    order = np.argsort(net.dg_bus)                      # DG of each bus
    w = net.I_rated[order]
    W, D = np.diag(w), np.diag(1.0 / w)
    g = 1.0 / net.R_line
    Le = np.zeros((nb, nb))
    np.add.at(Le, (net.line_from, net.line_from), g)
    np.add.at(Le, (net.line_to, net.line_to), g)
    np.add.at(Le, (net.line_from, net.line_to), -g)
    np.add.at(Le, (net.line_to, net.line_from), -g)
    per_bus = {k: np.bincount(net.load_bus, weights=v, minlength=nb)
               for k, v in (("G", net.G_load), ("I", net.I_load),
                            ("P", net.P_load if net.P_load is not None else np.zeros(len(net.loads))))}
    one = np.ones(nb)
    Lt = W - np.outer(W @ one, one @ W) / (one @ W @ one)
    cL = np.vstack([Le + Lt @ D @ np.diag(per_bus["G"]), one @ W])
    cLt = np.vstack([Lt @ D, np.zeros(nb)])
    cI = np.concatenate([-Lt @ D @ per_bus["I"], [one @ W @ V_ref[order]]])
    pinv = np.linalg.pinv(cL)
    V_star = pinv @ cI
    iv = np.diag(1.0 / V_star)
    Pcri = 4.0 * iv @ pinv @ cLt @ iv
    return {"V_star": V_star, "Pcri": Pcri, "P": per_bus["P"], "residual":
            float(np.max(np.abs(cL @ V_star - cI)))}


def bound(Delta: float) -> tuple[float, float] | None:
    """``(d-, d+) = ((1 - sqrt(1 - Delta)) / 2, (1 + sqrt(1 - Delta)) / 2)`` for ``Delta < 1``
    (the roots of ``4 d (1 - d) = Delta``); None when the condition fails."""
    if not Delta < 1.0:
        return None
    r = np.sqrt(1.0 - Delta)
    return 0.5 * (1.0 - r), 0.5 * (1.0 + r)


@checked(case=case_rule(), loadability=Flag())
def cpl_existence(case: Case, loadability: bool = True) -> CplExistence:
    """Nahata and Ferrari-Trecate's existence condition for ``case`` in normal operation, and (with
    ``loadability``) dcmg's equilibrium and loadability limit beside it (module docstring).

    Raises an InputError when the case has a controller other than ``tucci_consensus`` or a bus
    without exactly one DG.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("nahata-cpl")             # 6 DGUs, 100 W of constant power per bus
    >>> ex = dcmg.cpl_existence(case, loadability=False)  # loadability=True: dcmg's limit beside
    >>> ex.V_star.shape, ex.Pcri.shape, ex.P.tolist()
    ((6,), (6, 6), [100.0, 100.0, 100.0, 100.0, 100.0, 100.0])
    >>> bool(ex.Delta <= ex.Delta_abs)                  # the signed entries' form is the smaller
    True
    >>> lo, hi = ex.interval()                          # where the source puts the equilibrium
    >>> bool((lo < ex.V_star).all() and (ex.V_star < hi).all())
    True
    >>> try:
    ...     dcmg.cpl_existence(dcmg.load_case("paper4"))
    ... except dcmg.InputError as e:
    ...     print("tucci_consensus" in str(e))          # derived for that controller only
    True
    """
    why = _problem(case)
    if why:
        raise InputError(f"{case.source}: {why}")
    net = case.network
    m = condition_matrices(net, case.controller.V_ref)
    Delta = float(np.max(np.abs(m["Pcri"] @ m["P"])))
    Delta_abs = float(np.max(np.abs(m["Pcri"]) @ m["P"]))
    r = CplExistence(case=case, V_star=m["V_star"], Pcri=m["Pcri"], P=m["P"], Delta=Delta,
                     Delta_abs=Delta_abs, residual=m["residual"])
    if loadability:
        from ..errors import NonUniqueEquilibrium, SolverError
        from .equilibrium import equilibrium

        try:
            eq = equilibrium(case)
        except (SolverError, NonUniqueEquilibrium) as e:
            r.equilibrium_error = str(e)
        else:
            r.V = eq.block("V_N").copy()
            r.loadability = eq.loadability
            r.loadability_end = eq.loadability_end
    return r


@dataclass(eq=False)
class CplExistence:
    """Result of :func:`dcmg.cpl_existence`: ``V_star`` [V] (the steady state without the
    constant-power part), ``Pcri`` [1/W], ``Delta`` (the source's form) and ``Delta_abs`` (with the
    magnitudes of ``Pcri``'s entries), and, with ``loadability``, dcmg's equilibrium bus voltages
    ``V`` [V] and its loadability limit (the factor on every constant power where the branch
    ends; inf when it does not end).

    Examples
    --------
    >>> import dcmg
    >>> ex = dcmg.cpl_existence(dcmg.load_case("nahata-cpl"), loadability=False)
    >>> ex.factor_bound() == 1.0 / ex.Delta             # the condition holds up to this factor
    True
    >>> d_minus, d_plus = ex.deltas()                   # the roots of 4 d (1 - d) = Delta
    >>> bool(abs(4 * d_minus * (1 - d_minus) - ex.Delta) < 1e-12 and abs(d_minus + d_plus - 1) < 1e-12)
    True
    >>> ex.V is None, ex.within_bounds() is None        # dcmg's equilibrium not computed
    (True, True)
    >>> ex.to_frame().index.tolist()
    ['B1', 'B2', 'B3', 'B4', 'B5', 'B6']
    >>> sorted(p.name for p in ex.save("out/existence"))
    ['existence.csv', 'existence.json', 'manifest.json']
    """

    case: Case
    V_star: np.ndarray
    Pcri: np.ndarray
    P: np.ndarray
    Delta: float
    Delta_abs: float
    residual: float
    V: np.ndarray | None = None
    loadability: float | None = None
    loadability_end: str | None = None
    #: why dcmg found no equilibrium (with ``loadability``), else empty
    equilibrium_error: str = ""

    def deltas(self, magnitudes: bool = False) -> tuple[float, float] | None:
        """``(d-, d+)`` of ``Delta`` (``Delta_abs`` with ``magnitudes``); None when >= 1."""
        return bound(self.Delta_abs if magnitudes else self.Delta)

    def factor_bound(self, magnitudes: bool = False) -> float:
        """``1 / Delta`` (``1 / Delta_abs``): the factor on every constant power up to which the
        condition holds."""
        D = self.Delta_abs if magnitudes else self.Delta
        return float("inf") if D == 0 else 1.0 / D

    def interval(self, magnitudes: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """The bus voltages' interval ``[(1 - d-) V*, (1 + d-) V*]`` [V] (None: no bound)."""
        d = self.deltas(magnitudes)
        return None if d is None else ((1 - d[0]) * self.V_star, (1 + d[0]) * self.V_star)

    def within_bounds(self, magnitudes: bool = False) -> bool | None:
        """Whether dcmg's equilibrium lies in :meth:`interval` (to 1e-9 V_n; None: not known)."""
        iv = self.interval(magnitudes)
        if self.V is None or iv is None:
            return None
        tol = 1e-9 * self.case.network.V_n
        return bool(np.all(self.V >= iv[0] - tol) and np.all(self.V <= iv[1] + tol))

    def contraction(self) -> float | None:
        """``q = Delta_abs / (4 (1 - d_abs)^2) = d_abs / (1 - d_abs)``, the Lipschitz bound of the
        fixed-point map on Delta_abs's ball: below 1 whenever Delta_abs < 1, so the equilibrium
        there is unique; None when Delta_abs >= 1."""
        d = self.deltas(True)
        return None if d is None else self.Delta_abs / (4.0 * (1.0 - d[0]) ** 2)

    def below_fold(self, magnitudes: bool = False) -> bool | None:
        """Whether the factor bound is at most dcmg's loadability limit, to
        :data:`LOADABILITY_RTOL`; None when that is not decided: no limit known, or one that is
        not a fold (a solver stall is only a lower bound, a load's threshold another load model),
        or a limit beyond the search's :data:`LOADABILITY_MAX` with the bound beyond it too."""
        if self.loadability is None:
            return None
        fb = self.factor_bound(magnitudes)
        if not np.isfinite(self.loadability):
            return True if fb <= LOADABILITY_MAX else None
        if fb <= self.loadability * (1 + LOADABILITY_RTOL):
            return True
        return False if str(self.loadability_end).startswith("fold") else None

    def to_frame(self):
        """One row per bus: V*, both intervals, dcmg's V, the constant power."""
        import pandas as pd

        cols = {"V_star": self.V_star}
        for tag, mag in (("", False), ("_abs", True)):
            iv = self.interval(mag)
            cols["V_lower" + tag] = np.nan if iv is None else iv[0]
            cols["V_upper" + tag] = np.nan if iv is None else iv[1]
        cols.update({"V": np.nan if self.V is None else self.V, "P": self.P})
        return pd.DataFrame(cols, index=pd.Index(self.case.network.buses, name="bus"))

    def to_dict(self) -> dict:
        out = {"case": self.case.name, "V_star_residual": self.residual,
               "loadability": self.loadability, "loadability_end": self.loadability_end,
               "equilibrium_error": self.equilibrium_error, "contraction": self.contraction()}
        for tag, mag in (("", False), ("_abs", True)):
            d = self.deltas(mag)
            out.update({"Delta" + tag: self.Delta_abs if mag else self.Delta,
                        "holds" + tag: d is not None,
                        "delta_minus" + tag: None if d is None else d[0],
                        "delta_plus" + tag: None if d is None else d[1],
                        "factor_bound" + tag: self.factor_bound(mag),
                        "within_bounds" + tag: self.within_bounds(mag),
                        "below_fold" + tag: self.below_fold(mag)})
        out.update({"V_star": self.V_star.tolist(),
                    "V": None if self.V is None else self.V.tolist()})
        return out

    def save(self, out: str | Path) -> list[Path]:
        """Write ``existence.json`` and ``existence.csv`` to ``out`` (atomically)."""
        def write(d: Path) -> list[Path]:
            return [write_text(d / "existence.json", to_json(self.to_dict())),
                    write_frame(self.to_frame(), d / "existence.csv")]

        return save(out, write)


class ExistenceOptions(Options):
    loadability: bool = True


#: the scalar metrics of the condition in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "Delta": ("float", "the source's Delta = ||Pcri P||_inf (signed entries)"),
    "Delta_abs": ("float", "Delta_abs = || |Pcri| P ||_inf (< 1 proves an equilibrium)"),
    "factor_bound": ("float", "1 / Delta: the factor on every constant power up to which the "
                              "source's condition holds"),
    "factor_bound_abs": ("float", "1 / Delta_abs"),
    "loadability": ("float", "dcmg's loadability limit (factor on every constant power where the "
                             "equilibrium branch ends; NaN without loadability)"),
    "within_bounds": ("bool", "dcmg's equilibrium lies within the source's interval (missing "
                              "when not known)"),
    "within_bounds_abs": ("bool", "dcmg's equilibrium lies within Delta_abs's interval"),
}


def study_point(case: Case, o: ExistenceOptions) -> dict:
    """One study point: :data:`METRICS`."""
    r = cpl_existence(case, loadability=o.loadability)
    return {"Delta": r.Delta, "Delta_abs": r.Delta_abs, "factor_bound": r.factor_bound(),
            "factor_bound_abs": r.factor_bound(True), "loadability": number(r.loadability),
            "within_bounds": r.within_bounds(), "within_bounds_abs": r.within_bounds(True)}


def _check(o: ExistenceOptions, case: Case) -> None:
    why = _problem(case)
    if why:
        raise InputError(f"{case.source}: {why}")


STUDY = StudyAnalysis("cpl-existence", 9, cpl_existence, "dcmg.cpl_existence", ExistenceOptions,
                      METRICS, study_point, check=_check)
