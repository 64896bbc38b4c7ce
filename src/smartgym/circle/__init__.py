"""Functions on the circle S^1: the inertia M(x), the Hill parameters a(x), b(x) and velocity fields."""

from smartgym.circle.basis import PeriodicBasis
from smartgym.circle.periodic import PeriodicFunction

__all__ = ["PeriodicBasis", "PeriodicFunction"]
