"""The random user's compiled force: ``amplitude * sum_k w_k sin(2 pi f_k t + phi_k)`` with ``sum w_k = 1``,
bounded by the amplitude. Body ``[amplitude, n, frequencies, phases, weights]`` (layout:
:mod:`smartgym.users.base`)."""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.users.base import BODY
from smartgym.users.sines import sine_sum, sine_sum_given

#: the random user's code (``up[0]``)
RANDOM = 3
#: where its sinusoids start
SINES = BODY + 2


@kernel(inline=True)
def time_part(up, t):
    """The force, a function of time alone."""
    return up[BODY] * sine_sum(up, SINES, int(up[BODY + 1]), t)


@kernel(inline=True)
def sinusoids(up):
    """``(n, o)`` of its sinusoids (:mod:`smartgym.users.sines`)."""
    return int(up[BODY + 1]), SINES


@kernel(inline=True)
def time_part_from_sines(up, n, o, sines):
    """:func:`time_part` from its sinusoids' values."""
    return up[BODY] * sine_sum_given(up, o, n, sines)


@kernel(inline=True)
def force_given(up, e, ang, xd):
    """The force is its time part."""
    return e
