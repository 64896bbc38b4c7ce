"""The modified power criterion ``J_rho = F xd^rho`` (Li & Horowitz Part I eq. 5) and its optimum.

What the objective needs of a user is its force-velocity relation, :class:`ForceVelocity`: ``hill(x, v)``, the
force F_h(x, v) (N m) at an angle and a velocity, non-increasing in v. A model whose surface has the maximizer in
closed form gives it as ``modified_power_optimum(rho)`` (the Hill users of :mod:`smartgym.users.hill`: the affine
surface ``F = a(x) - b(x) v`` of Part I eq. 4 has ``V*(x) = rho/(rho+1) a(x)/b(x)``, eq. 6; the exponential
``F = b exp(-a v)`` of Kapadia et al. has ``V* = rho/a``). Any other surface is solved numerically at each angle by
a bounded scalar search (the criterion is unimodal in v on a Hill surface).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.optimize import minimize_scalar

from smartgym.circle import PeriodicFunction
from smartgym.references import PeriodicField, VelocityField


@runtime_checkable
class ForceVelocity(Protocol):
    """What :class:`ModifiedPower` needs of a user: its force-velocity relation F_h(x, v) in N m, broadcast over
    arrays x (rad) and v (rad/s), non-increasing in v. Optionally ``modified_power_optimum(rho)``: V* in closed
    form as a :class:`~smartgym.references.VelocityField` (None: none known)."""

    def hill(self, x, v): ...


@dataclass(frozen=True)
class ModifiedPower:
    """``J_rho(F, v) = F v^rho`` with rho > 0: rho = 1 is mechanical power; rho > 1 favours speed
    (endurance), rho < 1 favours force (strength) (Part I Sec. II-C)."""

    rho: float = 1.0

    def __call__(self, force, velocity):
        return np.asarray(force) * np.abs(velocity) ** self.rho * np.sign(velocity)

    def optimal_field(self, hill: ForceVelocity, grid: int = 256) -> VelocityField:
        """V*(x) as a velocity field: the user's closed form where it has one (eq. 6 for the affine surface),
        numeric otherwise."""
        closed = getattr(hill, "modified_power_optimum", None)
        field = closed(self.rho) if closed is not None else None
        if field is not None:
            return field
        x = np.linspace(0.0, 2 * math.pi, grid, endpoint=False)
        v = np.array([self.optimal_velocity_numeric(hill, xi) for xi in x])
        return PeriodicField(PeriodicFunction.table(x, v))

    def optimal_force(self, hill: ForceVelocity, x):
        """F*(x) = F_h(x, V*(x)); eq. 6 gives a/(rho+1) for the affine surface."""
        field = self.optimal_field(hill)
        return hill.hill(x, field(x))

    def optimal_velocity_numeric(self, hill: ForceVelocity, x: float) -> float:
        """argmax_v F_h(x, v) v^rho over v > 0 by a bounded search on a bracket found by doubling."""

        def neg_j(v: float) -> float:
            return -float(hill.hill(x, v)) * v**self.rho

        hi = 1.0
        # Expand until past the peak: J falls again, or the force vanishes.
        while hi < 1e6 and (hill.hill(x, hi) > 0 and neg_j(hi) <= neg_j(hi / 2)):
            hi *= 2.0
        res = minimize_scalar(neg_j, bounds=(0.0, hi), method="bounded", options={"xatol": 1e-10})
        return float(res.x)
