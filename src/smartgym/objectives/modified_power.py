"""The modified power criterion ``J_rho = F xd^rho`` (Li & Horowitz Part I eq. 5) and its optimum.

For the affine Hill surface ``F = a(x) - b(x) v`` the maximizer is closed form (eq. 6):
``V*(x) = rho/(rho+1) a(x)/b(x)``, ``F*(x) = a(x)/(rho+1)``. For the exponential surface
``F = b exp(-a v)`` of Kapadia et al., ``d/dv [b e^{-a v} v^rho] = 0`` gives ``V* = rho/a`` and
``F* = b e^{-rho}``. Any other Hill surface is solved numerically at each angle by a bounded scalar
search (the criterion is unimodal in v on a Hill surface).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from smartgym.circle import PeriodicFunction
from smartgym.references import ConstantField, PeriodicField, RatioField, VelocityField
from smartgym.users import AffineHillUser, ExponentialHillUser, HillUser


@dataclass(frozen=True)
class ModifiedPower:
    """``J_rho(F, v) = F v^rho`` with rho > 0: rho = 1 is mechanical power; rho > 1 favours speed
    (endurance), rho < 1 favours force (strength) (Part I Sec. II-C)."""

    rho: float = 1.0

    def __call__(self, force, velocity):
        return np.asarray(force) * np.abs(velocity) ** self.rho * np.sign(velocity)

    def optimal_field(self, hill: HillUser, grid: int = 256) -> VelocityField:
        """V*(x) as a velocity field: closed form where eq. 6 applies, numeric otherwise."""
        rho = self.rho
        if isinstance(hill, AffineHillUser):
            return RatioField(rho / (rho + 1.0), hill.a, hill.b)
        if isinstance(hill, ExponentialHillUser):
            return ConstantField(rho / hill.a)
        x = np.linspace(0.0, 2 * math.pi, grid, endpoint=False)
        v = np.array([self.optimal_velocity_numeric(hill, xi) for xi in x])
        return PeriodicField(PeriodicFunction.table(x, v))

    def optimal_force(self, hill: HillUser, x):
        """F*(x) = F_h(x, V*(x)); eq. 6 gives a/(rho+1) for the affine surface."""
        field = self.optimal_field(hill)
        return hill.hill(x, field(x))

    def optimal_velocity_numeric(self, hill: HillUser, x: float) -> float:
        """argmax_v F_h(x, v) v^rho over v > 0 by a bounded search on a bracket found by doubling."""

        def neg_j(v: float) -> float:
            return -float(hill.hill(x, v)) * v**self.rho

        hi = 1.0
        # Expand until past the peak: J falls again, or the force vanishes.
        while hi < 1e6 and (hill.hill(x, hi) > 0 and neg_j(hi) <= neg_j(hi / 2)):
            hi *= 2.0
        res = minimize_scalar(neg_j, bounds=(0.0, hi), method="bounded", options={"xatol": 1e-10})
        return float(res.x)
