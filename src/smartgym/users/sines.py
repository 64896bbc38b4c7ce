"""Sums of sinusoids ``sum_i w_i sin(2 pi f_i t + phi_i)`` packed in ``up`` (frequencies at ``up[o:]``, phases at
``up[o + n:]``, weights at ``up[o + 2 n:]``): a fluctuating effort's and a random user's, in one order of addition."""

from __future__ import annotations

import math

from smartgym._jit import kernel


@kernel(inline=True)
def sine_sum(up, o, n, t):
    """``sum_i w_i sin(2 pi f_i t + phi_i)`` of the n sinusoids at offset o, at time t."""
    f = 0.0
    for i in range(n):
        f += up[o + 2 * n + i] * math.sin(2.0 * math.pi * up[o + i] * t + up[o + n + i])
    return f


@kernel(inline=True)
def sine_sum_given(up, o, n, sines):
    """:func:`sine_sum` from the values ``sines[i] = sin(2 pi f_i t + phi_i)``: the same sum, in the same order."""
    f = 0.0
    for i in range(n):
        f += up[o + 2 * n + i] * sines[i]
    return f
