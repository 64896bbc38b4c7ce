"""Periodic bases for a(x) = Psi(x) theta (Li & Horowitz Part II, Sec. II-B) and the projection of eq. 21.

Every reference value names its source: an analytic identity (derived in the test's docstring), an
independent implementation (numpy formulas, scipy's BSpline, scipy's NNLS and SLSQP) or a quadrature that is
exact for the integrand.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from smartgym.circle import basis_kernels as bk
from smartgym.circle.basis import PeriodicBasis
from smartgym.circle.packed import angle

TWO_PI = 2 * math.pi
SQPI = math.sqrt(math.pi)
SQ2PI = math.sqrt(TWO_PI)
X = np.linspace(-7.0, 13.0, 397)  # both signs and several turns: wrapping is exercised
FOURIER_SIZES = [1, 2, 3, 4, 7, 10, 13]
BSPLINE_SIZES = [4, 5, 6, 7, 10, 16]
BASES = [("fourier", n) for n in FOURIER_SIZES] + [("bspline", n) for n in BSPLINE_SIZES]


# -- independent references ---------------------------------------------------------------------------------
def fourier_direct(x, n):
    """[1/sqrt(2 pi), cos x/sqrt(pi), sin x/sqrt(pi), cos 2x/sqrt(pi), ...] by numpy's cos and sin."""
    x = np.asarray(x, float)
    cols = [np.full_like(x, 1 / SQ2PI)]
    k = 1
    while len(cols) < n:
        cols.append(np.cos(k * x) / SQPI)
        if len(cols) < n:
            cols.append(np.sin(k * x) / SQPI)
        k += 1
    return np.stack(cols, axis=-1)


def bspline_direct(x, n):
    """scipy's cubic B-spline on the knots t_{i-2} .. t_{i+2} (t_j = 2 pi j / n), summed over periodic images."""
    from scipy.interpolate import BSpline

    d = TWO_PI / n
    xw = np.mod(np.asarray(x, float), TWO_PI)
    out = np.zeros((xw.size, n))
    for i in range(n):
        element = BSpline.basis_element(d * (i + np.arange(-2, 3)), extrapolate=False)
        for shift in (-TWO_PI, 0.0, TWO_PI):
            out[:, i] += np.nan_to_num(element(xw + shift))
    return out


def direct(kind, x, n):
    return fourier_direct(x, n) if kind == "fourier" else bspline_direct(x, n)


def harmonic(i):
    """The harmonic k_i = ceil(i/2) of Fourier basis function i."""
    return (i + 1) // 2


def facet_normals(basis, theta, lo, hi):
    """Outward normals (rows) of the Fourier facets on or beyond the boundary, from the numpy basis:
    lo facets ``-Psi(x_j) + grad m``, hi facets ``Psi(x_j) + grad m`` (module docstring of basis_kernels)."""
    n = basis.size
    psi = fourier_direct(basis.grid_angles(), n)
    h = TWO_PI / basis.grid_points
    k = np.array([harmonic(i) for i in range(n)], float)
    grad_m = h * h / 8 * k**2 * np.sign(theta) / SQPI
    grad_m[0] = 0.0
    f = psi @ theta
    m = basis.margin(theta)
    layer = 1e-12 * (abs(theta[0] / SQ2PI) + np.sum(np.abs(theta[1:])) / SQPI) + 1e-300
    rows = [-psi[j] + grad_m for j in range(len(f)) if f[j] - m - lo <= layer]
    rows += [psi[j] + grad_m for j in range(len(f)) if hi - f[j] - m <= layer]
    return np.array(rows).reshape(-1, n)


def coefficients(n, scale=1.0):
    return st.lists(st.floats(-scale, scale, allow_nan=False), min_size=n, max_size=n).map(np.array)


@st.composite
def basis_and_theta(draw, kinds=("fourier", "bspline"), scale=2.0):
    kind = draw(st.sampled_from(kinds))
    n = draw(st.integers(1 if kind == "fourier" else 4, 12))
    grid = draw(st.sampled_from([0, 4 * n, 5 * n + 3])) if kind == "fourier" else 0
    basis = PeriodicBasis(kind, n, grid)
    theta = draw(coefficients(n, scale))
    return basis, theta


# -- the bases ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", range(1, 14))
def test_fourier_basis_is_orthonormal(n):
    """int_0^{2pi} Psi^T Psi dx = I (eq. 5). Quadrature: the rectangle rule on M equispaced points integrates
    e^{ikx} exactly for |k| < M; products of the basis have degree <= 2K (K = n // 2), so M = 2K + 1 is exact."""
    k = n // 2
    m = 2 * k + 1
    x = TWO_PI * np.arange(m) / m
    psi = PeriodicBasis("fourier", n).values(x)
    np.testing.assert_allclose(TWO_PI / m * psi.T @ psi, np.eye(n), atol=1e-13)
    # the last function is cos(n/2 x) for even n (N = 10 ends with cos 5x), sin(K x) for odd n
    last = fourier_direct(x, n)[:, -1]
    expected = np.cos(k * x) / SQPI if n % 2 == 0 else (np.sin(k * x) / SQPI if n > 1 else 1 / SQ2PI + 0 * x)
    np.testing.assert_allclose(last, expected, atol=1e-15)


@pytest.mark.parametrize("n", [1, 4, 7, 10])
def test_fourier_kernel_is_the_eigen_expansion_of_eq5(n):
    """k(x, s) = Psi(x) Psi(s)^T is symmetric and int k(x, s) psi_i(s) ds = psi_i(x) (Z = I), by the exact
    rectangle rule of degree 2K; for odd n it is the Dirichlet kernel 1/(2 pi) + (1/pi) sum_k cos k(x - s)."""
    basis = PeriodicBasis("fourier", n)
    m = 2 * (n // 2) + 1
    s = TWO_PI * np.arange(m) / m
    x = np.array([-1.3, 0.0, 0.4, 2.9, 7.0])
    k = basis.reproducing_kernel(x, s)
    np.testing.assert_allclose(k @ basis.values(s) * TWO_PI / m, basis.values(x), atol=1e-13)
    np.testing.assert_allclose(basis.reproducing_kernel(s, s), basis.reproducing_kernel(s, s).T, atol=1e-15)
    if n % 2 == 1:
        d = x[:, None] - s[None, :]
        dirichlet = 1 / TWO_PI + sum(np.cos(j * d) for j in range(1, n // 2 + 1)) / math.pi
        np.testing.assert_allclose(k, dirichlet, atol=1e-14)


def gauss_per_knot_interval(n, points=4):
    """Gauss-Legendre nodes and weights, `points` per knot interval: exact for piecewise polynomials of
    degree <= 2 points - 1 = 7 with breaks at the knots (products of two cubic splines have degree 6)."""
    g, w = np.polynomial.legendre.leggauss(points)
    d = TWO_PI / n
    nodes = np.concatenate([j * d + (g + 1) * d / 2 for j in range(n)])
    weights = np.tile(w * d / 2, n)
    return nodes, weights


@pytest.mark.parametrize("n", BSPLINE_SIZES)
def test_bspline_gram_matrix_and_reproducing_kernel(n):
    """G = int Psi^T Psi: the closed form Delta * beta7(i - j) (wrapped) against exact Gauss quadrature; the
    kernel Psi(x) G^{-1} Psi(s)^T reproduces every psi_i (the form of eq. 5 for a non-orthonormal basis)."""
    basis = PeriodicBasis("bspline", n)
    nodes, weights = gauss_per_knot_interval(n)
    psi = basis.values(nodes)
    np.testing.assert_allclose(basis.gram(), (psi * weights[:, None]).T @ psi, atol=1e-14)
    x = np.array([-1.3, 0.0, 0.4, 2.9, 7.0])
    np.testing.assert_allclose(
        basis.reproducing_kernel(x, nodes) @ (psi * weights[:, None]), basis.values(x), atol=1e-12
    )


@pytest.mark.parametrize(("kind", "n"), BASES)
def test_values_equal_the_direct_formula(kind, n):
    """The kernel (Fourier: angle-addition recurrence from cos x, sin x) equals numpy's cos/sin, and the
    B-splines equal scipy's BSpline.basis_element, at angles of both signs and beyond 2 pi."""
    basis = PeriodicBasis(kind, n)
    ref = direct(kind, X, n)
    np.testing.assert_allclose(basis.values(X), ref, atol=1e-13)
    bp = basis.pack()
    out = np.full(n + 3, np.nan)
    for x, row in zip(X[::40], ref[::40], strict=True):
        bk.basis_values(bp, 0, angle(x), out, 2)  # the hot-loop kernel, at an offset
        np.testing.assert_allclose(out[2 : 2 + n], row, atol=1e-13)
        assert np.isnan(out[:2]).all() and np.isnan(out[2 + n :]).all()  # writes its block only
    assert basis.values(0.3).shape == (n,) and basis.values(X).shape == (X.size, n)


@pytest.mark.parametrize(("kind", "n"), BASES)
def test_slopes_match_central_differences(kind, n):
    """dPsi/dx against (Psi(x + h) - Psi(x - h)) / 2h; error h^2 |Psi'''|/6 + eps/h < 1e-8 for these sizes."""
    basis = PeriodicBasis(kind, n)
    h = 1e-6
    fd = (direct(kind, X + h, n) - direct(kind, X - h, n)) / (2 * h)
    v, dv = basis.values_and_slopes(X)
    np.testing.assert_allclose(dv, fd, atol=1e-8)
    bp = basis.pack()
    out, dout = np.empty(n), np.empty(n)
    bk.basis_values_and_slopes(bp, 0, angle(X[5]), out, 0, dout, 0)
    np.testing.assert_allclose(out, v[5], atol=1e-15)
    np.testing.assert_allclose(dout, dv[5], atol=1e-15)


@given(basis_and_theta(scale=10.0), st.floats(-20.0, 20.0))
def test_basis_combination_is_psi_theta(bt, x):
    """(value, slope) of the allocation-free hot-path kernel = Psi(x) theta and dPsi(x) theta."""
    basis, theta = bt
    v, dv = bk.basis_combination(basis.pack(), 0, angle(x), np.concatenate([[7.0], theta]), 1)
    ref = direct(basis.kind, np.array([x]), basis.size)[0] @ theta
    assert v == pytest.approx(ref, abs=1e-12 * (1 + np.abs(theta).sum()))
    assert dv == pytest.approx(basis.slopes(x) @ theta, abs=1e-12 * (1 + np.abs(theta).sum()) * basis.size)


@given(basis_and_theta(scale=10.0), basis_and_theta(scale=10.0), st.floats(-20.0, 20.0))
def test_a_pair_of_combinations_at_one_x_is_each_combination(bt, bt2, x):
    """The hot path's pair (a Hill surface's a and b at the law's x, from the harmonics tabulated once) gives, bit
    for bit, the value and slope of each coefficient set alone (its docstring's promise: the same sums in the same
    order), on both kinds of basis."""
    basis, theta = bt
    theta2 = bt2[1] if bt2[0].size == basis.size else theta[::-1]
    bp = basis.pack()
    coefs = np.concatenate([[7.0], theta, theta2])
    tab = np.full(basis.size + 2, np.nan)
    bk.basis_harmonics(bp, 0, angle(x), tab, 1)
    pair = bk.basis_combination_pair_tab(bp, 0, angle(x), tab, 1, coefs, 1, 1 + basis.size)
    one = bk.basis_combination(bp, 0, angle(x), coefs, 1)
    two = bk.basis_combination(bp, 0, angle(x), coefs, 1 + basis.size)
    assert pair == (*one, *two)


@pytest.mark.parametrize("n", BSPLINE_SIZES)
def test_bspline_partition_of_unity_nonnegative_periodic(n):
    """sum_i psi_i = 1, psi_i >= 0, and Psi(x + 2 pi) = Psi(x), including just below 2 pi and at 0."""
    basis = PeriodicBasis("bspline", n)
    v = basis.values(X)
    np.testing.assert_allclose(v.sum(axis=1), 1.0, atol=1e-14)
    assert v.min() >= 0.0
    np.testing.assert_allclose(basis.values(X + TWO_PI), v, atol=1e-13)
    np.testing.assert_allclose(basis.values(np.nextafter(TWO_PI, 0)), basis.values(0.0), atol=1e-14)
    np.testing.assert_allclose(basis.slopes(X).sum(axis=1), 0.0, atol=1e-12)


@pytest.mark.parametrize("n", BSPLINE_SIZES)
def test_bspline_is_c2_at_the_knots(n):
    """Left and right second derivatives agree at every knot (C2), and equal beta3''(0) = -2, beta3''(+-1) = 1,
    beta3''(+-2) = 0 times (N / 2 pi)^2 (analytic). On each knot interval the slope is a quadratic, so the
    one-sided 3-point differences of the slope below are exact up to round-off (~1e-9 here); a C1-only
    spline would jump by O((N / 2 pi)^2) >= 0.4."""
    basis = PeriodicBasis("bspline", n)
    d = TWO_PI / n
    e = 1e-3 * d
    knots = d * np.arange(n)
    s0, sp1, sp2 = (basis.slopes(knots + k * e) for k in (0, 1, 2))
    sm1, sm2 = (basis.slopes(knots - k * e) for k in (1, 2))
    right = (-3 * s0 + 4 * sp1 - sp2) / (2 * e)
    left = (3 * s0 - 4 * sm1 + sm2) / (2 * e)
    np.testing.assert_allclose(left, right, atol=1e-7)
    beta2 = {0: -2.0, 1: 1.0, n - 1: 1.0}
    expected = np.array([[beta2.get((i - j) % n, 0.0) for i in range(n)] for j in range(n)]) / d**2
    np.testing.assert_allclose(right, expected, atol=1e-7)
    # C0 and C1: values and slopes just either side of each knot
    np.testing.assert_allclose(basis.values(knots - 1e-9), basis.values(knots + 1e-9), atol=1e-8)
    np.testing.assert_allclose(sm1, sp1, atol=5 * e / d**2)


def test_fit_of_a_smooth_periodic_function():
    """y = 20 + 4 cos x + 2 sin x (the crank user of conftest): the Fourier fit is exact, theta =
    (20 sqrt(2 pi), 4 sqrt(pi), 2 sqrt(pi), 0, ...) (inner products with the orthonormal basis); the cubic
    B-spline fit with N = 10 is within 1e-3 relative (spline error ~ Delta^4 ||y''''|| / 384)."""
    x = np.linspace(0, TWO_PI, 200, endpoint=False)
    y = 20 + 4 * np.cos(x) + 2 * np.sin(x)
    dense = np.linspace(-1, 8, 5001)
    truth = 20 + 4 * np.cos(dense) + 2 * np.sin(dense)
    fourier = PeriodicBasis("fourier", 10)
    theta = fourier.fit(x, y)
    np.testing.assert_allclose(theta, [20 * SQ2PI, 4 * SQPI, 2 * SQPI] + [0.0] * 7, atol=1e-12)
    spline = PeriodicBasis("bspline", 10)
    ts = spline.fit(x, y)
    err = np.max(np.abs(spline.function(ts)(dense) - truth) / np.abs(truth))
    assert err < 1e-3
    # weights: zero weight on every other point is least squares on the rest (numpy lstsq as the reference)
    w = np.tile([1.0, 0.0], 100)
    ref, *_ = np.linalg.lstsq(spline.values(x[::2]), y[::2], rcond=None)
    np.testing.assert_allclose(spline.fit(x, y, weights=w), ref, atol=1e-10)
    np.testing.assert_allclose(fourier.fit(x, y, weights=w), theta, atol=1e-11)


def test_min_max_is_exact():
    """Analytic extremes: 20 + 4 cos x + 2 sin x ranges over 20 -+ sqrt(4^2 + 2^2); a single cubic B-spline
    ranges over [0, beta3(0) = 2/3] (N >= 5 leaves part of the circle outside its support; N = 4 touches
    0 at t_{i+-2}). Random series against PeriodicFunction.extrema (a separate implementation)."""
    fourier = PeriodicBasis("fourier", 10)
    theta = np.zeros(10)
    theta[:3] = [20 * SQ2PI, 4 * SQPI, 2 * SQPI]
    lo, hi = fourier.min_max(theta)
    assert lo == pytest.approx(20 - math.sqrt(20), abs=1e-12) and hi == pytest.approx(20 + math.sqrt(20), abs=1e-12)
    for n in (4, 5, 9):
        lo, hi = PeriodicBasis("bspline", n).min_max(np.eye(n)[1])
        assert lo == pytest.approx(0.0, abs=1e-15) and hi == pytest.approx(2 / 3, abs=1e-14)
    rng = np.random.default_rng(3)
    for n in (3, 8, 13):
        basis = PeriodicBasis("fourier", n)
        th = rng.normal(size=n)
        ref = basis.to_periodic_function(th).extrema(samples=8192)
        np.testing.assert_allclose(basis.min_max(th), ref, atol=1e-9)


@pytest.mark.parametrize(("kind", "n"), BASES)
def test_to_periodic_function_is_the_same_function(kind, n):
    """Fourier: the series with the basis scale; B-splines: periodic cubic interpolation at the knots, which
    reproduces the spline (uniqueness of periodic cubic spline interpolation)."""
    basis = PeriodicBasis(kind, n)
    theta = np.random.default_rng(n).normal(size=n)
    v, dv = basis.to_periodic_function(theta).value_and_derivative(X)
    ref_v, ref_dv = basis.function(theta).value_and_derivative(X)
    np.testing.assert_allclose(v, ref_v, atol=1e-12)
    np.testing.assert_allclose(dv, ref_dv, atol=1e-11)


# -- the Fourier margin -----------------------------------------------------------------------------------------
@given(basis_and_theta(kinds=("fourier",), scale=5.0))
def test_the_grid_with_margin_bounds_the_function_everywhere(bt):
    """min_x f >= min_j f(x_j) - m(theta) and max_x f <= max_j f(x_j) + m(theta) (Taylor + Bernstein, see
    basis_kernels), checked against the exact extremes of min_max. slack(theta, 0, inf) = min_j f - m."""
    basis, theta = bt
    fmin, fmax = basis.min_max(theta)
    tol = 1e-12 * (1 + np.abs(theta).sum())
    assert fmin >= basis.slack(theta, 0.0, math.inf) - tol
    assert fmax <= -basis.slack(theta, -math.inf, 0.0) + tol


@pytest.mark.parametrize("k", [1, 2, 5])
def test_the_margin_is_sound_and_tight_to_leading_order(k):
    """f = cos(K (x - h/2)) on a grid with its minimum mid-cell (G a multiple of 2K): grid minimum
    -cos(K h/2), true minimum -1, so the grid misses 1 - cos(K h/2) = K^2 h^2 / 8 (1 + O(h^2)); the margin
    (h^2/8) K^2 (|cos(K h/2)| + |sin(K h/2)|) covers it, and the ratio tends to 1 as the grid is refined."""
    n = 2 * k + 1
    for g, floor in ((2 * k * math.ceil(2 * n / k), 0.7), (2 * k * 64, 0.97)):
        basis = PeriodicBasis("fourier", n, g)
        h = TWO_PI / g
        theta = np.zeros(n)
        theta[-2:] = SQPI * math.cos(k * h / 2), SQPI * math.sin(k * h / 2)
        grid_min = basis.slack(theta, 0.0) + basis.margin(theta)
        assert grid_min == pytest.approx(-math.cos(k * h / 2), abs=1e-14)
        assert basis.min_max(theta)[0] == pytest.approx(-1.0, abs=1e-14)
        miss = 1 - math.cos(k * h / 2)
        assert basis.margin(theta) == pytest.approx(h * h / 8 * k * k * (math.cos(k * h / 2) + math.sin(k * h / 2)))
        assert floor < miss / basis.margin(theta) <= 1.0


# -- the projection of eq. 21 ---------------------------------------------------------------------------------
@given(basis_and_theta(), st.floats(1e-3, 5.0), st.booleans(), st.data())
def test_projection_leaves_the_interior_alone(bt, gap, bounded, data):
    """Strictly inside the set (slack >= gap > 0), Proj[s] = s exactly, whatever s."""
    basis, theta = bt
    if basis.kind == "fourier":
        lo = basis.slack(theta, 0.0) - gap
        hi = -basis.slack(theta, -math.inf, 0.0) + gap if bounded else math.inf
    else:
        lo, hi = theta.min() - gap, (theta.max() + gap if bounded else math.inf)
    assert basis.slack(theta, lo, hi) >= gap * (1 - 1e-9) - 1e-12
    s = data.draw(coefficients(basis.size, 100.0))
    work = np.full(basis.projection_work_size, np.nan)
    out = s.copy()
    assert not bk.project_update(basis.pack(), 0, theta, 0, out, 0, lo, hi, work, 0, -1)
    assert np.array_equal(out, s)


def test_projection_sees_a_boundary_at_a_tiny_scale():
    """Regression (found by the property test below): the well-inside test bounds |f - mean| by the sum of
    the harmonics' amplitudes; computed as sqrt(a^2 + b^2) it underflowed to 0 for coefficients of 1e-206,
    so a theta on the boundary passed as 'well inside' and an outward direction was left unprojected.
    Here f = 3e-206 cos(4x) / sqrt(pi) with lo at its grid minimum: the direction e_7 (which deepens the
    minimum) points out of the set: its outward part must be removed (Proj[s] . n_a <= 0 on every active
    facet), so Proj[s] differs from s."""
    basis = PeriodicBasis("fourier", 8)
    theta = np.zeros(8)
    theta[7] = 3.1291697359428506e-206
    lo = basis.slack(theta, 0.0)
    s = np.zeros(8)
    s[7] = 1.0
    out = basis.project(theta, s, lo, math.inf)
    assert np.all(facet_normals(basis, theta, lo, math.inf) @ out <= 1e-12)
    assert not np.allclose(out, s)


@given(basis_and_theta(), st.sampled_from(["lo", "hi", "both"]), st.data())
def test_projection_removes_only_the_outward_component(bt, which, data):
    """On the boundary (a facet of the set exactly active), Proj[s] is the Euclidean projection of s onto
    the tangent cone {d : n_a . d <= 0} of the active facets: compared with scipy's NNLS on the multipliers,
    s - Proj[s] = sum alpha_a n_a with alpha >= 0, Proj[s] . n_a <= 0, and Proj[s] . s = |Proj[s]|^2 (so
    0 <= Proj[s] . s <= |s|^2: the outward part is removed, the direction never reversed)."""
    from scipy.optimize import nnls

    basis, theta = bt
    n = basis.size
    if basis.kind == "fourier":
        lo0, hi0 = basis.slack(theta, 0.0), -basis.slack(theta, -math.inf, 0.0)
    else:
        lo0, hi0 = theta.min(), theta.max()
    lo = lo0 if which in ("lo", "both") else -math.inf
    hi = hi0 if which in ("hi", "both") else math.inf
    assume(lo < hi)
    s = data.draw(coefficients(n, 10.0))
    out = basis.project(theta, s, lo, hi)
    scale = 1e-9 * (1 + np.abs(s).sum())
    assert -scale <= out @ s <= s @ s + scale
    assert out @ s == pytest.approx(out @ out, abs=scale)
    if basis.kind == "fourier":
        normals = facet_normals(basis, theta, lo, hi)
        assert len(normals) > 0
        alpha, _ = nnls(normals.T, s, maxiter=50 * len(normals))
        reference = s - normals.T @ alpha
        assert np.all(normals @ out <= scale)
    else:
        outward = ((theta <= lo) & (s < 0)) | ((theta >= hi) & (s > 0))
        reference = np.where(outward, 0.0, s)
    np.testing.assert_allclose(out, reference, atol=1e-8 * (1 + np.abs(s).max()))


def adversarial_push(rng, basis, psi_grid, theta, amplitude, lo, hi):
    """An outward-pointing direction: push the minimum of f down (towards lo), its maximum up (towards hi),
    or widen f (Fourier: grow every harmonic, which also grows the margin; B-splines: spread the
    coefficients about their mean), plus Gaussian noise."""
    f = psi_grid @ theta
    modes = [2] + ([0] if math.isfinite(lo) else []) + ([1] if math.isfinite(hi) else [])
    mode = modes[rng.integers(len(modes))]
    s = rng.normal(size=basis.size) * amplitude / 10
    if mode == 0:
        s -= amplitude * psi_grid[np.argmin(f)]
    elif mode == 1:
        s += amplitude * psi_grid[np.argmax(f)]
    elif basis.kind == "fourier":
        s += amplitude * np.sign(theta) * (np.arange(basis.size) > 0)
    else:
        spread = theta - theta.mean()
        s += amplitude * spread / (np.linalg.norm(spread) + 1e-300)
    return s


@given(
    st.sampled_from([("fourier", 3), ("fourier", 6), ("fourier", 10), ("bspline", 4), ("bspline", 8)]),
    st.integers(0, 2**32 - 1),
    st.sampled_from([(1.0, 3.0), (1.0, math.inf), (-2.0, 0.5)]),
)
def test_projected_euler_stays_within_one_step_of_the_set(case, seed, bounds):
    """Integrate theta' = Proj[s(t)] by explicit Euler (dt = 1e-3, 300 steps) from a feasible start under an
    adversarial, mostly outward s. The projection alone keeps the violation of the set to what one step
    can overshoot, dt max|s| max|n| (|n| <= |Psi| + |grad m|, |Psi|^2 <= N / 2 pi), while the same pushes
    without the projection leave by far more; restore_bounds then makes theta feasible, checked with the
    exact extremes on the circle."""
    kind, n = case
    lo, hi = bounds
    basis = PeriodicBasis(kind, n)
    bp = basis.pack()
    rng = np.random.default_rng(seed)
    psi_grid = basis.values(np.linspace(0, TWO_PI, 256, endpoint=False))
    theta, _ = basis.restore(rng.normal(size=n) * 2, lo, hi)
    free = theta.copy()
    work = np.empty(basis.projection_work_size)
    dt, amplitude = 1e-3, 50.0
    k2 = np.array([harmonic(i) ** 2 for i in range(n)], float)
    grad_m = (TWO_PI / basis.grid_points) ** 2 / 8 * np.linalg.norm(k2[1:]) / SQPI if kind == "fourier" else 0.0
    normal = math.sqrt(n / TWO_PI) + grad_m if kind == "fourier" else 1.0
    worst, s_max = 0.0, 0.0
    for _ in range(300):
        s = adversarial_push(rng, basis, psi_grid, theta, amplitude, lo, hi)
        free += dt * adversarial_push(rng, basis, psi_grid, free, amplitude, lo, hi)
        s_max = max(s_max, np.linalg.norm(s))
        bk.project_update(bp, 0, theta, 0, s, 0, lo, hi, work, 0, -1)
        theta += dt * s
        worst = min(worst, bk.constraint_slack(bp, 0, theta, 0, lo, hi))
    one_step = dt * s_max * normal
    assert -worst <= one_step * (1 + 1e-9) + 1e-12
    assert -bk.constraint_slack(bp, 0, free, 0, lo, hi) > 3 * one_step
    final = bk.constraint_slack(bp, 0, theta, 0, lo, hi)
    restored, _ = basis.restore(theta, lo, hi)
    assert basis.feasible(restored, lo, hi, tol=1e-10)
    # the restoration is as small as the violation: the clip (B-splines), or no more than the uniform shift
    # sqrt(2 pi) * violation that would also do when there is no upper bound (Fourier)
    moved = np.linalg.norm(restored - theta)
    if kind == "bspline":
        assert np.array_equal(restored, np.clip(theta, lo, hi))
    elif hi == math.inf:
        assert moved <= SQ2PI * max(-final, 0.0) * 1.01 + 1e-12


def euclidean_projection(basis, target, lo, hi):
    """Reference: argmin |theta - target|^2 over the projection set, by scipy's SLSQP. Fourier: the facets
    f(x_j) - m >= lo, f(x_j) + m <= hi with the margin's |theta_i| written as auxiliary t_i >= +-theta_i
    (a smooth convex QP in (theta, t)); B-splines: the box (clip)."""
    from scipy.optimize import minimize

    if basis.kind == "bspline":
        return np.clip(target, lo, hi)
    n = basis.size
    psi = fourier_direct(basis.grid_angles(), n)
    w = (TWO_PI / basis.grid_points) ** 2 / 8 * np.array([harmonic(i) ** 2 for i in range(n)]) / SQPI
    w[0] = 0.0
    eye, wide = np.eye(n), np.tile(w, (len(psi), 1))
    cons = [{"type": "ineq", "fun": lambda z: psi @ z[:n] - w @ z[n:] - lo, "jac": lambda z: np.hstack([psi, -wide])}]
    if math.isfinite(hi):
        cons.append(
            {"type": "ineq", "fun": lambda z: hi - psi @ z[:n] - w @ z[n:], "jac": lambda z: np.hstack([-psi, -wide])}
        )
    cons.append({"type": "ineq", "fun": lambda z: z[n:] - z[:n], "jac": lambda z: np.hstack([-eye, eye])})
    cons.append({"type": "ineq", "fun": lambda z: z[n:] + z[:n], "jac": lambda z: np.hstack([eye, eye])})
    res = minimize(
        lambda z: 0.5 * np.sum((z[:n] - target) ** 2),
        np.concatenate([target, np.abs(target)]),
        jac=lambda z: np.concatenate([z[:n] - target, np.zeros(n)]),
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 1000},
    )
    assert res.success, res.message
    return res.x[:n]


def shift_restore(basis, theta, lo, hi):
    """The tempting alternative to restore_bounds: fix a violation by moving the constant coefficient only."""
    theta = theta.copy()
    theta[0] += SQ2PI * max(-basis.slack(theta, lo, math.inf), 0.0)
    theta[0] -= SQ2PI * max(-basis.slack(theta, -math.inf, hi), 0.0)
    return theta


def projected_flow(basis, target, theta, lo, hi, dt, duration, restore=None):
    """Explicit Euler of theta' = Proj[target - theta] with restore_bounds after every step (or, with
    `restore`, without the projection and with that restoration instead); returns the thetas of the last 5 s."""
    bp = basis.pack()
    work = np.empty(basis.projection_work_size)
    steps = int(duration / dt)
    tail = []
    for k in range(steps):
        s = target - theta
        if restore is None:
            bk.project_update(bp, 0, theta, 0, s, 0, lo, hi, work, 0, -1)
        theta = theta + dt * s
        if restore is None:
            bk.restore_bounds(bp, 0, theta, 0, lo, hi, work, 0, -1)
        else:
            theta = restore(basis, theta, lo, hi)
        if k >= steps - int(5 / dt):
            tail.append(theta)
    return np.array(tail)


@pytest.mark.parametrize(
    ("kind", "n", "lo", "hi"),
    [
        ("fourier", 5, 18.0, math.inf),
        ("fourier", 7, 17.0, 23.0),
        ("fourier", 10, 17.0, 23.0),
        ("bspline", 8, 18.0, 23.0),
    ],
)
def test_projected_gradient_flow_converges_to_the_euclidean_projection(kind, n, lo, hi):
    """theta' = Proj[target - theta] (eq. 21 with P = I and d = target) for a target outside the set: the
    equilibrium of a projected gradient flow on a convex set is the Euclidean projection of the target
    (KKT), computed here independently by SLSQP. Explicit Euler with restore_bounds after each step gets
    there to O(dt): on an edge of the Fourier set (two grid facets active) the discrete path zig-zags with
    an amplitude proportional to dt (measured: halving dt halves the distance). Restoring by the constant
    coefficient alone, an oblique correction, stays away by an amount that does not shrink with dt."""
    basis = PeriodicBasis(kind, n)
    x = np.linspace(0, TWO_PI, 64, endpoint=False)
    target = basis.fit(x, 20 + 4 * np.cos(x) + 2 * np.sin(x) - 1.5 * np.cos(2 * x - 0.3))
    reference = euclidean_projection(basis, target, lo, hi)
    start, _ = basis.restore(basis.fit(x, 20 + 0 * x), lo, hi)
    coarse = np.abs(projected_flow(basis, target, start, lo, hi, 0.02, 30.0) - reference).max()
    fine_tail = projected_flow(basis, target, start, lo, hi, 0.005, 30.0)
    fine = np.abs(fine_tail - reference).max()
    assert fine <= 0.3 * 0.005 * np.linalg.norm(target - reference) + 1e-6  # measured 0.07 .. 0.16
    assert all(basis.feasible(t, lo, hi, tol=1e-10) for t in fine_tail[:: len(fine_tail) // 5])
    if kind == "bspline":
        # the box: the step and the clip are exact; what is left is the interior decay exp(-t) of Euler
        assert np.abs(fine_tail[-1] - reference).max() < 1e-10
        return
    assert coarse > 2.5 * fine
    naive = np.abs(projected_flow(basis, target, start, lo, hi, 0.005, 30.0, restore=shift_restore) - reference).max()
    assert naive > 3 * fine


@given(
    basis_and_theta(scale=50.0), st.floats(-30.0, 30.0), st.one_of(st.just(math.inf), st.floats(0.0, 40.0)), st.data()
)
def test_restore_bounds_makes_any_theta_feasible(bt, lo, width, data):
    """After restore_bounds, lo <= Psi(x) theta <= hi everywhere (exact extremes); it acts exactly when theta
    is outside beyond round-off; a second call changes nothing; and it never moves theta away from any point
    of the set (non-expansive towards the set, as a Euclidean projection onto a convex set is: the truth
    included, so restoring cannot increase the parameter error). B-splines: the clip."""
    basis, theta = bt
    hi = lo + width
    slack = basis.slack(theta, lo, hi)
    # restore acts beyond the round-off layer of the Fourier boundary (basis_kernels._boundary_layer)
    # (1e-12 of the scale, plus the kernel's 1e-300 floor, which decides for a theta of 1e-302)
    layer = (
        1e-12 * (abs(theta[0]) / SQ2PI + np.abs(theta[1:]).sum() / SQPI) + 1e-300 if basis.kind == "fourier" else 0.0
    )
    restored, changed = basis.restore(theta, lo, hi)
    assert changed == (slack < -layer)
    tol = 1e-11 * (1 + np.abs(theta).sum() + abs(lo))
    assert basis.feasible(restored, lo, hi, tol=tol)
    again, changed_again = basis.restore(restored, lo, hi)
    assert not changed_again and np.array_equal(again, restored)
    if not changed:
        assert np.array_equal(restored, theta)
    if basis.kind == "bspline":
        np.testing.assert_array_equal(restored, np.clip(theta, lo, hi))
    other, _ = basis.restore(data.draw(coefficients(basis.size, 50.0)), lo, hi)  # a point of the set
    assert np.linalg.norm(restored - other) <= np.linalg.norm(theta - other) * (1 + 1e-9) + 1e-9


# -- validation and the pure-Python path ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("wavelet", 5), "controller.basis.kind must be 'fourier' or 'bspline'"),
        (("bspline", 3), "controller.basis.size must be >= 4 for kind 'bspline'"),
        (("fourier", 0), "controller.basis.size must be >= 1 for kind 'fourier'"),
        (("fourier", 2.5), "controller.basis.size must be an integer"),
        (("fourier", True), "controller.basis.size must be an integer"),
        (("fourier", 10, 39), "controller.basis.projection_grid must be 0 (default 8 * size) or >= 4 * size = 40"),
        (("bspline", 10, 80), "controller.basis.projection_grid applies to kind 'fourier' only"),
    ],
)
def test_invalid_bases_are_refused_naming_the_field(args, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("*", r"\*")):
        PeriodicBasis(*args)


def test_other_errors_are_explicit():
    basis = PeriodicBasis("fourier", 5)
    with pytest.raises(ValueError, match="theta must have 5 coefficients"):
        basis.function(np.zeros(4))
    with pytest.raises(ValueError, match="lo <= hi"):
        basis.restore(np.zeros(5), 2.0, 1.0)
    assert PeriodicBasis("fourier", 10).grid_points == 80 and PeriodicBasis("fourier", 10, 44).grid_points == 44
    assert (
        len(PeriodicBasis("fourier", 10).pack()) == PeriodicBasis("fourier", 10).packed_size == 4 + 2 * 10 * 80
    )  # header + the G x N table, row by row and column by column
    assert len(PeriodicBasis("bspline", 10).pack()) == PeriodicBasis("bspline", 10).packed_size == 3


PURE_SCRIPT = """
import json, math, numpy as np
from smartgym.circle.basis import PeriodicBasis
from smartgym.circle import basis_kernels as bk
from smartgym.circle.packed import angle
out = []
for kind, n, lo, hi in (("fourier", 7, 0.2, 1.0), ("bspline", 6, 0.2, 1.0)):
    b = PeriodicBasis(kind, n); bp = b.pack()
    th = np.cos(np.arange(n) * 1.7) + (1.5 if kind == "bspline" else 0.0)
    th[0] = 0.4 * math.sqrt(2 * math.pi) if kind == "fourier" else th[0]
    v = np.empty(n); dv = np.empty(n)
    bk.basis_values_and_slopes(bp, 0, angle(2.2), v, 0, dv, 0)
    c = bk.basis_combination(bp, 0, angle(-4.1), th, 0)
    s = np.sin(np.arange(n) * 2.3) - 0.5
    w = np.empty(b.projection_work_size)
    lo_b = bk.constraint_slack(bp, 0, th, 0, 0.0, math.inf)
    bk.project_update(bp, 0, th, 0, s, 0, lo_b, math.inf, w, 0, -1)
    t2 = th.copy(); bk.restore_bounds(bp, 0, t2, 0, lo, hi, w, 0, -1)
    out += [*v, *dv, *c, *s, *t2]
print(json.dumps(out))
"""


@pytest.mark.slow
def test_pure_python_path_equals_the_compiled_one():
    """SMARTGYM_PURE_PYTHON=1 runs the same kernels uncompiled; values, projection and restoration agree."""
    env = dict(os.environ, SMARTGYM_PURE_PYTHON="1")
    root = os.path.dirname(os.path.dirname(__file__))
    run = subprocess.run(
        [sys.executable, "-c", PURE_SCRIPT], env=env, cwd=root, capture_output=True, text=True, check=True
    )
    pure = np.array(json.loads(run.stdout))
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        exec(PURE_SCRIPT, {})  # the same script, compiled kernels
    compiled = np.array(json.loads(buffer.getvalue()))
    np.testing.assert_allclose(pure, compiled, rtol=1e-12, atol=1e-12)
