"""Compiled PVFC and dynamic damping control laws (Li & Horowitz Part I, eqs. 8-35).

Parameter layout ``cp``: ``[kind, M2, Ebar, gamma, ref_offset, hill_offset, machine_offset, 1/(2 Ebar)]``
(the reciprocal packed once: it multiplies three terms of every evaluation) followed by
the packed reference field, the packed Hill surface the controller *assumes* (dynamic damping only) and
the packed machine model the controller *assumes*. The controller never reads the simulated truth.

Controller state ``z = [v2]``, the fictitious flywheel velocity (eq. 8). Outputs ``out``:
``[T, V_d, dissipated power, stored energy, v2, ||e||_Ma, e1, V_d2, D11, D12, D22]``.

Every quantity is a scalar, written out from the 2x2 matrices of the paper, so that the kernel allocates
nothing. With ``v_a = (xd, v2)``, the desired augmented field ``V_a = (V, V2)`` (eq. 12), momenta
``p_a = M_a v_a`` (eq. 15) and ``P_a = M_a V_a`` (eq. 16):

- eq. 14:  ``V2 = sqrt((2 Ebar - M V^2) / M2)``; its partials follow by the chain rule.
- eq. 17-18: ``w = Delta_a + S_a = ((M V_x + C V) xd + M V_t,  M2 (V2_x xd + V2_t))``.
- eq. 20: ``G = (w P^T - P w^T) / (2 Ebar)`` is skew: only ``G12 = (w1 P2 - P1 w2) / (2 Ebar)``.
- eq. 21: ``R = P p^T - p P^T`` is skew: ``R12 = P1 p2 - p1 P2``.
- eq. 19: ``T_a1 = (G + gamma R) v_a = ((G12 + gamma R12) v2, -(G12 + gamma R12) xd)``.
- eq. 32: ``B = F_d/(2 Ebar) [[M V, M2 V2], [-M2 V2, M2 V]]``, ``F_d = F_h(x, V)`` of the assumed surface.
- eq. 35: ``(T, M2 v2dot) = -D v_a`` with ``D = -G - gamma R + B`` (eq. 34), so
  ``D11 = B11``, ``D22 = B22``, ``D12 = -D21 = -G12 - gamma R12 + B12``.
- dissipated power ``v_a^T B v_a = F_d V (M xd^2 + M2 v2^2) / (2 Ebar)``: the off-diagonal terms cancel.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import periodic_eval
from smartgym.engine.closed_loop import _plant_rhs, continuous_steps, sampled_steps
from smartgym.engine.period import crank_period
from smartgym.engine.plant import closed_loop_rhs
from smartgym.machines.kernels import INERTIA_OFFSET, TORQUE_LIMIT
from smartgym.references.kernels import reference_eval
from smartgym.users.kernels import hill_force, user_force

PVFC = 0
DYNAMIC_DAMPING = 1
N_OUT = 11


@kernel(inline=True)
def damping_outputs(out, full, torque, V, V2, D11, D22, xd, v2, M, M2):
    """The outputs every dynamic damping law records: ``out[0:4]`` = torque, V_d, dissipated power
    ``v_a^T B v_a = D11 xd^2 + D22 v2^2``, flywheel energy; and, when ``full``, ``out[4:7]`` = v2,
    ``||e||_Ma = sqrt(2W)`` (eq. 37) and e1. Returns ``full``."""
    out[0] = torque
    out[1] = V
    out[2] = D11 * xd * xd + D22 * v2 * v2
    out[3] = 0.5 * M2 * v2 * v2
    if full:
        e1 = xd - V
        e2 = v2 - V2
        out[4] = v2
        out[5] = math.sqrt(M * e1 * e1 + M2 * e2 * e2)
        out[6] = e1
    return full


@kernel(inline=True)
def dynamic_damping(M, dM, V, Vx, Vt, Fd, xd, v2, M2, Ebar, inv2E, gamma, lim):
    """The dynamic damping law of eq. 35 in scalars (module docstring): returns the torque T, the
    flywheel's dv2/dt, V_d2 and the entries D11, D12 (= -D21), D22 of D = -G - gamma R + B (eq. 34).
    Part II's adaptive controller calls it with its estimate F_d_hat in place of F_d (Part II eq. 16).

    Anti-windup for the actuator's torque limit ``lim`` (N m, ``inf`` for none), which the papers do not have:
    eq. 35 keeps ``T xd + M2 v2 v2dot = -v_a^T B v_a`` (the coupling is skew), the energy the flywheel gains
    is what the machine gave up. With T clipped to ``T_a``, the machine exchanges ``T_a xd`` instead, and a
    flywheel left to eq. 35 would book the difference ``(T_a - T) xd`` as energy it never received (measured:
    a braking PVFC clipped at 30 N m gave its user 9.5 J more than the machine held). So the torque returned is
    ``T_a`` and the flywheel is driven by it: ``M2 v2 v2dot = -v_a^T B v_a - T_a xd``, which keeps eq. 35's
    balance, hence Part I eq. 7, with the applied torque. Below the limit nothing changes. Where v2 is nearly 0
    (never in a run that keeps eq. 13's energy condition, for V_d2 > 0) the correction is left out."""
    V2, V2x, V2t = flywheel_field(M, dM, V, Vx, Vt, M2, Ebar)
    P1 = M * V
    P2 = M2 * V2
    w1 = (M * Vx + 0.5 * dM * V) * xd + M * Vt
    w2 = M2 * (V2x * xd + V2t)
    G12 = (w1 * P2 - P1 * w2) * inv2E
    R12 = P1 * (M2 * v2) - (M * xd) * P2
    c = Fd * inv2E
    D11 = c * M * V
    D22 = c * M2 * V
    D12 = -(G12 + gamma * R12) + c * M2 * V2
    torque = -(D11 * xd + D12 * v2)
    inv_M2 = 1.0 / M2  # a constant: the division leaves the chain through the velocities
    dv2 = (D12 * xd - D22 * v2) * inv_M2
    if torque > lim or torque < -lim:
        applied = lim if torque > lim else -lim
        if abs(v2) > 1e-12 * V2:
            dv2 -= (applied - torque) * xd * inv_M2 / v2
        torque = applied
    return torque, dv2, V2, D11, D12, D22


@kernel(inline=True)
def flywheel_applied(y, i, M2, lim, out, command, torque, xd, dt):
    """Book in the flywheel ``v2 = y[i]`` the energy the machine really exchanged over the period just stepped,
    when the torque applied differs from the law's ``command`` or the law clipped its own at ``lim``
    (:func:`dynamic_damping`); ``out`` holds the law's outputs at the sample (``out[2]`` its dissipated power,
    ``out[3] = 1/2 M2 v2^2``, ``out[4] = v2``).

    Eq. 35 keeps ``T xd + M2 v2 v2dot = -v_a^T B v_a`` (G and R are skew, D's symmetric part is B, eq. 34): its
    second row times v2 is this balance, so the flywheel's dynamics *is* its energy's, ``d/dt (1/2 M2 v2^2) =
    -v_a^T B v_a - T xd``, the power ``-T xd`` the machine gives up to the motor less what B dissipates. The
    sampled law stepped its state over the period as if the actuator applied its own torque at the held velocity
    xd; the actuator applied ``torque`` instead, held over the period (a cut the law does not know: the
    supervisor's rate limit or safe state, the passivity tank, an actuator fault, a torque given by an agent).
    The balance over the period, with that torque and xd held and the dissipation booked as the ledger books it
    (``out[2] dt``, :func:`smartgym.engine.closed_loop.sampled_steps`), is then exact:

        ``1/2 M2 v2'^2 = 1/2 M2 v2^2 - (out[2] + torque xd) dt``,  ``v2' = sign(v2) sqrt(2 E' / M2)``

    (v2 = 0 takes the positive root, the side V_d2 > 0 of eq. 14 draws it to). This is the law's own anti-windup,
    ``M2 v2 dv2 = -(T_a - T) xd dt`` (:func:`dynamic_damping`), in energy over the whole period: it needs no
    division by v2, and it does not rest on the law's step being accurate. The increment form, the law's step plus
    ``-(torque - command) xd dt``, is right only to first order in dt, and the law's step is not accurate where a
    cut leaves the crank past the field: with xd held, eq. 21's coupling alone grows v2 as ``exp(gamma M V_d |xd|
    t)``, a factor ``e^0.5`` per period at gamma = 20, 40 rad/s, 2 kHz (measured: a Part I flywheel under a trip
    to zero torque still wound up to 1.6 kJ more than it was given with the increment, none with this).

    ``E' < 0`` when what the period cost the flywheel exceeds what it held: the motor gave more than it held (a
    rate limit still pushing after the law turned to braking, an agent's torque), or absorbed less than B
    dissipates (a cut braking torque at a speed far from the field). The flywheel cannot hold negative energy,
    so it is left empty (v2 = 0, the state nearest in energy); a shortfall the motor gave is energy the cut gave
    the user, which no controller state held: eq. 7 then rests on the passivity tank (``[safety] passivity =
    "tank"``), not on the flywheel.

    The law's own clipping is booked here too. Its anti-windup must leave v2 ~ 0 out (it divides by v2), and at
    v2 = 0 eq. 35 moves v2 by ``D12 xd / M2`` whatever the torque applied: from an empty flywheel, eq. 21's
    coupling ``gamma R12 = gamma M xd M2 V_d2`` then put 2.5 J in it in one period, with the crank at 24 rad/s
    against its field (measured: Part I after a 1 s torque_saturation fault at 10 N m, 26 J more than it was
    given in all; none with the period booked here). With no cut and no clipping (torque == command, |command|
    < lim) the state is not touched, bit for bit; a non-finite torque or state leaves a non-finite v2 (the
    supervisor's and the engine's checks report it: nothing hides it)."""
    if torque == command and abs(command) < lim:
        return
    e = out[3] - (out[2] + torque * xd) * dt
    if e < 0.0:
        y[i] = 0.0
    else:
        y[i] = math.copysign(math.sqrt(2.0 * e / M2), out[4])


@kernel
def velocity_field_applied(cp, q, y, o, out, command, torque, xd, dt):
    """The engine's per-period ``applied`` (:mod:`smartgym.engine.closed_loop`): the flywheel books the torque
    applied (:func:`flywheel_applied`)."""
    flywheel_applied(y, o, cp[1], cp[int(cp[6]) + TORQUE_LIMIT], out, command, torque, xd, dt)


@kernel
def velocity_field_rhs(t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop with this law (the engine's ``rhs``): user, law, plant and ledger."""
    return closed_loop_rhs(velocity_field_control, user_force, t, y, dy, mp, up, cp, q, out, full)


@kernel
def no_update(cp, q, t, y, o, out, x, xd):
    """The engine's per-period ``update`` for controllers that have none."""


@kernel
def flywheel_field(M, dM, V, Vx, Vt, M2, Ebar):
    """V_d2 of eq. 14 and its partials in x and t. Clamped at a tiny positive radicand: a field that
    breaks the energy condition of eq. 13 is refused at scenario loading, this only guards round-off."""
    rad = (2.0 * Ebar - M * V * V) / M2
    floor = 1e-12 * 2.0 * Ebar / M2
    if rad < floor:
        rad = floor
    V2 = math.sqrt(rad)
    inv = 1.0 / (M2 * V2)
    V2x = -0.5 * (dM * V * V + 2.0 * M * V * Vx) * inv
    V2t = -(M * V * Vt) * inv
    return V2, V2x, V2t


@kernel(inline=True)
def velocity_field_control(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """PVFC (eq. 19) or the dynamic damping controller (eq. 35): the engine's ``law``.

    The controller's state is ``y[o:]``; it writes ``dy[o] = d(v2)/dt`` and the outputs (only the first
    four unless ``full``: RK4's inner stages need the torque, not the diagnostics). It uses neither a
    discrete state q nor a force measurement."""
    kind = int(cp[0])
    M2 = cp[1]
    Ebar = cp[2]
    gamma = cp[3]
    ro = int(cp[4])
    ho = int(cp[5])
    mo = int(cp[6])
    v2 = y[o]

    M, dM = periodic_eval(cp, mo + INERTIA_OFFSET, ang)
    V, Vx, Vt = reference_eval(cp, ro, t, ang)
    # PVFC alone (eq. 19) is the dynamic damping law without its damping B, i.e. with F_d = 0.
    Fd = hill_force(cp, ho, ang, V) if kind == DYNAMIC_DAMPING else 0.0
    lim = cp[mo + TORQUE_LIMIT]  # the actuator's, as the controller knows it (the anti-windup)
    torque, dv2, V2, D11, D12, D22 = dynamic_damping(M, dM, V, Vx, Vt, Fd, xd, v2, M2, Ebar, cp[7], gamma, lim)
    dy[o] = dv2

    if not damping_outputs(out, full, torque, V, V2, D11, D22, xd, v2, M, M2):
        return
    out[7] = V2
    out[8] = D11
    out[9] = D12
    out[10] = D22


# -- the engine's loops for this family (smartgym.engine.closed_loop): compiled with its kernels, cached --
@kernel
def velocity_field_continuous(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The continuous closed loop of this family (:func:`~smartgym.engine.closed_loop.continuous_steps`)."""
    continuous_steps(velocity_field_rhs, no_update, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)


@kernel
def velocity_field_sampled(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The sampled-data loop of this family (:func:`~smartgym.engine.closed_loop.sampled_steps`)."""
    sampled_steps(velocity_field_control, no_update, velocity_field_applied, user_force, _plant_rhs,
                  k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)  # fmt: skip


@kernel
def velocity_field_period(phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """One control period of this family on a measurement (:func:`~smartgym.engine.period.crank_period`), for
    :class:`smartgym.runtime.Runtime`: the same law and update as the sampled loop, named here so that it is
    cached."""
    return crank_period(velocity_field_control, no_update, velocity_field_applied,
                        phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc)  # fmt: skip
