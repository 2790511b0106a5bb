"""A compiled dense LU with partial pivoting, for the small systems (a numba loop beats a LAPACK
call through Python at these sizes)."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def lu_factor(M):
    """In-place LU factorization with partial pivoting (Doolittle); returns ``(LU, piv)``.

    numba exposes no LU factorization (only ``solve``/``inv``), and LAPACK through ctypes pointers
    would disable numba's compile cache; this is the textbook algorithm (Golub & Van Loan 3.4.1).
    """
    n = M.shape[0]
    piv = np.arange(n)
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > big:
                big = abs(M[i, k])
                p = i
        if p != k:
            for j in range(n):
                tmp = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = tmp
            tmp2 = piv[k]
            piv[k] = piv[p]
            piv[p] = tmp2
        d = M[k, k]
        if d == 0.0:
            continue
        for i in range(k + 1, n):
            l = M[i, k] / d
            if l != 0.0:
                M[i, k] = l
                for j in range(k + 1, n):
                    M[i, j] -= l * M[k, j]
    return M, piv


@nb.njit(cache=True, nogil=True)
def lu_solve(LU, piv, b):
    """Solve ``M x = b`` from :func:`lu_factor` (``piv`` is the row permutation)."""
    n = b.size
    x = np.empty(n)
    for i in range(n):
        s = b[piv[i]]
        for j in range(i):
            s -= LU[i, j] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * x[j]
        x[i] = s / LU[i, i]
    return x
