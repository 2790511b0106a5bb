"""The linear solver of a window (:func:`plan`): dense LU, the compiled sparse LU, or the sparse LU
without the couplings that fill it in, refined to the exact solve."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import sparselu as SLU
from .options import Options
from .rosenbrock import KAPPA
from .system import System
from .tableaus import METHODS, RODAS4, Tableau

#: the largest full LU (multiply-adds) kept as the refinement's fallback; its operation lists
#: take 16 bytes per multiply-add (10,000 buses: 38 million, 600 MB). Above it a step where
#: refinement does not converge is retried with half the size.
FULL_OPS_MAX = 4_000_000


class Plan(NamedTuple):
    """How a window is integrated: the method's tableau and the linear solver: ``kind`` 0 dense
    LU, 1 sparse LU on ``sym``, 2 the sparse LU on ``sym`` of ``W`` without the system's
    couplings (:attr:`System.couplings`) as a preconditioner, refined iteratively to the exact
    solve (the full LU on ``full`` where refinement does not converge)."""

    tableau: Tableau
    kind: int
    sym: SLU.Symbolic | None
    full: SLU.Symbolic | None = None
    #: kind 2: rows, columns and data positions of the Jacobian entries left out of ``sym``
    left_out: tuple | None = None

    @property
    def description(self) -> str:
        s = {"rodas3": "Rodas3 (L-stable Rosenbrock)", "rodas4": "Rodas4 (L-stable Rosenbrock)",
             "ros34pw2": "ROS34PW2 (L-stable Rosenbrock-W)"}[self.tableau.name]
        return s + (", dense LU", ", sparse LU", ", sparse LU with refinement")[self.kind]

    def args(self, kappa: float = None) -> tuple:
        """The compiled loop's linear-solver arguments."""
        kappa = KAPPA if kappa is None else kappa
        if self.kind == 0:
            one = np.zeros(1, np.int64)
            none = (_Z, _Z, _Z, one) + (_Z,) * 7 + (one,) + (_Z,) * 4
            return (0, none, none, False, kappa, (_Z, _Z, _Z))
        s = self.sym
        f = self.full if self.full is not None else s
        return (self.kind, s.arrays(), f.arrays(), self.full is not None, kappa,
                self.left_out if self.kind == 2 else (_Z, _Z, _Z))


_SYMBOLIC: dict = {}


def symbolic(system: System, keep: np.ndarray | None, ops: bool = True) -> SLU.Symbolic:
    """The sparse LU's symbolic analysis for ``system``'s Jacobian pattern (cached by pattern);
    ``ops=False``: without the operation lists, for a cost estimate."""
    ind, ptr = system.jac_indices, system.jac_indptr
    key = (system.n, hash(ind.tobytes()), hash(ptr.tobytes()),
           None if keep is None else hash(keep.tobytes()))
    if key not in _SYMBOLIC or (ops and not _SYMBOLIC[key].has_ops):
        if len(_SYMBOLIC) >= 32:
            _SYMBOLIC.pop(next(iter(_SYMBOLIC)))
        _SYMBOLIC[key] = SLU.analyse(ind, ptr, system.n, keep, ops=ops)
    return _SYMBOLIC[key]


def _cost(sym: SLU.Symbolic) -> float:
    """A step's linear-algebra work on ``sym``: one factorization and four pairs of solves."""
    return SLU.flops(sym) + 9.0 * sym.nnz


def plan(system: System, opts: Options) -> Plan:
    """The tableau and linear solver for ``system`` under ``opts``: dense up to
    ``opts.dense_max`` states, else the sparse LU, refined from the LU without the system's
    couplings where their fill-in would make a step's linear algebra (:func:`_cost`) more than
    four times dearer (with the refinement's typical two to three iterations per solve)."""
    method = opts.method
    if method not in METHODS and method != "auto":
        raise ValueError(f"method = {method!r}: the Rosenbrock methods are "
                         f"{', '.join(('auto',) + tuple(METHODS))}")
    if opts.solver not in ("auto", "dense", "sparse", "refined"):
        raise ValueError(f"solver = {opts.solver!r}: one of auto, dense, sparse, refined")
    tab = RODAS4 if method == "auto" else METHODS[method]
    n = system.n
    if opts.solver == "dense" or (opts.solver == "auto" and n <= opts.dense_max):
        return Plan(tab, 0, None)
    full = symbolic(system, None, ops=False)
    cross = system.couplings() if opts.solver != "sparse" else np.zeros(0, bool)
    if cross.any():
        split = symbolic(system, ~cross)
        if opts.solver == "refined" or _cost(full) > 4.0 * _cost(split):
            e = np.flatnonzero(cross)
            col = np.repeat(np.arange(n), np.diff(system.jac_indptr))
            fb = symbolic(system, None) if SLU.flops(full) <= FULL_OPS_MAX else None
            return Plan(tab, 2, split, fb, (system.jac_indices[e].astype(np.int64),
                                            col[e].astype(np.int64), e.astype(np.int64)))
    return Plan(tab, 1, symbolic(system, None))


_Z = np.zeros(0, np.int64)
