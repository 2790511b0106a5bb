"""Outward-rounded interval arithmetic (dcmg.numerics.intervals) and the verified linear algebra
(dcmg.numerics.verified), against exact rational arithmetic (fractions) and python-flint's arb
balls: references that share nothing with the code under test."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcmg.numerics.intervals import Interval, matmul, matvec
from dcmg.numerics.verified import min_eig_lower, rayleigh_upper, solve

flint = pytest.importorskip("flint")
flint.ctx.prec = 200

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def contains_exact(iv: Interval, exact: Fraction) -> bool:
    lo, hi = float(iv.lo), float(iv.hi)
    return ((lo == -np.inf or Fraction(lo) <= exact) and (hi == np.inf or exact <= Fraction(hi)))


def test_naive_rounding_misses_the_exact_sum_and_the_interval_does_not():
    exact = Fraction(0.1) + Fraction(0.2)
    naive = 0.1 + 0.2
    assert Fraction(naive) != exact                      # a point result is wrong
    assert contains_exact(Interval(0.1) + Interval(0.2), exact)
    exact = Fraction(1) / Fraction(3)
    assert Fraction(1 / 3) != exact
    assert contains_exact(Interval(1.0) / Interval(3.0), exact)
    exact = Fraction(0.1) * 3
    assert Fraction(0.1 * 3) != exact
    assert contains_exact(Interval(0.1) * 3.0, exact)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, finite, st.floats(0, 1), st.floats(0, 1))
def test_arithmetic_encloses_exact_results(a, b, c, d, s, t):
    x = Interval(min(a, b), max(a, b))
    y = Interval(min(c, d), max(c, d))
    # exact points inside the operands (rationals between the float bounds)
    px = Fraction(float(x.lo)) + Fraction(s) * (Fraction(float(x.hi)) - Fraction(float(x.lo)))
    py = Fraction(float(y.lo)) + Fraction(t) * (Fraction(float(y.hi)) - Fraction(float(y.lo)))
    assert contains_exact(x + y, px + py)
    assert contains_exact(x - y, px - py)
    assert contains_exact(x * y, px * py)
    if not (y.lo <= 0 <= y.hi):
        assert contains_exact(x / y, px / py)
    assert contains_exact(x.square(), px * px)


def _arb_in(iv_lo, iv_hi, ball, cap=None) -> bool:
    """The arb ball lies within [lo, hi] (arb comparisons hold for every point of the ball); a
    bound equal to ``cap`` (a bound the function never crosses, as sech^2 <= 1) always holds."""
    lo_ok = (cap is not None and iv_lo <= -cap) or bool(flint.arb(float(iv_lo)) <= ball)
    hi_ok = (cap is not None and iv_hi >= cap) or bool(ball <= flint.arb(float(iv_hi)))
    return lo_ok and hi_ok


def test_tanh_and_sech2_enclose_arb_where_a_point_result_cannot():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 3, 3000), rng.uniform(-25, 25, 1000),
                        [0.0, 1e-300, -1e-300, 5e-324, 18.5, 19.1, 20.0, 300.0, 710.0, 800.0,
                         -710.5, 1e10]])
    iv = Interval(x)
    th, s2 = iv.tanh(), iv.sech2()
    missed = 0
    for k, xk in enumerate(x):
        a = flint.arb(float(xk))
        t_exact = a.tanh()
        s_exact = 1 / a.cosh() ** 2
        assert _arb_in(th.lo[k], th.hi[k], t_exact, cap=1.0), xk
        assert _arb_in(s2.lo[k], s2.hi[k], s_exact, cap=1.0), xk
        # the float value alone is not an enclosure: the exact value is not a float
        y = float(np.tanh(xk))
        missed += not (bool(flint.arb(y) <= t_exact) and bool(t_exact <= flint.arb(y)))
    assert missed > 0.9 * x.size


def test_matmul_encloses_the_exact_product():
    rng = np.random.default_rng(1)
    for n, k in [(3, 4), (5, 7), (2, 40)]:
        A = rng.normal(size=(n, k)) * 10.0 ** rng.integers(-8, 8, (n, k))
        B = rng.normal(size=(k, n))
        C = matmul(Interval(A), Interval(B))
        for i in range(n):
            for j in range(n):
                exact = sum(Fraction(A[i, q]) * Fraction(B[q, j]) for q in range(k))
                assert contains_exact(C[i, j], exact)
        x = rng.normal(size=k)
        y = matvec(Interval(A), Interval(x))
        for i in range(n):
            assert contains_exact(y[i], sum(Fraction(A[i, q]) * Fraction(x[q]) for q in range(k)))


def _exact_solve(A, b):
    """Gaussian elimination in rationals (the reference)."""
    n = len(A)
    M = [[Fraction(A[i][j]) for j in range(n)] + [Fraction(b[i])] for i in range(n)]
    for c in range(n):
        p = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[p] = M[p], M[c]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [M[r][q] - f * M[c][q] for q in range(n + 1)]
    return [M[i][n] / M[i][i] for i in range(n)]


def test_verified_solve_encloses_the_exact_solutions_of_its_members():
    rng = np.random.default_rng(2)
    n = 4
    A0 = rng.normal(size=(n, n)) + 4 * np.eye(n)
    rad = 1e-3 * np.abs(A0)
    A = Interval(A0 - rad, A0 + rad)
    b0 = rng.normal(size=n)
    X, ok = solve(A[None], Interval(b0[:, None])[None])
    assert ok[0]
    for _ in range(20):                        # members of the interval matrix, exactly solved
        As = A0 + rad * rng.uniform(-1, 1, (n, n))
        x = _exact_solve(As.tolist(), b0.tolist())
        for i in range(n):
            assert contains_exact(X[0, i, 0], x[i])
    # a singular midpoint is reported, not enclosed
    _, ok = solve(Interval(np.zeros((1, 2, 2))), Interval(np.ones((1, 2, 1))))
    assert not ok[0]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 6), st.floats(1e-6, 0.3))
def test_eigenvalue_bounds_bracket_every_member(seed, n, r):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    M = M + M.T
    R = r * np.abs(rng.normal(size=(n, n)))
    R = R + R.T
    S = Interval((M - R)[None], (M + R)[None])
    lo = min_eig_lower(S)[0]
    q = np.linalg.eigh(M)[1][:, 0]
    hi = rayleigh_upper(S, q[None])[0]
    for _ in range(30):
        E = rng.uniform(-1, 1, (n, n)) * R
        Ms = M + 0.5 * (E + E.T)
        ev = np.linalg.eigvalsh(Ms)[0]
        assert lo <= ev + 1e-12 * (1 + abs(ev))
        assert ev <= hi + 1e-12 * (1 + abs(ev))
    assert lo <= hi


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.integers(1, 6), st.booleans())
def test_a_point_matrix_times_an_interval_matrix_encloses_every_member(seed, n, k, left):
    """The midpoint-radius (BLAS) path of matmul, against exact rational products of members."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, k)) * 10.0 ** rng.integers(-3, 3, (n, k))
    Bm = rng.normal(size=(k, n))
    Br = np.abs(rng.normal(size=(k, n))) * 10.0 ** rng.integers(-12, 0)
    B = Interval(Bm - Br, Bm + Br)
    C = matmul(A, B) if left else matmul(Interval(Bm.T - Br.T, Bm.T + Br.T), A.T)
    for _ in range(3):
        Bs = Bm + Br * rng.uniform(-1, 1, Bm.shape)
        for i in range(n):
            for j in range(n):
                if left:
                    exact = sum(Fraction(A[i, q]) * Fraction(Bs[q, j]) for q in range(k))
                else:        # (B^T A^T)_ij = (A B)_ji
                    exact = sum(Fraction(A[j, q]) * Fraction(Bs[q, i]) for q in range(k))
                assert contains_exact(C[i, j], exact)


@settings(max_examples=200, deadline=None)
@given(st.floats(-40, 40), st.floats(0, 30), st.floats(0, 1), st.floats(0, 1))
def test_elementary_functions_enclose_every_point_of_a_wide_interval(a, w, s, t):
    """tanh and sech^2 over intervals of positive width (not only points), against arb at points
    inside; the bounds are ordered."""
    x = Interval(a, a + w)
    th, s2 = x.tanh(), x.sech2()
    assert th.lo <= th.hi and s2.lo <= s2.hi
    for f in (s, t, 0.0, 1.0):
        p = flint.arb(a) + flint.arb(f) * flint.arb(w)
        if not (flint.arb(float(x.lo)) <= p and p <= flint.arb(float(x.hi))):
            continue
        assert _arb_in(th.lo, th.hi, p.tanh(), cap=1.0)
        assert _arb_in(s2.lo, s2.hi, 1 / p.cosh() ** 2, cap=1.0)
