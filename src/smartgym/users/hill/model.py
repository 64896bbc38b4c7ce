"""The Hill users' models (Li & Horowitz Part I eqs. 2-4, Fig. 4; Kapadia, Tatlicioglu & Dawson eq. 2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.circle import PeriodicFunction
from smartgym.circle.packed import angle
from smartgym.users.base import User, pack_with_effort
from smartgym.users.effort import Effort
from smartgym.users.hill import kernels as k


class HillUser(User):
    """A user on a Hill surface; ``hill(x, v)`` is F_h without the effort factor."""

    is_hill = True

    def hill(self, x, v):
        """F_h(x, v) without the effort factor, broadcast over arrays x (rad) and v (rad/s)."""
        xs, vs = np.broadcast_arrays(np.asarray(x, float), np.asarray(v, float))
        out = np.empty(xs.size)
        k.hill_force_many(self.pack(), 0, np.ascontiguousarray(xs.ravel()), np.ascontiguousarray(vs.ravel()), out)
        return out.reshape(xs.shape) if xs.ndim else float(out[0])

    def hill_slope(self, x, v):
        p = self.pack()
        return np.vectorize(lambda xi, vi: k.hill_slope(p, 0, angle(xi), vi), otypes=[float])(x, v)

    def without_effort(self) -> HillUser:  # pragma: no cover - overridden
        raise NotImplementedError

    def modified_power_optimum(self, rho: float):
        """V*(x), the maximizer of J_rho = F v^rho on this surface, in closed form as a velocity field; None where
        there is none (:class:`smartgym.objectives.ModifiedPower` then searches ``hill`` numerically)."""
        return None


@dataclass(frozen=True)
class AffineHillUser(HillUser):
    """Part I eq. 4: ``F = a(x) - b(x) xd`` with a > 0 (N m) and b > 0 (N m s/rad) on the circle."""

    a: PeriodicFunction
    b: PeriodicFunction
    effort: Effort | None = None

    def pack(self) -> np.ndarray:
        return pack_with_effort(k.AFFINE_HILL, self.effort, np.concatenate([self.a.packed, self.b.packed]))

    def without_effort(self) -> AffineHillUser:
        return AffineHillUser(self.a, self.b)

    def modified_power_optimum(self, rho: float):
        """Part I eq. 6: d/dv [(a - b v) v^rho] = 0 at V*(x) = rho/(rho+1) a(x)/b(x)."""
        from smartgym.references import RatioField

        return RatioField(rho / (rho + 1.0), self.a, self.b)


@dataclass(frozen=True)
class ExponentialHillUser(HillUser):
    """Kapadia, Tatlicioglu & Dawson eq. 2 (their simulation): ``tau = b exp(-a qd)``.

    ``a`` in s/rad, ``b`` in N m."""

    a: float
    b: float
    effort: Effort | None = None

    def pack(self) -> np.ndarray:
        return pack_with_effort(k.EXPONENTIAL_HILL, self.effort, np.array([self.a, self.b]))

    def without_effort(self) -> ExponentialHillUser:
        return ExponentialHillUser(self.a, self.b)

    def modified_power_optimum(self, rho: float):
        """d/dv [b e^{-a v} v^rho] = b e^{-a v} v^(rho-1) (rho - a v) = 0 at V* = rho/a, the same at every angle."""
        from smartgym.references import ConstantField

        return ConstantField(rho / self.a)
