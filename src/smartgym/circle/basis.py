"""Periodic bases for the linear parameterization of the Hill functions (Li & Horowitz, Part II, Sec. II-B).

Part II writes ``a(x) = Psi(x) theta_a`` and ``b(x) = Psi(x) theta_b`` (eqs. 6-10) with Psi the eigenfunctions
of a symmetric kernel ``k(x, s)`` with a finite eigen-expansion (eq. 5), and keeps the estimates in a
convex set by a projection (eq. 21) so that ``a_hat >= a_min`` and ``b_min <= b_hat <= b_max``.
:class:`PeriodicBasis` provides two bases of size N:

``kind = "fourier"``
    The orthonormal truncated Fourier basis on [0, 2 pi),
    ``[1/sqrt(2 pi), cos x/sqrt(pi), sin x/sqrt(pi), cos 2x/sqrt(pi), sin 2x/sqrt(pi), ...]`` truncated at N
    functions (N = 10 ends with cos 5x; the degree is K = N // 2). It *is* the eigen-expansion of eq. 5
    with Z = I: ``int Psi^T Psi = I_N`` and the symmetric kernel ``k(x, s) = Psi(x) Psi(s)^T = 1/(2 pi) +
    (1/pi) sum_k [cos kx cos ks + sin kx sin ks]`` (for odd N the Dirichlet kernel ``1/(2 pi) + (1/pi)
    sum_k cos k(x - s)``) reproduces every psi_i: ``int k(x, s) psi_i(s) ds = psi_i(x)``, eigenvalue 1.

``kind = "bspline"``
    N >= 4 periodic uniform cubic B-splines with knots at ``2 pi j / N``: C2, non-negative and a partition
    of unity. So ``Psi(x) theta`` is a convex combination of the coefficients, and ``lo <= theta_i <= hi``
    for every i implies ``lo <= Psi(x) theta <= hi`` for every x (convex hull property): the projection
    set is a box, and the projection onto it is exact. The basis is not orthonormal, and the paper's
    theory does not need it to be: Theorem 1 and Propositions 1-2 use only that F_d is linear in Theta
    with a known regressor (eqs. 10, 19) and that the projection set is convex and contains the truth.
    In the form of eq. 5 it is the kernel ``k(x, s) = Psi(x) G^{-1} Psi(s)^T`` with the Gram matrix
    ``G = int Psi^T Psi`` (:meth:`PeriodicBasis.gram`, :meth:`PeriodicBasis.reproducing_kernel`): the
    reproducing kernel of the spline space, whose orthonormal eigenfunctions are ``Psi G^{-1/2}`` (Z = I),
    the same space in other coordinates.

The Fourier projection set is the grid constraint of :mod:`smartgym.circle.basis_kernels`: G grid points
with a margin from Bernstein's inequality, which certifies the bound everywhere on the circle. Both sets
are convex inner approximations of ``{theta : lo <= Psi theta <= hi}`` (the box: coefficients may leave
[lo, hi] while the function does not; the grid: by the margin, at most 1.9 % of the harmonic amplitude
with the default G = 8 N). Choose the bounds so that the true a(x), b(x) satisfy them with that slack, or
the truth is outside the set and the estimates cannot converge to it.

In a simulation, evaluate the right-hand side with ``project_update`` applied to the update direction of
each block, and call ``restore_bounds`` on each block after every integrator step; both take a scratch
array of :attr:`PeriodicBasis.projection_work_size` floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from smartgym.circle import basis_kernels as bk
from smartgym.circle.basis_kernels import BSPLINE_BASIS, FOURIER_BASIS, TWO_PI

__all__ = ["BasisFunction", "PeriodicBasis"]

KINDS = {"fourier": FOURIER_BASIS, "bspline": BSPLINE_BASIS}
# Centred B-spline of degree 7 at the integers: int beta3(s) beta3(s - m) ds = beta7(m) (convolution).
_BETA7 = {0: 151.0 / 315.0, 1: 397.0 / 1680.0, 2: 1.0 / 42.0, 3: 1.0 / 5040.0}


def _flat(x) -> tuple[np.ndarray, bool]:
    xs = np.asarray(x, dtype=float)
    return np.ascontiguousarray(xs.reshape(-1)), xs.ndim == 0


@dataclass(frozen=True)
class PeriodicBasis:
    """A basis Psi(x) = [psi_1(x) .. psi_N(x)] of 2 pi-periodic functions (module docstring).

    ``kind`` is "fourier" or "bspline", ``size`` is N. ``projection_grid`` (Fourier only) is the number G of
    grid points of the projection set (:mod:`smartgym.circle.basis_kernels`); 0 means the default 8 N, the
    minimum is 4 N. Kernels: pack with :meth:`pack` (``packed_size`` slots) and give ``project_update`` a
    scratch array of ``projection_work_size`` floats."""

    kind: str
    size: int
    projection_grid: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"controller.basis.kind must be 'fourier' or 'bspline', got {self.kind!r}")
        if isinstance(self.size, bool) or not isinstance(self.size, int | np.integer):
            raise ValueError(f"controller.basis.size must be an integer, got {self.size!r}")
        minimum = 1 if self.kind == "fourier" else 4
        if self.size < minimum:
            raise ValueError(f"controller.basis.size must be >= {minimum} for kind {self.kind!r}, got {self.size}")
        g = self.projection_grid
        if isinstance(g, bool) or not isinstance(g, int | np.integer):
            raise ValueError(f"controller.basis.projection_grid must be an integer, got {g!r}")
        if self.kind == "bspline" and g != 0:
            raise ValueError(
                "controller.basis.projection_grid applies to kind 'fourier' only (B-splines project on a box)"
            )
        if self.kind == "fourier" and g != 0 and g < 4 * self.size:
            minimum = 4 * self.size
            raise ValueError(
                f"controller.basis.projection_grid must be 0 (default 8 * size) or >= 4 * size = {minimum}, got {g}"
            )

    # -- layout ---------------------------------------------------------------------------------------
    @property
    def grid_points(self) -> int:
        """G, the number of Fourier projection grid points (0 for B-splines)."""
        if self.kind != "fourier":
            return 0
        return int(self.projection_grid) or 8 * self.size

    @property
    def degree(self) -> int:
        """Highest harmonic K = N // 2 (Fourier); polynomial degree 3 (B-splines)."""
        return self.size // 2 if self.kind == "fourier" else 3

    @property
    def projection_work_size(self) -> int:
        """Length of the scratch array ``project_update`` needs (kernel ``projection_work_size``)."""
        return int(bk.projection_work_size(self._packed, 0))

    @property
    def packed_size(self) -> int:
        return bk.FOURIER_HEADER + 2 * self.size * self.grid_points if self.kind == "fourier" else bk.BSPLINE_HEADER

    def grid_angles(self) -> np.ndarray:
        """The Fourier projection grid ``x_j = 2 pi j / G``."""
        g = self.grid_points
        return TWO_PI * np.arange(g) / g

    def pack(self) -> np.ndarray:
        """The flat layout the kernels read (see :mod:`smartgym.circle.basis_kernels`); a fresh copy."""
        return self._packed.copy()

    @cached_property
    def _packed(self) -> np.ndarray:
        n = self.size
        if self.kind == "bspline":
            return np.array([BSPLINE_BASIS, n, n / TWO_PI])
        g = self.grid_points
        h = TWO_PI / g
        # Psi(x_j), row by row: 1/sqrt(2 pi), then cos(k x_j)/sqrt(pi), sin(k x_j)/sqrt(pi) for k = 1, 2, ..,
        # at the reduced angle 2 pi (k j mod G) / G, so that equal angles give bit-equal values
        k = (np.arange(1, n) + 1) // 2
        angles = TWO_PI * (np.outer(np.arange(g), k) % g) / g
        trig = np.where(np.arange(1, n) % 2 == 1, np.cos(angles), np.sin(angles))
        table = np.hstack([np.full((g, 1), 1.0 / math.sqrt(TWO_PI)), trig / math.sqrt(math.pi)])
        # the table twice: row by row (Psi(x_j), one grid value is a dot product) and column by column (psi_i
        # on the grid, so that all G grid values are N contiguous multiply-adds, :func:`bk._grid_values`)
        return np.concatenate([[FOURIER_BASIS, n, g, h * h / 8.0], table.ravel(), table.T.ravel()])

    @staticmethod
    def _bounds(lo, hi) -> tuple[float, float]:
        lo, hi = float(lo), float(hi)
        if not lo <= hi:
            raise ValueError(f"bounds must satisfy lo <= hi, got lo = {lo}, hi = {hi}")
        return lo, hi

    def _theta(self, theta) -> np.ndarray:
        th = np.ascontiguousarray(np.asarray(theta, dtype=float).reshape(-1))
        if th.shape != (self.size,):
            raise ValueError(f"theta must have {self.size} coefficients, got shape {np.shape(theta)}")
        return th

    # -- evaluation -----------------------------------------------------------------------------------
    def values_and_slopes(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Psi(x) and dPsi/dx: arrays (len(x), N), or (N,) for a scalar x."""
        xs, scalar = _flat(x)
        n = self.size
        out = np.empty(xs.size * n)
        dout = np.empty(xs.size * n)
        bk.basis_values_many(self._packed, 0, xs, out, dout)
        out, dout = out.reshape(xs.size, n), dout.reshape(xs.size, n)
        return (out[0], dout[0]) if scalar else (out, dout)

    def values(self, x) -> np.ndarray:
        return self.values_and_slopes(x)[0]

    def slopes(self, x) -> np.ndarray:
        return self.values_and_slopes(x)[1]

    def function(self, theta) -> BasisFunction:
        """The function ``Psi(x) theta`` (callable on scalars and arrays, with its derivative)."""
        return BasisFunction(self, self._theta(theta).copy())

    def fit(self, x, y, weights=None) -> np.ndarray:
        """Least-squares coefficients: minimize ``sum_i w_i (Psi(x_i) theta - y_i)^2``."""
        xs, _ = _flat(x)
        ys = np.asarray(y, dtype=float).reshape(-1)
        if ys.shape != xs.shape:
            raise ValueError("fit needs as many values as angles")
        A = self.values(xs).reshape(xs.size, self.size)
        if weights is not None:
            w = np.asarray(weights, dtype=float).reshape(-1)
            if w.shape != xs.shape or np.any(w < 0):
                raise ValueError("fit weights must be non-negative, one per angle")
            sw = np.sqrt(w)
            A, ys = A * sw[:, None], ys * sw
        theta, *_ = np.linalg.lstsq(A, ys, rcond=None)
        return theta

    def gram(self) -> np.ndarray:
        """``G = int_0^{2 pi} Psi^T Psi dx``: I for Fourier; for B-splines ``Delta * beta7`` circulant."""
        n = self.size
        if self.kind == "fourier":
            return np.eye(n)
        delta = TWO_PI / n
        g = np.zeros((n, n))
        for i in range(n):
            for m, w in _BETA7.items():
                for shift in {m, -m}:
                    g[i, (i + shift) % n] += delta * w
        return g

    def reproducing_kernel(self, x, s) -> np.ndarray:
        """The symmetric kernel of eq. 5, ``k(x, s) = Psi(x) G^{-1} Psi(s)^T`` (G = I for Fourier)."""
        px = np.atleast_2d(self.values(x))
        ps = np.atleast_2d(self.values(s))
        return px @ np.linalg.solve(self.gram(), ps.T)

    # -- bounds ---------------------------------------------------------------------------------------
    def min_max(self, theta) -> tuple[float, float]:
        """Exact (min, max) of ``Psi(x) theta`` over the circle.

        A dense grid (max(4096, 64 N) points) brackets every critical point by a sign change of the
        derivative; each is refined by scipy's brentq to ~1e-14 rad, and the extremes are taken over the
        grid values and the refined critical points."""
        from scipy.optimize import brentq

        f = self.function(theta)
        m = max(4096, 64 * self.size)
        x = TWO_PI * np.arange(m) / m
        v, dv = f.value_and_derivative(x)
        lo, hi = float(v.min()), float(v.max())
        nxt = np.roll(dv, -1)
        cells = np.nonzero(((dv < 0) & (nxt >= 0)) | ((dv > 0) & (nxt <= 0)))[0]
        h = TWO_PI / m
        for i in cells:
            a, b = x[i], x[i] + h
            da, db = f.derivative(a), f.derivative(b)  # fresh: at the wrap, x[0] + 2 pi differs from x[0]
            if (da > 0.0 and db > 0.0) or (da < 0.0 and db < 0.0):
                continue
            root = (
                a if da == 0.0 else b if db == 0.0 else brentq(f.derivative, a, b, xtol=1e-15, maxiter=200, disp=False)
            )
            val = f(root)
            lo, hi = min(lo, val), max(hi, val)
        return lo, hi

    def feasible(self, theta, lo: float, hi: float = math.inf, tol: float = 1e-9) -> bool:
        """Whether ``lo - tol <= Psi(x) theta <= hi + tol`` for every x (exact extrema, :meth:`min_max`)."""
        fmin, fmax = self.min_max(theta)
        return fmin >= lo - tol and fmax <= hi + tol

    def slack(self, theta, lo: float, hi: float = math.inf) -> float:
        """Slack of theta in the projection set (>= 0 inside): ``constraint_slack`` of the kernels."""
        lo, hi = self._bounds(lo, hi)
        return float(bk.constraint_slack(self._packed, 0, self._theta(theta), 0, lo, hi))

    def margin(self, theta) -> float:
        """The Fourier grid margin ``m(theta) = (h^2/8) sum_{i>=1} k_i^2 |theta_i| / sqrt(pi)`` (0 for B-splines)."""
        if self.kind != "fourier":
            return 0.0
        th = self._theta(theta)
        k = (np.arange(self.size) + 1) // 2
        h = TWO_PI / self.grid_points
        return float(h * h / 8.0 * np.sum(k[1:] ** 2 * np.abs(th[1:])) / math.sqrt(math.pi))

    def project(self, theta, s, lo: float, hi: float = math.inf) -> np.ndarray:
        """``Proj[s]`` at theta (a copy; the kernel :func:`~smartgym.circle.basis_kernels.project_update`)."""
        lo, hi = self._bounds(lo, hi)
        out = self._theta(s).copy()
        work = np.empty(self.projection_work_size)
        bk.project_update(self._packed, 0, self._theta(theta), 0, out, 0, lo, hi, work, 0, -1)
        return out

    def restore(self, theta, lo: float, hi: float = math.inf) -> tuple[np.ndarray, bool]:
        """(theta moved into the projection set, whether it moved): the kernel ``restore_bounds``."""
        lo, hi = self._bounds(lo, hi)
        out = self._theta(theta).copy()
        work = np.empty(self.projection_work_size)
        changed = bool(bk.restore_bounds(self._packed, 0, out, 0, lo, hi, work, 0, -1))
        return out, changed

    def to_periodic_function(self, theta):
        """The same function as a :class:`~smartgym.circle.PeriodicFunction`.

        Fourier: the series with coefficients scaled by the basis normalization. B-splines: the periodic
        cubic spline interpolating the values at the knots, which is the same function, since periodic
        cubic spline interpolation on given knots is unique and Psi theta is such a spline."""
        from smartgym.circle.periodic import PeriodicFunction

        th = self._theta(theta)
        if self.kind == "fourier":
            sp = math.sqrt(math.pi)
            cos = [th[0] / math.sqrt(TWO_PI), *(th[1::2] / sp)]
            sin = list(th[2::2] / sp)
            return PeriodicFunction.fourier(cos, sin)
        knots = TWO_PI * np.arange(self.size) / self.size
        return PeriodicFunction.table(list(knots), list(self.function(th)(knots)))


@dataclass(frozen=True, eq=False)
class BasisFunction:
    """``Psi(x) theta`` for a fixed theta: call it for values, :meth:`derivative` for d/dx."""

    basis: PeriodicBasis
    theta: np.ndarray

    def value_and_derivative(self, x):
        xs, scalar = _flat(x)
        v = np.empty(xs.size)
        dv = np.empty(xs.size)
        bk.basis_combination_many(self.basis._packed, 0, xs, self.theta, 0, v, dv)
        if scalar:
            return float(v[0]), float(dv[0])
        shape = np.shape(x)
        return v.reshape(shape), dv.reshape(shape)

    def __call__(self, x):
        return self.value_and_derivative(x)[0]

    def derivative(self, x):
        return self.value_and_derivative(x)[1]
