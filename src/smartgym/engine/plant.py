"""The plant side of every closed-loop right-hand side: the machine under the user's force and the
actuator's torque, and the energy ledger (machine kinetic energy, user's and motor's work, controller's
dissipation), all integrated with the state.

State ``y = [x, xd, W_user, W_motor, E_diss, z...]``; the controller owns ``z = y[N_PLANT:]``.
"""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.circle.packed import angle
from smartgym.engine.safety import tank_torque
from smartgym.machines.kernels import machine_acceleration, saturate_torque

N_PLANT = 5  # x, xd, W_user, W_motor, E_diss


@kernel(inline=True)
def port_torque(mp, command, xd, w_motor, stored):
    """The torque the actuator port applies in the continuous mode for the law's ``command``: saturated, then
    scaled by the passivity layer when it is on (:func:`smartgym.engine.safety.tank_torque`, which books the
    applied torque, so saturation comes first). ``w_motor`` is the ledger's ``int T xd`` at this state,
    ``stored`` the law's stored energy."""
    return tank_torque(mp, saturate_torque(mp, command), xd, w_motor, stored)


@kernel(inline=True)
def plant_derivatives(mp, ang, xd, force, out, dy, w_motor):
    """d/dt of the plant and ledger states given the user's force and the law's outputs ``out``
    (``out[0]`` commanded torque, ``out[2]`` dissipated power, ``out[3]`` stored energy) at a state whose motor
    work is ``w_motor``; returns the applied torque (:func:`port_torque`)."""
    torque = port_torque(mp, out[0], xd, w_motor, out[3])
    dy[0] = xd
    dy[1] = machine_acceleration(mp, ang, xd, force, torque)
    dy[2] = force * xd
    dy[3] = torque * xd
    dy[4] = out[2]
    return torque


@kernel(inline=True)
def closed_loop_rhs(law, user, t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop (the engine's ``rhs``) with a family's ``law`` and a ``user(up, t, ang, xd) ->
    force`` (the built-in :func:`smartgym.users.kernels.user_force`, or a plug-in's,
    :mod:`smartgym.users.plugin.loader`): the user's force at the state, the law (which reads it as its
    measurement), the plant and the ledger. Returns (force, applied torque)."""
    ang = angle(y[0])
    xd = y[1]
    force = user(up, t, ang, xd)
    law(cp, q, t, ang, xd, force, y, dy, N_PLANT, out, full)
    return force, plant_derivatives(mp, ang, xd, force, out, dy, y[3])


@kernel(inline=True)
def closed_loop_stage_rhs(law, user_given, st, h, t, e, y, base, dy, mp, up, cp, q, out, full):
    """:func:`closed_loop_rhs` for :func:`smartgym.engine.closed_loop.split_steps`: the law also gets the RK4
    stage ``st``, the step h and the step's initial state ``base``; the user's time part at t is given
    (``e = user_time(up, t)``, computed once per instant by the loop) to ``user_given(up, e, ang, xd)`` (the
    built-in :func:`smartgym.users.kernels.user_force_given`)."""
    ang = angle(y[0])
    xd = y[1]
    force = user_given(up, e, ang, xd)
    law(cp, q, t, ang, xd, force, y, base, st, h, dy, N_PLANT, out, full)
    return force, plant_derivatives(mp, ang, xd, force, out, dy, y[3])
