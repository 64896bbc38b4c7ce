"""Compiled isokinetic control: a PI velocity loop that resists, with a torque limit and anti-windup.

An isokinetic dynamometer (Biodex, Cybex, Humac in their isokinetic concentric mode) lets the limb accelerate
freely up to a set speed V_c and then resists it with whatever torque holds it there: the user's effort sets the
torque, the machine sets the speed. The law, with ``e = xd - V_c``, ``u = K_p e + K_i int e``:

    ``T = -min(max(u, 0), T_max)`` while ``xd > 0``, ``T = 0`` otherwise,

so ``T xd <= 0`` always: the loop only ever takes energy from the user (it is passive by construction, not by
a layer), and a user slower than V_c moves freely. ``int e`` is integrated only while that changes the torque
(conditional integration: not while ``u`` is at ``T_max`` and e > 0 would push it further, nor while u <= 0 and
e < 0), so that a saturated or idle spell does not wind it up.

At a constant inertia J and a user ``F = a - b v`` whose torque at V_c is within the limit, ``0 < a - b V_c <
T_max``, the equilibrium is ``xd = V_c``, ``T = -(a - b V_c)``, ``int e = (a - b V_c)/K_i`` (the integral's
action makes the error go to zero); with ``a - b V_c > T_max`` the machine is too weak to hold V_c and the user
settles where ``a - b v = T_max``.

Parameter layout ``cp``: see the header indices below. Continuous state ``y[o:]``: ``[int e]``.
"""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.engine.closed_loop import _plant_rhs, continuous_steps, sampled_steps
from smartgym.engine.period import crank_period, no_applied
from smartgym.engine.plant import closed_loop_rhs
from smartgym.users.kernels import user_force

ISOKINETIC = 5.0
KIND, VC, KP, KI, TMAX = range(5)
HEADER = 5
S_IE = 0
N_STATE = 1

#: columns the law records besides the standard four (e1 = xd - V_c, named as in the other controllers)
OWN_COLUMNS = ("e1", "velocity_error_integral", "resisting_torque")


@kernel(inline=True)
def isokinetic_control(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """The PI loop above: the engine's ``law``. Reads neither the user's force nor a discrete state."""
    vc = cp[VC]
    tmax = cp[TMAX]
    e = xd - vc
    z = y[o + S_IE]
    u = cp[KP] * e + cp[KI] * z
    resist = u if u > 0.0 else 0.0
    if resist > tmax:
        resist = tmax
    torque = -resist if xd > 0.0 else 0.0
    winding = (u >= tmax and e > 0.0) or (u <= 0.0 and e < 0.0)
    dy[o + S_IE] = 0.0 if winding else e
    out[0] = torque
    out[1] = vc
    out[2] = -torque * xd  # what the loop takes from the machine: >= 0
    out[3] = 0.0
    if full:
        out[4] = e
        out[5] = z
        out[6] = -torque


@kernel
def isokinetic_rhs(t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop with this law (the engine's ``rhs``)."""
    return closed_loop_rhs(isokinetic_control, user_force, t, y, dy, mp, up, cp, q, out, full)


@kernel
def isokinetic_update(cp, q, t, y, o, out, x, xd):
    """No discrete update: the loop's only state is its integral."""


# -- the engine's loops for this family (smartgym.engine.closed_loop): compiled with its kernels, cached --
@kernel
def isokinetic_continuous(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The continuous closed loop of this family (:func:`~smartgym.engine.closed_loop.continuous_steps`)."""
    continuous_steps(isokinetic_rhs, isokinetic_update, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io,
                     final)  # fmt: skip


@kernel
def isokinetic_sampled(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The sampled-data loop of this family (:func:`~smartgym.engine.closed_loop.sampled_steps`)."""
    sampled_steps(isokinetic_control, isokinetic_update, no_applied, user_force, _plant_rhs,
                  k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)  # fmt: skip


@kernel
def isokinetic_period(phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """One control period of this family on a measurement (:func:`~smartgym.engine.period.crank_period`), for
    :class:`smartgym.runtime.Runtime`."""
    return crank_period(isokinetic_control, isokinetic_update, no_applied,
                        phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc)  # fmt: skip
