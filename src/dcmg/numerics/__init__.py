"""Numerical methods that know no model: the Rosenbrock step loop and its tableaus, dense and
sparse LU, the history of delayed terms, the linear-solver plan, one integration window, and the
roots of delay equations. (numba's cache directory is set before anything here is compiled.)"""

from .. import numba_cache  # noqa: F401  (first: the cache directory of the compiled code)
