"""Compiled user force models, read from a packed parameter array ``up``.

Layout: ``up[0]`` kind, ``up[1]`` effort kind, ``up[2:5]`` effort parameters, ``up[5:]`` the model's own
parameters (see each class in :mod:`smartgym.users.models`), then whatever the effort needs beyond its three
slots (a fluctuation's sinusoids, whose offset is ``up[4]``). The same layout serves the Hill surface a
controller *assumes* (effort ignored there).
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import angle, packed_size, periodic_eval

AFFINE_HILL = 0
EXPONENTIAL_HILL = 1
DAMPER = 2
RANDOM = 3
RECORDED = 4
FES_MUSCLE = 5

AFTER_HOLD = 0
AFTER_REPEAT = 1

NO_EFFORT = 0
EFFORT_STEP = 1
EFFORT_DECAY = 2
EFFORT_FLUCTUATING = 3

BODY = 5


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
def effort_factor(up, t):
    """The user's effort multiplier at time t: a step, an exponential decay to a floor (fatigue), or a
    smooth fluctuation around 1 (its sinusoids packed after the body, at ``up[4]``)."""
    kind = int(up[1])
    if kind == EFFORT_STEP:
        return 1.0 if t < up[2] else up[3]
    if kind == EFFORT_DECAY:
        start = up[4]
        if t < start:
            return 1.0
        floor = up[3]
        return floor + (1.0 - floor) * math.exp(-up[2] * (t - start))
    if kind == EFFORT_FLUCTUATING:
        n = int(up[3])
        o = int(up[4])
        f = 0.0
        for i in range(n):
            f += up[o + 2 * n + i] * math.sin(2.0 * math.pi * up[o + i] * t + up[o + n + i])
        return 1.0 + up[2] * f
    return 1.0


@kernel
def user_time_part(up, t):
    """The part of the user's force that depends on time alone: the effort factor of a Hill user, the
    torque of a random or recorded one (0 for a damper). It holds the sinusoids (16 for a fluctuating effort):
    a loop that evaluates the force several times at one instant (RK4's two middle stages, the last stage
    and the next step's first) computes it once (:func:`user_force_given`)."""
    kind = int(up[0])
    if kind == AFFINE_HILL or kind == EXPONENTIAL_HILL:
        return effort_factor(up, t)
    if kind == RANDOM:
        # amplitude * sum_k w_k sin(2 pi f_k t + phi_k) with sum w_k = 1: bounded by the amplitude.
        n = int(up[BODY + 1])
        f = 0.0
        o = BODY + 2
        for i in range(n):
            f += up[o + 2 * n + i] * math.sin(2.0 * math.pi * up[o + i] * t + up[o + n + i])
        return up[BODY] * f
    if kind == RECORDED:
        # [n, after, t_0 .. t_n-1, F_0 .. F_n-1]: linear in between, the first value before t_0; after t_n-1 the
        # last value, or (AFTER_REPEAT) the record again with period t_n-1 - t_0 (models.RecordedUser)
        n = int(up[BODY])
        ts = BODY + 2
        fs = ts + n
        if t >= up[ts + n - 1] and int(up[BODY + 1]) == AFTER_REPEAT:
            period = up[ts + n - 1] - up[ts]
            u = t - up[ts]
            t = up[ts] + (u - period * math.floor(u / period))  # math.fmod, which numba lacks
        if t <= up[ts]:
            return up[fs]
        if t >= up[ts + n - 1]:
            return up[fs + n - 1]
        lo = 0
        hi = n - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if up[ts + mid] <= t:
                lo = mid
            else:
                hi = mid
        w = (t - up[ts + lo]) / (up[ts + hi] - up[ts + lo])
        return (1.0 - w) * up[fs + lo] + w * up[fs + hi]
    if kind == FES_MUSCLE:
        # its effort factor (fatigue); its torque needs the stimulation: see muscle_torque
        return effort_factor(up, t)
    return 0.0


@kernel(inline=True)
def user_force_given(up, e, ang, xd):
    """The user's force at position ``ang = angle(x)``, velocity xd, given ``e = user_time_part(up, t)``."""
    kind = int(up[0])
    if kind == AFFINE_HILL or kind == EXPONENTIAL_HILL:
        return e * hill_force(up, 0, ang, xd)
    if kind == DAMPER:
        return -up[BODY] * xd
    if kind == RANDOM or kind == RECORDED:
        return e
    # a stimulated muscle's torque depends on the stimulation, not on the motion: see muscle_torque
    return math.nan


@kernel(inline=True)
def user_force(up, t, ang, xd):
    """The force (N m) the simulated user applies at time t, position ``ang = angle(x)``, velocity xd."""
    return user_force_given(up, user_time_part(up, t), ang, xd)


@kernel(inline=True)
def time_sinusoids(up):
    """``(n, o)``: the user's time part as n sinusoids ``w_i sin(2 pi f_i t + phi_i)``, frequencies at ``up[o:]``,
    phases at ``up[o + n:]``, weights at ``up[o + 2 n:]`` (a Hill user's fluctuating effort, a random user); n = 0
    when the time part is not made of them (:func:`user_time_part` is then the only way to it)."""
    kind = int(up[0])
    if (kind == AFFINE_HILL or kind == EXPONENTIAL_HILL) and int(up[1]) == EFFORT_FLUCTUATING:
        return int(up[3]), int(up[4])
    if kind == RANDOM:
        return int(up[BODY + 1]), BODY + 2
    return 0, 0


@kernel(inline=True)
def time_part_from_sines(up, n, o, sines):
    """:func:`user_time_part` from the values ``sines[i] = sin(2 pi f_i t + phi_i)`` of :func:`time_sinusoids`:
    the same sum, in the same order."""
    f = 0.0
    for i in range(n):
        f += up[o + 2 * n + i] * sines[i]
    if int(up[0]) == RANDOM:
        return up[BODY] * f
    return 1.0 + up[2] * f


@kernel(inline=True)
def applied_pulse_width(up, command):
    """What the stimulator delivers for a commanded pulse width (us): the command clipped to ``[0,
    pulse_width_max]`` (a pulse width cannot be negative, and the stimulator has a largest one)."""
    if command < 0.0:
        return 0.0
    if command > up[BODY + 1]:
        return up[BODY + 1]
    return command


@kernel(inline=True)
def muscle_torque(up, t, command):
    """Torque (N m) of the stimulated muscle for a commanded pulse width (us), Allen, Stubbs & Dixon eq. 4:
    ``tau_m = b_m u_m`` with the delivered pulse width :func:`applied_pulse_width` and the effectiveness b_m
    times the effort factor (fatigue: b_m falls)."""
    return effort_factor(up, t) * up[BODY] * applied_pulse_width(up, command)
