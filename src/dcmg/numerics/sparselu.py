"""Compiled sparse LU on a fixed pattern: the integrator's linear solver for large grids.

Why written here and not taken from a library: every step of the Rosenbrock method factors
``W = I / (gamma h) - J``, whose pattern is fixed for a whole event window. SuperLU (scipy) and
UMFPACK or KLU bindings are called from Python, so each step pays Python's overhead (about 0.1 ms
per call on this machine, more than the factorization of a near-tree matrix of a few thousand
states costs), and none of them can be called from numba-compiled code without ctypes pointers,
which would disable numba's on-disk cache. With the factorization compiled, the whole step loop
is compiled (:mod:`dcmg.numerics.rosenbrock`) and no Python runs per step.

Two phases:

- **symbolic**, once per pattern (:func:`analyse`): a fill-reducing ordering (SuperLU's multiple
  minimum degree on ``A + A^T``, through scipy), the elimination tree of the symmetrized pattern
  and its filled pattern (the row subtrees of Davis, *Direct Methods for Sparse Linear Systems*,
  SIAM 2006, ch. 4), stored row by row: the ``L`` part, the diagonal, the ``U`` part;
- **numeric**, every step (:func:`factor`, :func:`solve`): row-by-row elimination (the IKJ form
  of Gaussian elimination) on the filled pattern with diagonal pivots (static pivoting, as KLU's
  refactorization), as flat loops over precomputed operation lists. A pivot smaller than ``tol``
  times ``max(d, |W_ii|)`` is reported instead of used; the integrator then retries with half
  the step, which moves ``W`` towards the diagonally dominant ``I / (gamma h)`` (where diagonal
  pivots are exact).

Why diagonal pivots are safe here: scaled by the inductances and capacitances ``M``, the network
block of ``M W`` is ``M / (gamma h) + R`` plus a skew-symmetric part: its symmetric part is
positive definite, so every leading principal minor, hence every pivot in any symmetric ordering,
is nonzero. The controller blocks are small and DG-local, dominated by ``1 / (gamma h)`` at the
steps their accuracy allows; the pivot test covers what this argument does not.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: a pivot below this fraction of its row's largest entry is refused
PIVOT_TOL = 1e-12


class Symbolic(NamedTuple):
    """The filled pattern of a permuted matrix (CSR, rows sorted; see the module docstring).

    ``perm[k]``: the original index of row/column ``k``; ``ptr``, ``ind``: the filled pattern;
    ``dpos[k]``: the position of the diagonal of row ``k`` (``L`` before it, ``U`` after it);
    ``jmap[e]``: the position of entry ``e`` of the original CSC matrix; ``diag[i]``: the position
    of the original diagonal entry ``(i, i)``."""

    perm: np.ndarray
    ptr: np.ndarray
    ind: np.ndarray
    dpos: np.ndarray
    jmap: np.ndarray
    diag: np.ndarray
    #: the solves' flat entry lists (:func:`pack`, :func:`solve`): positions, rows and columns of
    #: ``L``'s entries in row order and of ``U``'s off-diagonal entries in descending row order
    lpos: np.ndarray
    lrow: np.ndarray
    lcol: np.ndarray
    upos: np.ndarray
    urow: np.ndarray
    ucol: np.ndarray
    #: the factorization's flat operation lists (:func:`factor`): for ``L`` entry ``q`` the
    #: updates ``val[opt[o]] -= l_q val[opu[o]]``, ``o`` in ``optr[q]:optr[q + 1]``; ``last[q]``
    #: marks the last ``L`` entry of its row; ``nol``: the rows without ``L`` entries
    optr: np.ndarray
    opt: np.ndarray
    opu: np.ndarray
    last: np.ndarray
    nol: np.ndarray

    @property
    def nnz(self) -> int:
        return int(self.ind.size)

    @property
    def has_ops(self) -> bool:
        """Whether the operation lists were built (``analyse(..., ops=True)``)."""
        return self.optr.size == self.lpos.size + 1

    def arrays(self) -> tuple:
        """The arrays the compiled integrator takes, in its order."""
        return (self.perm, self.jmap, self.diag, self.ptr, self.dpos, self.lpos, self.lrow,
                self.lcol, self.upos, self.urow, self.ucol, self.optr, self.opt, self.opu,
                self.last, self.nol)


@nb.njit(cache=True, nogil=True)
def _etree(ptr, ind, n):
    """Elimination tree of a structurally symmetric pattern (CSC, both triangles)."""
    parent = -np.ones(n, np.int64)
    anc = -np.ones(n, np.int64)
    for k in range(n):
        for p in range(ptr[k], ptr[k + 1]):
            i = ind[p]
            while i != -1 and i < k:
                nxt = anc[i]
                anc[i] = k
                if nxt == -1:
                    parent[i] = k
                i = nxt
    return parent


@nb.njit(cache=True, nogil=True)
def _fill(ptr, ind, n, parent):
    """Filled pattern (rows sorted, ``L``, diagonal, ``U``) of a symmetric pattern with elimination
    tree ``parent``: row ``k`` of ``L`` is the union of the tree paths from the entries of row
    ``k`` up to ``k``; the ``U`` part of row ``i`` is the transpose of ``L``'s column ``i``."""
    mark = -np.ones(n, np.int64)
    lcnt = np.zeros(n, np.int64)
    for k in range(n):
        mark[k] = k
        for p in range(ptr[k], ptr[k + 1]):
            i = ind[p]
            while i < k and mark[i] != k:
                lcnt[k] += 1
                mark[i] = k
                i = parent[i]
    lptr = np.zeros(n + 1, np.int64)
    for k in range(n):
        lptr[k + 1] = lptr[k] + lcnt[k]
    lind = np.empty(lptr[n], np.int64)
    mark[:] = -1
    for k in range(n):
        mark[k] = k
        q = lptr[k]
        for p in range(ptr[k], ptr[k + 1]):
            i = ind[p]
            while i < k and mark[i] != k:
                lind[q] = i
                q += 1
                mark[i] = k
                i = parent[i]
        lind[lptr[k]:lptr[k + 1]] = np.sort(lind[lptr[k]:lptr[k + 1]])
    ucnt = np.zeros(n, np.int64)
    for q in range(lptr[n]):
        ucnt[lind[q]] += 1
    rptr = np.zeros(n + 1, np.int64)
    for k in range(n):
        rptr[k + 1] = rptr[k] + lcnt[k] + 1 + ucnt[k]
    rind = np.empty(rptr[n], np.int64)
    dpos = np.empty(n, np.int64)
    fillu = np.empty(n, np.int64)
    for k in range(n):
        q = rptr[k]
        for p in range(lptr[k], lptr[k + 1]):
            rind[q] = lind[p]
            q += 1
        dpos[k] = q
        rind[q] = k
        fillu[k] = q + 1
    for j in range(n):                  # j ascending: each U row comes out sorted
        for p in range(lptr[j], lptr[j + 1]):
            i = lind[p]
            rind[fillu[i]] = j
            fillu[i] += 1
    return rptr, rind, dpos


@nb.njit(cache=True, nogil=True)
def _ops(ptr, ind, dpos, n):
    """The flat update lists of the elimination on the filled pattern (see :class:`Symbolic`)."""
    nl = 0
    cnt = 0
    for i in range(n):
        for q in range(ptr[i], dpos[i]):
            k = ind[q]
            nl += 1
            cnt += ptr[k + 1] - dpos[k] - 1
    optr = np.zeros(nl + 1, np.int64)
    opt = np.empty(cnt, np.int64)
    opu = np.empty(cnt, np.int64)
    last = np.zeros(nl, np.int64)
    where = -np.ones(n, np.int64)
    ql = 0
    o = 0
    for i in range(n):
        for q in range(ptr[i], ptr[i + 1]):
            where[ind[q]] = q
        for q in range(ptr[i], dpos[i]):
            k = ind[q]
            for r in range(dpos[k] + 1, ptr[k + 1]):
                opt[o] = where[ind[r]]
                opu[o] = r
                o += 1
            ql += 1
            optr[ql] = o
        if dpos[i] > ptr[i]:
            last[ql - 1] = 1
        for q in range(ptr[i], ptr[i + 1]):
            where[ind[q]] = -1
    return optr, opt, opu, last


def ordering(pattern: sp.spmatrix) -> np.ndarray:
    """A fill-reducing symmetric ordering of ``pattern`` (SuperLU's multiple minimum degree on
    ``A + A^T``): ``perm[k]`` is the original index placed at ``k``."""
    n = pattern.shape[0]
    S = (abs(pattern) + abs(pattern.T)).tocsc()
    S.data[:] = 1.0
    S = (S + sp.diags(np.full(n, 2.0 * n + 1.0))).tocsc()      # diagonally dominant: no pivoting
    lu = spla.splu(S, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    return np.argsort(lu.perm_c).astype(np.int64)     # perm_c[i]: the new place of i


def analyse(indices: np.ndarray, indptr: np.ndarray, n: int, keep: np.ndarray | None = None,
            perm: np.ndarray | None = None, ops: bool = True) -> Symbolic:
    """Symbolic factorization of ``W = d I - J`` for the CSC pattern ``(indices, indptr)`` of
    ``J`` (entries in ``J``'s data order; the whole diagonal is added). ``keep``: a mask of the
    entries that enter ``W`` (default all; the others get ``jmap = -1``); ``perm`` default
    :func:`ordering`; ``ops=False`` skips the factorization's operation lists (one entry per
    multiply-add: a cost estimate needs only the pattern, :func:`flops`)."""
    indices = np.asarray(indices, np.int64)
    indptr = np.asarray(indptr, np.int64)
    keep = np.ones(indices.size, bool) if keep is None else np.asarray(keep, bool)
    col = np.repeat(np.arange(n), np.diff(indptr))
    pat = sp.csc_matrix((np.ones(int(keep.sum())), (indices[keep], col[keep])), shape=(n, n))
    pat = (pat + sp.identity(n, format="csc")).tocsc()
    perm = ordering(pat) if perm is None else np.asarray(perm, np.int64)
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    S = (pat + pat.T).tocsc()[perm][:, perm].tocsc()
    S.sort_indices()
    ptr, ind = S.indptr.astype(np.int64), S.indices.astype(np.int64)
    rptr, rind, dpos = _fill(ptr, ind, n, _etree(ptr, ind, n))
    rows = np.repeat(np.arange(n), np.diff(rptr))
    key = rows * n + rind                                  # sorted: rows, then columns
    jmap = np.where(keep, np.searchsorted(key, inv[indices] * n + inv[col]), -1)
    q = np.arange(rind.size)
    lpos = np.flatnonzero(q < dpos[rows])
    upos = np.flatnonzero(q > dpos[rows])
    upos = upos[np.lexsort((upos, -rows[upos]))]
    i64 = np.int64
    if ops:
        optr, opt, opu, last = _ops(rptr, rind, dpos, n)
    else:
        optr, opt, opu, last = (np.zeros(0, i64),) * 4
    nol = np.flatnonzero(dpos == rptr[:-1]).astype(i64)
    return Symbolic(perm, rptr, rind, dpos, jmap.astype(i64), dpos[inv].astype(i64),
                    lpos.astype(i64), rows[lpos].astype(i64), rind[lpos].astype(i64),
                    upos.astype(i64), rows[upos].astype(i64), rind[upos].astype(i64),
                    optr, opt, opu, last, nol)


def flops(sym: Symbolic) -> int:
    """Multiply-adds of one numeric factorization (:func:`factor`) on ``sym``'s pattern."""
    u = np.diff(sym.ptr) - (sym.dpos - sym.ptr[:-1]) - 1
    return int(np.sum(u * u))


@nb.njit(cache=True, nogil=True)
def assemble(val, jdata, jmap, diag, d):
    """Values of ``W = d I - J`` on the filled pattern (``val`` overwritten); entries of ``J`` with
    ``jmap[e] < 0`` are left out (:class:`dcmg.numerics.plan.Plan`)."""
    val[:] = 0.0
    for e in range(jdata.size):
        if jmap[e] >= 0:
            val[jmap[e]] -= jdata[e]
    for i in range(diag.size):
        val[diag[i]] += d


@nb.njit(cache=True, nogil=True)
def factor(val, dpos, lpos, lrow, lcol, optr, opt, opu, last, nol, tol, d, rdiag, orig):
    """In-place LU of the values ``val`` (unit ``L`` below the diagonal, ``U`` from it) with
    diagonal pivots, their reciprocals into ``rdiag``: row by row (the IKJ form), as one flat loop
    over ``L``'s entries and their precomputed updates (:class:`Symbolic`). Returns -1, or the
    first row found whose pivot is below ``tol`` times ``max(d, |W_ii|)`` (``W_ii`` before the
    elimination; ``orig`` is a work vector), with ``val`` then spoilt."""
    n = dpos.size
    for i in range(n):
        orig[i] = abs(val[dpos[i]])
    for j in range(nol.size):          # rows without L entries: their pivots are final
        i = nol[j]
        piv = val[dpos[i]]
        if not abs(piv) > tol * max(d, orig[i]):
            return i
        rdiag[i] = 1.0 / piv
    for q in range(lpos.size):
        p = lpos[q]
        lk = val[p] * rdiag[lcol[q]]
        val[p] = lk
        if lk != 0.0:
            for o in range(optr[q], optr[q + 1]):
                val[opt[o]] -= lk * val[opu[o]]
        if last[q]:
            i = lrow[q]
            piv = val[dpos[i]]
            if not abs(piv) > tol * max(d, orig[i]):
                return i
            rdiag[i] = 1.0 / piv
    return -1


@nb.njit(cache=True, nogil=True)
def pack(val, rdiag, lpos, upos, urow, lv, uv):
    """The factors of :func:`factor` as the solves' flat lists: ``lv`` the entries of ``L``, ``uv``
    those of ``U`` scaled by their row's reciprocal pivot (filled in place)."""
    for q in range(lpos.size):
        lv[q] = val[lpos[q]]
    for q in range(upos.size):
        uv[q] = val[upos[q]] * rdiag[urow[q]]


@nb.njit(cache=True, nogil=True)
def solve(lv, lrow, lcol, uv, urow, ucol, rdiag, perm, b):
    """Solve ``W x = b`` from :func:`factor` and :func:`pack`: forward and back substitution as
    one flat loop over the entries each (rows in order, so every value read is final; no inner
    loops of varying length, whose mispredicted branches cost more than the arithmetic)."""
    n = b.size
    z = np.empty(n)
    for i in range(n):
        z[i] = b[perm[i]]
    for q in range(lv.size):
        z[lrow[q]] -= lv[q] * z[lcol[q]]
    for i in range(n):
        z[i] *= rdiag[i]
    for q in range(uv.size):
        z[urow[q]] -= uv[q] * z[ucol[q]]
    x = np.empty(n)
    for i in range(n):
        x[perm[i]] = z[i]
    return x


def solve_with(sym: Symbolic, val: np.ndarray, rdiag: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``W x = b`` from the factored values ``val`` of :func:`factor` (packs them first)."""
    lv, uv = np.empty(sym.lpos.size), np.empty(sym.upos.size)
    pack(val, rdiag, sym.lpos, sym.upos, sym.urow, lv, uv)
    return solve(lv, sym.lrow, sym.lcol, uv, sym.urow, sym.ucol, rdiag, sym.perm,
                 np.asarray(b, float))


def factor_with(sym: Symbolic, val: np.ndarray, d: float, tol: float = PIVOT_TOL):
    """:func:`factor` on ``sym``'s lists: ``(failed row or -1, reciprocal pivots)``."""
    n = sym.dpos.size
    rd, orig = np.empty(n), np.empty(n)
    r = factor(val, sym.dpos, sym.lpos, sym.lrow, sym.lcol, sym.optr, sym.opt, sym.opu,
               sym.last, sym.nol, tol, d, rd, orig)
    return int(r), rd
