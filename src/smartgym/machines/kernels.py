"""Compiled machine dynamics, read from a packed parameter array ``mp``.

Layout: ``mp[0]`` kind, ``mp[1]`` actuator torque limit (N m, ``inf`` when none), ``mp[2:]`` the packed
inertia function M(x) (:mod:`smartgym.circle.packed`). A constant-inertia machine packs a constant M.
"""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.circle.packed import periodic_eval

ROTARY = 0
CONSTANT_INERTIA = 1
INERTIA_OFFSET = 2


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
    """Clip the commanded torque to the actuator limit mp[1]."""
    lim = mp[1]
    if torque > lim:
        return lim
    if torque < -lim:
        return -lim
    return torque
