"""Compiled kernels: the right-hand side and the Jacobian values of :class:`dcmg.model.Model`.

The kernels compose the components' terms; each component writes its own (one module each):

- the constant part (network and every linear controller term) is a sparse matrix product, with
  ``A``'s entries in CSR order ``(Arow, Aind, Adat)`` and ``c`` (one flat loop over the entries:
  no inner loops of varying length, whose mispredicted branches cost more than the arithmetic;
  the sums are the same); its Jacobian is the constant ``J0`` on the fixed pattern;
- the loads' constant-power parts: ``Qf`` and the rows in ``Qi[0]`` (:func:`dcmg.components.loads.terms`;
  ``Qi[1]`` their Jacobian positions, set by the model),
  :func:`dcmg.components.loads.add_current`, :func:`dcmg.components.loads.add_conductance`);
- the nested family of controllers: ``P``, ``S``, ``off`` and the Jacobian positions ``nlpos``
  (:func:`dcmg.controllers.nested.kernel_parameters`, :func:`~dcmg.controllers.nested.add_terms`,
  :func:`~dcmg.controllers.nested.add_jacobian`);
- the averaged converters: ``Ci, Cf, Dptr, Di, Dc`` (:class:`dcmg.components.converter.Terms`,
  :func:`dcmg.components.converter.add_terms`, :func:`dcmg.components.converter.add_jacobian`), which take the
  nested set-points' nonlinear part.

The components' functions are compiled into these kernels (``register_jitable``, inlined); numba
caches the kernels, and :mod:`dcmg.numba_cache` keys the cache on the components' sources.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..components import converter, loads
from ..controllers import nested

_jit = nb.njit(cache=True, nogil=True)


@_jit
def rhs(y, args):
    """``A y + c + N(y)``."""
    Arow, Aind, Adat, c, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc = args
    f = c.copy()
    for k in range(Adat.size):
        f[Arow[k]] += Adat[k] * y[Aind[k]]
    loads.add_current(f, y, Qi, Qf)
    ncv = Ci.shape[1]
    unl = np.zeros(off[3] if ncv else 0)      # the nested set-points, for the converters' loops
    nested.add_terms(f, y, P, S, off, unl)
    converter.add_terms(f, y, unl, Ci, Cf, Dptr, Di, Dc)
    return f


@_jit
def jac_data(y, args):
    """Values of the Jacobian on its fixed CSC pattern (``J0`` holds the constant part)."""
    J0, nlpos, P, S, off, Qi, Qf, Ci, Cf, Dptr, Di, Dc = args
    data = J0.copy()
    loads.add_conductance(data, y, Qi, Qf)
    ncv = Ci.shape[1]
    nd = off[3] if ncv else 0
    unl = np.zeros(nd)
    dNu = np.zeros((3, nd))                   # d(set-point) / d(v, lambda, I_G)
    nested.add_jacobian(data, y, nlpos, P, S, off, unl, dNu)
    converter.add_jacobian(data, y, unl, dNu, Ci, Cf, Dptr, Di, Dc)
    return data


@_jit
def csc_to_dense(data, ind, ptr, n):
    """Dense copy of a CSC matrix."""
    M = np.zeros((n, n))
    for j in range(n):
        for k in range(ptr[j], ptr[j + 1]):
            M[ind[k], j] += data[k]
    return M
