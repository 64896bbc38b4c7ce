"""The compiled closed loop of an elbow driven by a stimulated muscle and a motor (Allen, Stubbs & Dixon).

Two things differ from a crank's loop (:mod:`smartgym.engine.closed_loop`), and they are why this module
exists: the user's torque is the muscle's response to the controller's *stimulation* (it depends on the
command, not on the motion), and the machine stores potential energy (gravity, the tissue's elasticity)
besides kinetic energy. The state is the same, ``y = [q, qd, W_user, W_motor, E_diss, z...]``, with
``W_user = int tau_m qd`` (the muscle's work on the arm), ``W_motor = int tau_e qd`` and ``E_diss`` the energy
dissipated by the viscosity ``(b_v + b_d) qd^2``, so that ``E_stored(t) - E_stored(0) = W_user + W_motor -
E_diss`` is a check of the integration.

A family's law has the engine's signature ``law(cp, q, t, pos, qd, f_meas, y, dy, o, out, full)`` with the
position ``pos = q`` (a float: the elbow's angle lives on the real line) and writes ``out[0]`` the motor
torque, ``out[1]`` the desired velocity, ``out[2]`` the pulse width it sends to the stimulator (us); the
muscle's torque is the user model's response to it (:func:`smartgym.users.kernels.muscle_torque`).

- continuous: :func:`elbow_rhs` is the closed loop at one instant; the RK4 body is the engine's
  (:func:`smartgym.engine.closed_loop.recorded_steps`) with :func:`elbow_record`;
- sampled (:func:`elbow_sampled_steps`): at each sample the law runs on the measured q, qd; the motor
  torque and the pulse width are held over the period (zero-order hold); the muscle's torque follows the
  held pulse width (its effectiveness may change within the period: fatigue).
"""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.engine.closed_loop import _controller_sample, write_row
from smartgym.engine.plant import N_PLANT, port_torque
from smartgym.engine.safety import (
    actuate,
    actuator,
    book_applied,
    hold_sample,
    pending,
    running,
    sense,
    supervise,
    take_sample,
)
from smartgym.machines.elbow_kernels import elbow_acceleration, elbow_dissipation, elbow_stored_energy
from smartgym.machines.kernels import saturate_torque
from smartgym.users.kernels import muscle_torque


@kernel
def elbow_record(rec, k, t, y, muscle, motor, out, mp, io):
    """The engine's row (:func:`smartgym.engine.closed_loop.write_row`) for the elbow: ``user_force`` is the
    muscle's torque, ``stored_energy`` the elbow's (kinetic + potential)."""
    write_row(rec, k, t, y, muscle, motor, elbow_stored_energy(mp, y[0], y[1]), out, mp, io)


@kernel(inline=True)
def elbow_plant_derivatives(mp, up, t, pos, qd, pulse_width, motor, dy):
    """d/dt of the plant and the ledger for a pulse width and the applied motor torque (saturated by the caller:
    the actuator port's, continuous or sampled); returns (muscle torque, motor torque)."""
    muscle = muscle_torque(up, t, pulse_width)
    dy[0] = qd
    dy[1] = elbow_acceleration(mp, pos, qd, muscle, motor)
    dy[2] = muscle * qd
    dy[3] = motor * qd
    dy[4] = elbow_dissipation(mp, qd)
    return muscle, motor


@kernel(inline=True)
def elbow_rhs(law, t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop with a family's ``law``: the law on the state (it measures q and qd, not
    the muscle's torque), then the plant. Returns (muscle torque, motor torque)."""
    law(cp, q, t, y[0], y[1], 0.0, y, dy, N_PLANT, out, full)
    motor = port_torque(mp, out[0], y[1], y[3], out[3])
    return elbow_plant_derivatives(mp, up, t, y[0], y[1], out[2], motor, dy)


@kernel(inline=True)
def elbow_sampled_steps(law, update, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """Sampled-data loop: sense and supervise q and qd (``io``, :mod:`smartgym.engine.safety`; the muscle's
    torque is not measured), run the law on them (its state advanced by one RK4 step with the measurements
    held), hold the supervisor's motor torque and the pulse width, integrate the plant with ``nsub`` RK4
    steps, then sense the next sample and make the law's discrete update at t + dt on it (as
    :func:`smartgym.engine.closed_loop.sampled_steps`: the update sees only what was measured). The supervisor
    acts on the motor; a fault, or a measurement it cannot trust, also stops the stimulation (no pulse)."""
    h = dt / nsub
    s1 = work[6]
    s2 = work[7]
    s3 = work[8]
    s4 = work[9]
    ys = work[10]
    if not pending(io):
        _elbow_measure(t0 + k0 * dt, dt, y, io)
    for k in range(k0, k1):
        t = t0 + k * dt
        pulse, command = _elbow_sample(law, True, t, dt, y, mp, cp, q, out, work, io)
        muscle, motor = elbow_plant_derivatives(mp, up, t, y[0], y[1], pulse, command, s1)
        elbow_record(rec, k, t, y, muscle, motor, out, mp, io)
        for sub in range(nsub):
            ts = t + sub * h
            elbow_plant_derivatives(mp, up, ts, y[0], y[1], pulse, command, s1)
            for i in range(N_PLANT):
                ys[i] = y[i] + 0.5 * h * s1[i]
            elbow_plant_derivatives(mp, up, ts + 0.5 * h, ys[0], ys[1], pulse, command, s2)
            for i in range(N_PLANT):
                ys[i] = y[i] + 0.5 * h * s2[i]
            elbow_plant_derivatives(mp, up, ts + 0.5 * h, ys[0], ys[1], pulse, command, s3)
            for i in range(N_PLANT):
                ys[i] = y[i] + h * s3[i]
            elbow_plant_derivatives(mp, up, ts + h, ys[0], ys[1], pulse, command, s4)
            for i in range(N_PLANT):
                y[i] += h / 6.0 * (s1[i] + 2.0 * s2[i] + 2.0 * s3[i] + s4[i])
        # the discrete update at the end of the period, on the measurement at t + dt
        t_next = t0 + (k + 1) * dt
        xs, xds = _elbow_measure(t_next, dt, y, io)
        update(cp, q, t_next, y, N_PLANT, out, xs, xds)
    if final:
        t = t0 + k1 * dt
        pulse, command = _elbow_sample(law, False, t, dt, y, mp, cp, q, out, work, io)
        muscle, motor = elbow_plant_derivatives(mp, up, t, y[0], y[1], pulse, command, work[1])
        elbow_record(rec, k1, t, y, muscle, motor, out, mp, io)


@kernel(inline=True)
def _elbow_measure(t, dt, y, io):
    """Take the sample at t: sensors and supervisor on (q, qd), kept in io until the law runs on it. Returns the
    supervised (q, qd)."""
    xm, xdm, fm, fresh = sense(io, t, dt, y[0], y[1], 0.0)
    xs, xds, _fs = supervise(io, t, dt, xm, xdm, fm, fresh)
    hold_sample(io, 0.0)
    return xs, xds


@kernel(inline=True)
def _elbow_sample(law, step, t, dt, y, mp, cp, q, out, work, io):
    """One sample, taken by :func:`_elbow_measure`: the law on the supervised (q, qd) (its state stepped when
    ``step``), the supervisor's motor torque through the actuator. Returns (pulse width, motor command)."""
    xs, xds, _fs, _f = take_sample(io)
    if step:
        _controller_sample(law, cp, q, t, dt, xs, xds, 0.0, y, out, work)
    else:
        law(cp, q, t, xs, xds, 0.0, y, work[0], N_PLANT, out, True)
    command = saturate_torque(mp, actuator(io, t, actuate(io, t, dt, out[0], out[3])))
    book_applied(io, xs, command)
    pulse = out[2] if running(io) else 0.0
    return pulse, command
