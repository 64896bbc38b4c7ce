"""The recorded user's compiled force: body ``[n, after, t_0 .. t_n-1, F_0 .. F_n-1]`` (layout:
:mod:`smartgym.users.base`), linear in between, the first value before t_0; after t_n-1 the last value, or
(AFTER_REPEAT) the record again with period t_n-1 - t_0 (:class:`~smartgym.users.recorded.model.RecordedUser`)."""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.users.base import BODY

#: the recorded user's code (``up[0]``)
RECORDED = 4

AFTER_HOLD = 0
AFTER_REPEAT = 1


@kernel(inline=True)
def time_part(up, t):
    """The recorded force at time t."""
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


@kernel(inline=True)
def force_given(up, e, ang, xd):
    """The force is its time part."""
    return e
