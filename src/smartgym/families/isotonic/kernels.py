"""Compiled isotonic load: a constant torque resisting the motion, as a weight stack or a braked ergometer.

The law is ``T = -T_0 sat(xd / v_eps)`` (``sat`` clips to [-1, 1]): the constant resisting torque T_0 at any
speed above ``v_eps``, and a linear (viscous) zone below it, which keeps the closed loop Lipschitz at rest
where a pure ``-T_0 sign(xd)`` would chatter. ``T xd <= 0`` at every state, so the load only dissipates:
passive by construction. It reads neither the force nor a reference.

At a constant inertia and a user ``F = a - b v`` stronger than the load (``a > T_0``), the speed settles on
the Hill surface at that torque, ``F(v) = T_0``: ``v* = (a - T_0)/b`` (when that is above v_eps).

Parameter layout ``cp``: ``[kind, T_0, v_eps]``. No continuous state.
"""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.engine.closed_loop import _plant_rhs, continuous_steps, sampled_steps
from smartgym.engine.period import crank_period, no_applied
from smartgym.engine.plant import closed_loop_rhs
from smartgym.users.kernels import user_force

ISOTONIC = 6.0
KIND, T0, VEPS = range(3)
HEADER = 3
N_STATE = 0
OWN_COLUMNS: tuple[str, ...] = ()


@kernel(inline=True)
def isotonic_control(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """The load above: the engine's ``law``. ``out[1]``, the desired velocity, is the measured one: an isotonic
    load imposes a torque, not a velocity."""
    s = xd / cp[VEPS]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    torque = -cp[T0] * s
    out[0] = torque
    out[1] = xd
    out[2] = -torque * xd
    out[3] = 0.0


@kernel
def isotonic_rhs(t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop with this law (the engine's ``rhs``)."""
    return closed_loop_rhs(isotonic_control, user_force, t, y, dy, mp, up, cp, q, out, full)


@kernel
def isotonic_update(cp, q, t, y, o, out, x, xd):
    """No discrete update."""


# -- the engine's loops for this family (smartgym.engine.closed_loop): compiled with its kernels, cached --
@kernel
def isotonic_continuous(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The continuous closed loop of this family (:func:`~smartgym.engine.closed_loop.continuous_steps`)."""
    continuous_steps(isotonic_rhs, isotonic_update, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)


@kernel
def isotonic_sampled(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The sampled-data loop of this family (:func:`~smartgym.engine.closed_loop.sampled_steps`)."""
    sampled_steps(isotonic_control, isotonic_update, no_applied, user_force, _plant_rhs,
                  k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)  # fmt: skip


@kernel
def isotonic_period(phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """One control period of this family on a measurement (:func:`~smartgym.engine.period.crank_period`), for
    :class:`smartgym.runtime.Runtime`."""
    return crank_period(
        isotonic_control, isotonic_update, no_applied, phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc
    )
