"""The damper's compiled force ``F = -c xd``, c at ``up[BODY]`` (layout: :mod:`smartgym.users.base`)."""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.users.base import BODY

#: the damper's code (``up[0]``)
DAMPER = 2


@kernel(inline=True)
def time_part(up, t):
    """A damper's force has no part of time alone."""
    return 0.0


@kernel(inline=True)
def force_given(up, e, ang, xd):
    """``-c xd``."""
    return -up[BODY] * xd
