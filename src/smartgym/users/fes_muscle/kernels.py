"""The stimulated muscle's compiled torque (Allen, Stubbs & Dixon eq. 4), body ``[b_m, pulse_width_max]`` (layout:
:mod:`smartgym.users.base`), its fatigue the effort of the head (:mod:`smartgym.users.effort`)."""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.users.base import BODY
from smartgym.users.effort import effort_factor

#: the stimulated muscle's code (``up[0]``)
FES_MUSCLE = 5


@kernel(inline=True)
def time_part(up, t):
    """Its effort factor (fatigue); its torque needs the stimulation: see :func:`muscle_torque`."""
    return effort_factor(up, t)


@kernel(inline=True)
def force_given(up, e, ang, xd):
    """Not defined: a stimulated muscle's torque depends on the stimulation, not on the motion."""
    return math.nan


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
