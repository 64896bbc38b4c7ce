"""Compiled elbow dynamics (Allen, Stubbs & Dixon eqs. 1-5), read from a packed parameter array ``mp``.

Layout: the actuator port's slots of every machine (:data:`smartgym.machines.kernels.PORT_SIZE`: ``mp[0]`` kind,
:data:`ELBOW`; ``mp[1]`` motor torque limit, N m, ``inf`` when none; the continuous tank), so that
:func:`smartgym.machines.kernels.saturate_torque` and the passivity layer apply as to a crank; then
:data:`J_`, :data:`MGL`, :data:`THETA0`, :data:`K_E1`, :data:`K_E2`, :data:`B_V`, :data:`B_D`,
:data:`MOTOR_GAIN`.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.machines.kernels import PORT_SIZE

ELBOW = 2
J_, MGL, THETA0, K_E1, K_E2, B_V, B_D, MOTOR_GAIN = range(PORT_SIZE, PORT_SIZE + 8)
ELBOW_SIZE = PORT_SIZE + 8


@kernel(inline=True)
def elbow_acceleration(mp, q, qd, muscle_torque, motor_torque):
    """qdd from eq. 1 with eqs. 2-4: ``J qdd + mgl cos(q - theta0) + k_e1 (q - k_e2) + (b_v + b_d) qd
    = tau_m + tau_e`` (the muscle's torque tau_m = b_m u_m and the motor's tau_e = b_e u_e)."""
    passive = mp[MGL] * math.cos(q - mp[THETA0]) + mp[K_E1] * (q - mp[K_E2]) + (mp[B_V] + mp[B_D]) * qd
    return (muscle_torque + motor_torque - passive) / mp[J_]


@kernel
def elbow_dissipation(mp, qd):
    """Power dissipated by the tissue's and the machine's viscosity, (b_v + b_d) qd^2 (W; eq. 3)."""
    return (mp[B_V] + mp[B_D]) * qd * qd


@kernel
def elbow_stored_energy(mp, q, qd):
    """Energy stored in the arm and the machine (J): kinetic 1/2 J qd^2, gravitational mgl (1 + sin(q -
    theta0)) (whose gradient is eq. 2's G; the 1 makes it non-negative) and elastic 1/2 k_e1 (q - k_e2)^2
    (eq. 3's P). Its rate is the muscle's and the motor's power minus :func:`elbow_dissipation`."""
    kinetic = 0.5 * mp[J_] * qd * qd
    gravity = mp[MGL] * (1.0 + math.sin(q - mp[THETA0]))
    elastic = 0.5 * mp[K_E1] * (q - mp[K_E2]) ** 2
    return kinetic + gravity + elastic
