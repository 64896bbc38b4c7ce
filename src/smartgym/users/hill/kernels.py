"""The Hill users' compiled force (Li & Horowitz Part I eqs. 2-4; Kapadia, Tatlicioglu & Dawson eq. 2; Hill 1938
with Thelen 2003's lengthening branch), read from the packed array at offset o (layout: :mod:`smartgym.users.base`;
body ``[a(x) packed, b(x) packed]`` for the affine surface and for the exponential law whose a or b varies with x,
``[a, b]`` for the exponential law with constants, ``[k, v_max, F_len, F0(x) packed]`` for the hyperbola,
``[n, size, velocities, rows]`` for a measured isokinetic table)."""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import angle, packed_size, periodic_eval
from smartgym.references.kernels import reference_eval
from smartgym.users.base import BODY
from smartgym.users.effort import effort_factor

#: the codes (``up[0]``) of the Hill kinds: the affine surface, the exponential law with constant a, b (its packing
#: of before issue 16, kept so that its records stay bit-identical) and with a(x), b(x), the hyperbola
AFFINE_HILL = 0
EXPONENTIAL_HILL = 1
EXPONENTIAL_FIELD = 12
HYPERBOLIC_HILL = 13
ISOKINETIC_TABLE = 14


@kernel(inline=True)
def is_hill_code(code):
    """Whether ``code`` is one of the Hill kinds of this folder (the dispatch's test: one place)."""
    return (
        code == AFFINE_HILL
        or code == EXPONENTIAL_HILL
        or code == EXPONENTIAL_FIELD
        or code == HYPERBOLIC_HILL
        or code == ISOKINETIC_TABLE
    )


@kernel(inline=True)
def table_force_slope(up, body, ang, v):
    """``(F, dF/dv)`` of a measured isokinetic table packed at ``body``: ``[n, size, v_0 .. v_(n-1), row_0 ..
    row_(n-1)]``, row j the periodic spline (``size`` slots) of the torques measured at velocity v_j. Linear in
    velocity between the measured velocities; below v_0 the slowest row held; beyond v_(n-1) the last segment's
    slope continued down to zero torque, then 0 (:class:`smartgym.users.hill.model.IsokineticTableUser`)."""
    n = int(up[body])
    size = int(up[body + 1])
    vo = body + 2
    ro = vo + n
    if v <= up[vo]:
        f, _ = periodic_eval(up, ro, ang)
        return f, 0.0
    j = 0
    while j < n - 2 and v > up[vo + j + 1]:
        j += 1
    v0 = up[vo + j]
    f0, _ = periodic_eval(up, ro + j * size, ang)
    f1, _ = periodic_eval(up, ro + (j + 1) * size, ang)
    s = (f1 - f0) / (up[vo + j + 1] - v0)
    f = f0 + s * (v - v0)
    if f <= 0.0:
        return 0.0, 0.0
    return f, s


@kernel(inline=True)
def hyperbolic_shape(k, flen, u):
    """``(g, dg/du)``: the force over F0 at the normalized shortening velocity ``u = v / v_max`` (module
    :mod:`smartgym.users.hill.model`, :class:`HyperbolicHillUser`): Hill 1938's hyperbola ``g = k (1 - u) / (k +
    u)`` for 0 <= u < 1, 0 from u = 1 on (a muscle does not push back: Thelen 2003, f_V = 0 there), Thelen 2003's
    lengthening branch ``g = (1 + c F_len) / (1 + c)``, ``c = -u (2 + 2/k) / (F_len - 1)``, for u < 0."""
    if u >= 1.0:
        return 0.0, 0.0
    if u >= 0.0:
        d = k + u
        return k * (1.0 - u) / d, -k * (1.0 + k) / (d * d)
    g1 = 2.0 + 2.0 / k
    c = -u * g1 / (flen - 1.0)
    return (1.0 + c * flen) / (1.0 + c), -g1 / ((1.0 + c) * (1.0 + c))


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
    if kind == EXPONENTIAL_FIELD:
        a, _ = periodic_eval(up, body, ang)
        b, _ = periodic_eval(up, body + packed_size(up, body), ang)
        return b * math.exp(-a * v)
    if kind == HYPERBOLIC_HILL:
        f0, _ = periodic_eval(up, body + 3, ang)
        g, _ = hyperbolic_shape(up[body], up[body + 2], v / up[body + 1])
        return f0 * g
    if kind == ISOKINETIC_TABLE:
        f, _ = table_force_slope(up, body, ang, v)
        return f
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
    if kind == EXPONENTIAL_FIELD:
        a, _ = periodic_eval(up, body, ang)
        b, _ = periodic_eval(up, body + packed_size(up, body), ang)
        return -a * b * math.exp(-a * v)
    if kind == HYPERBOLIC_HILL:
        f0, _ = periodic_eval(up, body + 3, ang)
        vmax = up[body + 1]
        _, dg = hyperbolic_shape(up[body], up[body + 2], v / vmax)
        return f0 * dg / vmax
    if kind == ISOKINETIC_TABLE:
        _, s = table_force_slope(up, body, ang, v)
        return s
    return math.nan


@kernel
def hill_force_many(up, o, xs, vs, out):
    """:func:`hill_force` at every pair (xs[i], vs[i]) (one compiled call, for grids and figures)."""
    for i in range(xs.shape[0]):
        out[i] = hill_force(up, o, angle(xs[i]), vs[i])


@kernel
def power_along_many(up, rp, xs, out):
    """``F_h(x, V(x)) V(x)`` at every angle of xs: the power of the Hill surface packed in ``up`` (without its effort
    factor) at the velocity field packed in ``rp`` (a reference, :mod:`smartgym.references.kernels`, at t = 0), one
    angle per sample for both: a user's best power along their V* field (the study's power gap,
    :func:`smartgym.studies.metrics.power_gap`)."""
    for i in range(xs.shape[0]):
        ang = angle(xs[i])
        v = reference_eval(rp, 0, 0.0, ang)[0]
        out[i] = hill_force(up, 0, ang, v) * v


@kernel(inline=True)
def time_part(up, t):
    """A Hill user's force's part of time alone: its effort factor (Part I Sec. II-B)."""
    return effort_factor(up, t)


@kernel(inline=True)
def force_given(up, e, ang, xd):
    """The force ``e F_h(x, xd)`` for the effort factor e at that instant."""
    return e * hill_force(up, 0, ang, xd)
