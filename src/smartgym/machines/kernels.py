"""Compiled machine dynamics, read from a packed parameter array ``mp``.

Layout: the actuator port's :data:`PORT_SIZE` slots, shared by every machine (the elbow's too): ``mp[0]`` kind,
``mp[1]`` actuator torque limit (N m, ``inf`` when none), ``mp[2:6]`` the continuous energy tank of
:func:`smartgym.engine.safety.tank_torque` (initial energy, ``inf`` when the layer is off; threshold; the spans
of its ramp and its band); then, from :data:`INERTIA_OFFSET`, the packed inertia function M(x)
(:mod:`smartgym.circle.packed`). A constant-inertia machine packs a constant M.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import periodic_eval

ROTARY = 0
CONSTANT_INERTIA = 1
KIND, TORQUE_LIMIT, TANK_ENERGY, TANK_THRESHOLD, TANK_SPAN, TANK_BAND = range(6)
PORT_SIZE = 6
INERTIA_OFFSET = PORT_SIZE


def port(kind_code: float, torque_limit: float) -> list[float]:
    """The actuator port's slots of a machine's packed parameters: its kind and torque limit, the continuous
    tank off (the simulator turns it on for a run that asks for it)."""
    return [kind_code, torque_limit, math.inf, 0.0, 0.0, 0.0]


@kernel(inline=True)
def machine_acceleration(mp, ang, xd, force, torque):
    """xdd from Part I eq. 1, M xdd + C xd^2 = F + T, with C = M'/2 (the paper's dM/dx = 2C)."""
    m, dm = periodic_eval(mp, INERTIA_OFFSET, ang)
    # The reciprocal depends on x alone: computed apart, the division leaves the chain through xd.
    inv_m = 1.0 / m
    return (force + torque - 0.5 * dm * xd * xd) * inv_m


@kernel
def machine_kinetic_energy(mp, ang, xd):
    """1/2 M(x) xd^2 (J), the machine's part of Part I eq. 11."""
    m, _ = periodic_eval(mp, INERTIA_OFFSET, ang)
    return 0.5 * m * xd * xd


@kernel
def saturate_torque(mp, torque):
    """Clip the commanded torque to the actuator limit mp[TORQUE_LIMIT]."""
    lim = mp[TORQUE_LIMIT]
    if torque > lim:
        return lim
    if torque < -lim:
        return -lim
    return torque
