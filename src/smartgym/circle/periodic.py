"""The one type for periodic functions of the machine angle x in [0, 2 pi).

Li & Horowitz (Part I, Sec. II-A and Fig. 2) measure the inertia M(x) of the crank as a table of
(angle, value) pairs; a(x), b(x) of the Hill surface (Part I eq. 4) and the velocity fields V(x) are
smooth functions on the circle. A :class:`PeriodicFunction` is built from a constant, a Fourier series or
such a table (periodic cubic spline, C2 and exactly periodic), evaluates value and derivative, and packs
itself into the flat array the compiled kernels read (:mod:`smartgym.circle.packed`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from smartgym.circle.packed import FOURIER, SPLINE, TWO_PI, periodic_eval_many

__all__ = ["PeriodicFunction"]


@dataclass(frozen=True, eq=False)
class PeriodicFunction:
    """A smooth 2 pi-periodic function, stored in its packed form.

    Build one with :meth:`constant`, :meth:`fourier`, :meth:`table` or :meth:`from_spec`; do not call the
    constructor directly. ``spec`` keeps the scenario form (a number, ``{cos, sin}`` or
    ``{angles, values}``) so that a resolved scenario can be written back exactly.
    """

    packed: np.ndarray
    spec: object = field(default=None)

    # -- construction ------------------------------------------------------------------------------
    @classmethod
    def constant(cls, value: float) -> PeriodicFunction:
        return cls(np.array([FOURIER, 0.0, float(value)]), spec=float(value))

    @classmethod
    def fourier(cls, cos: Sequence[float], sin: Sequence[float] = ()) -> PeriodicFunction:
        """``c0 + sum_k cos[k] cos(k x) + sum_k sin[k-1] sin(k x)``."""
        cos = [float(c) for c in cos] or [0.0]
        sin = [float(s) for s in sin]
        n = max(len(cos) - 1, len(sin))
        c = np.zeros(n + 1)
        s = np.zeros(n)
        c[: len(cos)] = cos
        s[: len(sin)] = sin
        packed = np.concatenate([[FOURIER, n], c, s])
        return cls(packed, spec={"cos": cos, "sin": sin})

    @classmethod
    def table(cls, angles: Sequence[float], values: Sequence[float]) -> PeriodicFunction:
        """Periodic cubic spline through measured (angle, value) pairs, angles in rad, distinct mod 2 pi."""
        from scipy.interpolate import CubicSpline

        ang = np.asarray(angles, float)
        val = np.asarray(values, float)
        if ang.shape != val.shape or ang.ndim != 1 or len(ang) < 3:
            raise ValueError("a table needs the same number (at least 3) of angles and values")
        wrapped = np.mod(ang, TWO_PI)
        order = np.argsort(wrapped)
        wrapped, val = wrapped[order], val[order]
        if np.any(np.diff(wrapped) <= 1e-9) or wrapped[-1] - wrapped[0] >= TWO_PI - 1e-9:
            raise ValueError("table angles must be distinct modulo 2 pi")
        knots = np.concatenate([wrapped, [wrapped[0] + TWO_PI]])
        spline = CubicSpline(knots, np.concatenate([val, [val[0]]]), bc_type="periodic")
        # scipy stores c[m, i] for (x - x_i)^(3 - m); the kernel wants ascending powers.
        coef = spline.c[::-1, :].T.reshape(-1)
        n = len(wrapped)
        packed = np.concatenate([[SPLINE, n], knots, coef])
        return cls(packed, spec={"angles": [float(a) for a in angles], "values": [float(v) for v in values]})

    @classmethod
    def from_spec(cls, spec: object) -> PeriodicFunction:
        """From the scenario form: a number, ``{cos, sin}`` or ``{angles, values}`` (lists of numbers)."""
        if isinstance(spec, PeriodicFunction):
            return spec
        if isinstance(spec, bool):
            raise TypeError("a periodic function is a number, {cos, sin} or {angles, values}, not a boolean")
        if isinstance(spec, int | float):
            return cls.constant(float(spec))
        if isinstance(spec, dict):
            keys = set(spec)
            if keys <= {"cos", "sin"} and "cos" in keys:
                return cls.fourier(spec["cos"], spec.get("sin", ()))
            if keys == {"angles", "values"}:
                return cls.table(spec["angles"], spec["values"])
        raise TypeError(
            "a periodic function is a number, {cos = [...], sin = [...]} or {angles = [...], values = [...]}"
        )

    # -- evaluation --------------------------------------------------------------------------------
    def __call__(self, x):
        return self.value_and_derivative(x)[0]

    def derivative(self, x):
        return self.value_and_derivative(x)[1]

    def value_and_derivative(self, x):
        """Value and d/dx at x (scalar or array)."""
        xs = np.asarray(x, float)
        flat = np.ascontiguousarray(xs.reshape(-1))
        v = np.empty_like(flat)
        dv = np.empty_like(flat)
        periodic_eval_many(self.packed, 0, flat, v, dv)
        if xs.ndim == 0:
            return float(v[0]), float(dv[0])
        return v.reshape(xs.shape), dv.reshape(xs.shape)

    def extrema(self, samples: int = 2048) -> tuple[float, float]:
        """(min, max) over the circle, from a dense grid refined by a local search around each extreme."""
        from scipy.optimize import minimize_scalar

        grid = np.linspace(0.0, TWO_PI, samples, endpoint=False)
        vals = self(grid)
        h = TWO_PI / samples
        lo_i, hi_i = int(np.argmin(vals)), int(np.argmax(vals))
        bounded = {"method": "bounded", "options": {"xatol": 1e-10}}
        lo = minimize_scalar(self, bounds=(grid[lo_i] - h, grid[lo_i] + h), **bounded)
        hi = minimize_scalar(lambda x: -self(x), bounds=(grid[hi_i] - h, grid[hi_i] + h), **bounded)
        out = (min(vals[lo_i], lo.fun), max(vals[hi_i], -hi.fun))
        return float(out[0]), float(out[1])

    def is_constant(self) -> bool:
        return int(self.packed[0]) == FOURIER and int(self.packed[1]) == 0

    def __repr__(self) -> str:
        return f"PeriodicFunction({self.spec!r})"
