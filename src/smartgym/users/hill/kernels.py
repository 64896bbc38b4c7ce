"""The Hill users' compiled force (Li & Horowitz Part I eqs. 2-4; Kapadia, Tatlicioglu & Dawson eq. 2), read from
the packed array at offset o (layout: :mod:`smartgym.users.base`; body ``[a(x) packed, b(x) packed]`` for the
affine surface, ``[a, b]`` for the exponential law)."""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import angle, packed_size, periodic_eval
from smartgym.users.base import BODY
from smartgym.users.effort import effort_factor

#: the codes (``up[0]``) of the two Hill kinds
AFFINE_HILL = 0
EXPONENTIAL_HILL = 1


@kernel
def hill_force(up, o, ang, v):
    """F_h(x, v) of the Hill user packed at offset o, without its effort factor (Part I eqs. 2-4;
    Kapadia et al. eq. 2)."""
    kind = int(up[o])
    body = o + BODY
    if kind == AFFINE_HILL:
        a, _ = periodic_eval(up, body, ang)
        b, _ = periodic_eval(up, body + packed_size(up, body), ang)
        return a - b * v
    if kind == EXPONENTIAL_HILL:
        return up[body + 1] * math.exp(-up[body] * v)
    return math.nan


@kernel
def hill_slope(up, o, ang, v):
    """dF_h/dv, non-positive for a Hill surface (Part I Assumption 1.1)."""
    kind = int(up[o])
    body = o + BODY
    if kind == AFFINE_HILL:
        b, _ = periodic_eval(up, body + packed_size(up, body), ang)
        return -b
    if kind == EXPONENTIAL_HILL:
        return -up[body] * up[body + 1] * math.exp(-up[body] * v)
    return math.nan


@kernel
def hill_force_many(up, o, xs, vs, out):
    """:func:`hill_force` at every pair (xs[i], vs[i]) (one compiled call, for grids and figures)."""
    for i in range(xs.shape[0]):
        out[i] = hill_force(up, o, angle(xs[i]), vs[i])


@kernel(inline=True)
def time_part(up, t):
    """A Hill user's force's part of time alone: its effort factor (Part I Sec. II-B)."""
    return effort_factor(up, t)


@kernel(inline=True)
def force_given(up, e, ang, xd):
    """The force ``e F_h(x, xd)`` for the effort factor e at that instant."""
    return e * hill_force(up, 0, ang, xd)
