"""Interval arithmetic on numpy arrays, rounded outward.

An :class:`Interval` holds two float arrays ``lo <= hi`` (any shape, broadcasting as numpy does)
and encloses every real number between them. Each operation returns an interval that contains the
exact result for every choice of points in its operands:

- ``+ - * /`` and the square root are correctly rounded in IEEE 754 (the computed result is the
  exact one rounded to the nearest float), so moving each computed bound one float outward
  (``np.nextafter``) encloses the exact bound;
- a sum of ``k`` terms (in a matrix product) is rounded with the a-priori bound
  ``|fl(sum x) - sum x| <= gamma_{k-1} sum |x|``, which holds for any order of summation
  (numpy's pairwise sums and BLAS alike), applied as ``2 k u fl(sum |x|)`` rounded up;
- ``tanh`` and ``cosh`` are not correctly rounded by the C library, but are accurate to a few
  units in the last place; their bounds are moved outward by :data:`ELEMENTARY_REL` (relative,
  about 1100 units in the last place) and :data:`TINY` (absolute). The test suite compares them
  with python-flint's arb ball arithmetic (rigorous) on points where a naive rounding fails.

Why not a library: python-flint's arb (rigorous ball arithmetic, C) is the reference of the tests
and, measured on the proof's core kernel (``benchmarks/bench_proof_intervals.py``), about as fast
per box (1.2x slower) with a slightly tighter solve; but it works on scalars and small matrices,
while the proof mode's chart (bracketing v(p), the elementary functions, the exclusion tests and
the branch and bound's bookkeeping) runs on thousands of boxes as numpy arrays, the same code path
as the rest of dcmg. NaN bounds (``0 * inf``, an overflow) are widened to the whole line, so they
never make an enclosure too small.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ELEMENTARY_REL", "TINY", "Interval", "down", "up"]

#: relative outward widening of the bounds of tanh and cosh (2^-42, about 1100 ulp)
ELEMENTARY_REL = 2.0 ** -42
#: absolute outward widening of the same bounds
TINY = 2.0 ** -1020
#: unit roundoff of float64
U = 2.0 ** -53


def down(x):
    """The next float below ``x`` (a lower bound of the exact value ``x`` was rounded from)."""
    return np.nextafter(x, -np.inf)


def up(x):
    """The next float above ``x``."""
    return np.nextafter(x, np.inf)


def _clean(lo, hi):
    lo = np.where(np.isnan(lo), -np.inf, lo)
    hi = np.where(np.isnan(hi), np.inf, hi)
    return lo, hi


class Interval:
    """Arrays of closed intervals ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : array_like
        Bounds (``hi`` defaults to ``lo``: a point, exact only if ``lo`` is exactly representable).
    """

    __slots__ = ("lo", "hi")
    __array_priority__ = 100.0   # numpy defers ``array op Interval`` to the Interval

    def __init__(self, lo, hi=None):
        self.lo = np.asarray(lo, float)
        self.hi = self.lo if hi is None else np.asarray(hi, float)

    # --- construction and views ------------------------------------------------------------------
    @classmethod
    def around(cls, mid, rad) -> Interval:
        """``[mid - rad, mid + rad]``, rounded outward."""
        mid, rad = np.asarray(mid, float), np.asarray(rad, float)
        with np.errstate(over="ignore", invalid="ignore"):
            return cls(*_clean(down(mid - rad), up(mid + rad)))

    @classmethod
    def hull_of(cls, a, b) -> Interval:
        """The smallest interval containing the points ``a`` and ``b``."""
        return cls(np.minimum(a, b), np.maximum(a, b))

    @property
    def shape(self):
        return np.broadcast_shapes(self.lo.shape, self.hi.shape)

    def __getitem__(self, k) -> Interval:
        lo, hi = np.broadcast_arrays(self.lo, self.hi)
        return Interval(lo[k], hi[k])

    def __setitem__(self, k, v) -> None:
        v = as_interval(v)
        self.lo = np.array(np.broadcast_to(self.lo, self.shape))
        self.hi = np.array(np.broadcast_to(self.hi, self.shape))
        self.lo[k] = v.lo
        self.hi[k] = v.hi

    def __repr__(self) -> str:
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"

    def copy(self) -> Interval:
        return Interval(np.array(self.lo), np.array(self.hi))

    @property
    def mid(self) -> np.ndarray:
        """A float inside the interval (the midpoint, rounded)."""
        with np.errstate(invalid="ignore"):
            m = 0.5 * self.lo + 0.5 * self.hi
        both = np.isfinite(self.lo) & np.isfinite(self.hi)
        return np.where(both, np.clip(m, self.lo, self.hi),
                        np.where(np.isfinite(self.lo), self.lo,
                                 np.where(np.isfinite(self.hi), self.hi, 0.0)))

    @property
    def rad(self) -> np.ndarray:
        """A radius r with ``[mid - r, mid + r]`` containing the interval."""
        m = self.mid
        return up(np.maximum(up(self.hi - m), up(m - self.lo)))

    @property
    def width(self) -> np.ndarray:
        return up(self.hi - self.lo)

    def mag(self) -> np.ndarray:
        """``max |x|`` over the interval."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def mig(self) -> np.ndarray:
        """``min |x|`` over the interval."""
        return np.where((self.lo <= 0) & (self.hi >= 0), 0.0,
                        np.minimum(np.abs(self.lo), np.abs(self.hi)))

    def abs(self) -> Interval:
        return Interval(self.mig(), self.mag())

    def contains(self, x) -> np.ndarray:
        return (self.lo <= x) & (x <= self.hi)

    def interior_of(self, other: Interval) -> np.ndarray:
        """Elementwise: this interval lies in the interior of ``other``."""
        return (self.lo > other.lo) & (self.hi < other.hi)

    def intersect(self, other) -> Interval:
        """The intersection (empty where ``lo > hi``: test with :meth:`empty`)."""
        o = as_interval(other)
        return Interval(np.maximum(self.lo, o.lo), np.minimum(self.hi, o.hi))

    def hull(self, other) -> Interval:
        o = as_interval(other)
        return Interval(np.minimum(self.lo, o.lo), np.maximum(self.hi, o.hi))

    def empty(self) -> np.ndarray:
        return self.lo > self.hi

    # --- arithmetic ------------------------------------------------------------------------------
    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __add__(self, other) -> Interval:
        o = as_interval(other)
        return Interval(*_clean(down(self.lo + o.lo), up(self.hi + o.hi)))

    __radd__ = __add__

    def __sub__(self, other) -> Interval:
        o = as_interval(other)
        return Interval(*_clean(down(self.lo - o.hi), up(self.hi - o.lo)))

    def __rsub__(self, other) -> Interval:
        return as_interval(other) - self

    def __mul__(self, other) -> Interval:
        o = as_interval(other)
        if o.lo is o.hi and self.lo is self.hi:
            with np.errstate(over="ignore"):
                p = self.lo * o.lo
            return Interval(*_clean(down(p), up(p)))
        with np.errstate(invalid="ignore", over="ignore"):
            a, b, c, d = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            lo = np.minimum(np.minimum(a, b), np.minimum(c, d))
            hi = np.maximum(np.maximum(a, b), np.maximum(c, d))
        nan = np.isnan(a) | np.isnan(b) | np.isnan(c) | np.isnan(d)
        lo, hi = np.where(nan, np.nan, lo), np.where(nan, np.nan, hi)
        return Interval(*_clean(down(lo), up(hi)))

    __rmul__ = __mul__

    def __truediv__(self, other) -> Interval:
        return self * as_interval(other).reciprocal()

    def __rtruediv__(self, other) -> Interval:
        return as_interval(other) * self.reciprocal()

    def reciprocal(self) -> Interval:
        """``1 / x``; the whole line where the interval contains 0."""
        zero = (self.lo <= 0) & (self.hi >= 0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lo, hi = down(1.0 / self.hi), up(1.0 / self.lo)
        return Interval(*_clean(np.where(zero, -np.inf, lo), np.where(zero, np.inf, hi)))

    def square(self) -> Interval:
        """``x^2`` (tighter than ``x * x``: never negative)."""
        lo2, hi2 = self.mig(), self.mag()
        with np.errstate(over="ignore"):
            return Interval(*_clean(np.maximum(down(lo2 * lo2), 0.0),
                                   up(hi2 * hi2)))

    # --- elementary functions --------------------------------------------------------------------
    def tanh(self) -> Interval:
        """``tanh`` (increasing), within [-1, 1]."""
        lo, hi = _elem_down(np.tanh(self.lo)), _elem_up(np.tanh(self.hi))
        lo, hi = _clean(lo, hi)
        return Interval(np.maximum(lo, -1.0), np.minimum(hi, 1.0))

    def sech2(self) -> Interval:
        """``sech^2 = 1 / cosh^2`` (decreasing in ``|x|``), within [0, 1]: its lower bound at
        ``max |x|``, its upper bound at ``min |x|``."""
        with np.errstate(over="ignore"):
            c_mag = _elem_up(np.cosh(self.mag()))      # above cosh at max |x|
            c_mig = _elem_down(np.cosh(self.mig()))    # below cosh at min |x|
        c_mig = np.maximum(c_mig, 1.0)
        lo = Interval(c_mag).square().reciprocal().lo
        hi = Interval(c_mig).square().reciprocal().hi
        lo, hi = _clean(lo, hi)
        return Interval(np.maximum(lo, 0.0), np.minimum(np.maximum(hi, TINY), 1.0))


_BIG = np.finfo(float).max


def _elem_down(y):
    """A lower bound of the exact value of a computed elementary function ``y`` (an overflow to
    +inf means an exact value above the largest float)."""
    with np.errstate(invalid="ignore", over="ignore"):
        r = down(y - np.abs(y) * ELEMENTARY_REL - TINY)
    return np.where(y == np.inf, _BIG, np.where(y == -np.inf, -np.inf, r))


def _elem_up(y):
    with np.errstate(invalid="ignore", over="ignore"):
        r = up(y + np.abs(y) * ELEMENTARY_REL + TINY)
    return np.where(y == -np.inf, -_BIG, np.where(y == np.inf, np.inf, r))


def as_interval(x) -> Interval:
    """An :class:`Interval` of ``x`` (a float array becomes a point interval)."""
    return x if isinstance(x, Interval) else Interval(x)


def _sum(x: Interval, axis: int) -> Interval:
    """Sum along ``axis`` with the rounding of the summation bounded a priori."""
    k = x.shape[axis]
    g = 2.0 * k * U
    lo = np.sum(x.lo, axis=axis)
    hi = np.sum(x.hi, axis=axis)
    with np.errstate(invalid="ignore"):
        elo = up(up(g * up(np.sum(np.abs(x.lo), axis=axis))) + TINY)
        ehi = up(up(g * up(np.sum(np.abs(x.hi), axis=axis))) + TINY)
    return Interval(*_clean(down(lo - elo), up(hi + ehi)))


def _point_matmul(A: np.ndarray, B: Interval, left: bool) -> Interval:
    """``A @ [B]`` (``left``) or ``[B] @ A`` for a float matrix ``A``, in midpoint-radius form with
    three BLAS products: ``A m +- (|A| r + 2 (k + 2) u |A| |m| + k TINY)``, every bound rounded
    up (``|fl(A m) - A m| <= gamma_k |A| |m|``; the radius' own rounding is covered by the factor
    2 on gamma and the final widening)."""
    m, r = B.mid, B.rad
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(r))):
        return None
    aA = np.abs(A)
    if left:
        k = A.shape[-1]
        c, rr, mm = A @ m, aA @ r, aA @ np.abs(m)
    else:
        k = A.shape[-2]
        c, rr, mm = m @ A, r @ aA, np.abs(m) @ aA
    g = 2.0 * (k + 2) * U
    rad = up(up(rr * (1.0 + g)) + up(g * up(mm)) + k * TINY)
    return Interval(*_clean(down(c - rad), up(c + rad)))


def matmul(a, b) -> Interval:
    """Interval matrix product over the last two axes (``(..., m, k) @ (..., k, n)``); a product
    with a point matrix takes the midpoint-radius path (BLAS)."""
    a_pt, b_pt = not isinstance(a, Interval), not isinstance(b, Interval)
    if isinstance(a, Interval) and a.lo is a.hi:
        a, a_pt = a.lo, True
    if isinstance(b, Interval) and b.lo is b.hi:
        b, b_pt = b.lo, True
    if a_pt and not b_pt:
        r = _point_matmul(np.asarray(a, float), b, left=True)
        if r is not None:
            return r
    elif b_pt and not a_pt:
        r = _point_matmul(np.asarray(b, float), a, left=False)
        if r is not None:
            return r
    a, b = as_interval(a), as_interval(b)
    prod = a[..., :, :, None] * b[..., None, :, :]
    return _sum(prod, axis=-2)


def matvec(a, x) -> Interval:
    """``(..., m, k) @ (..., k)``."""
    a, x = as_interval(a), as_interval(x)
    return _sum(a * x[..., None, :], axis=-1)


def eye_minus(a) -> Interval:
    """``I - A`` for interval matrices ``(..., n, n)``."""
    a = as_interval(a)
    n = a.shape[-1]
    return Interval(np.eye(n)) - a


Interval.matmul = staticmethod(matmul)
