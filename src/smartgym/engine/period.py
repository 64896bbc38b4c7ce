"""One control period of a sampled controller, as inline pieces: what the batch loops and a step-able runtime share.

A controller on a machine is a periodic discrete update (Drake's ``DeclarePeriodicDiscreteUpdateEvent``, and its
Simulator, which changes only the Context, never the System): every ``dt`` it takes a measurement, updates its
state and sends a torque that the actuator holds over the period. The pieces below are that period, written once:

- :func:`measure`: the sample at t, through the sensors (noise, injected faults) and the safety supervisor
  (:mod:`smartgym.engine.safety`), kept in ``io`` until the law runs on it;
- the family's ``update(cp, q, t, y, o, out, x, xd)`` on the supervised measurement: the discrete update of the
  period that ends at t (:mod:`smartgym.engine.closed_loop`'s docstring);
- :func:`crank_act` / :func:`elbow_act`: the law on the supervised sample, its state advanced by one RK4 step with
  the inputs held (:func:`controller_rk4_step`), and the supervisor, the actuator's faults and its saturation on
  the command: the torque the actuator applies; :func:`crank_act_on_outputs` the same on outputs of a law run
  outside (a Python plug-in, whose loop is closed in Python: :mod:`smartgym.families.plugin.python_loop`);
- the family's ``applied(cp, q, y, o, out, command, torque, xd, dt)`` (a crank's), right after the actuator: the
  torque the law asked for and the torque applied over the period just stepped, so that a law with a virtual
  energy store books what the machine really exchanged (:func:`no_applied` for a family without one).

:func:`smartgym.engine.closed_loop.sampled_steps` and :func:`smartgym.engine.elbow_loop.elbow_sampled_steps` are
built from them (the plant's integration between two samples is theirs), and so are :func:`crank_period` and
:func:`elbow_period`, one period on a measurement given from outside, which each family's kernel module compiles
with its own law and update named as globals (``<family>_period``) for :class:`smartgym.runtime.Runtime`. The two
paths run the same operations in the same order, so a loop closed through the runtime reproduces the batch loop
bit for bit.

The controller's state lives in ``y[N_PLANT:]``, as in the batch loops; a period never reads ``y[:N_PLANT]`` (the
plant's truth in a simulation, which the runtime leaves as NaN).
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import angle
from smartgym.engine.plant import N_PLANT
from smartgym.engine.safety import (
    ENABLED,
    actuate,
    actuator,
    book_applied,
    hold_sample,
    running,
    sense,
    supervise,
    take_sample,
)
from smartgym.machines.kernels import saturate_torque

#: the parts of a period (bit flags of :func:`crank_period`'s ``phase``): take the sample, make the discrete
#: update of the period that ends at it, act on it (law, supervisor, actuator). A whole period is all three; the
#: runtime splits a period only around a controller's start or event, which run in Python between the parts.
MEASURE, UPDATE, ACT = 1, 2, 4
WHOLE = MEASURE | UPDATE | ACT
#: flags of an ACT on a torque given from outside (a learning agent's, :mod:`smartgym.gym`): the supervisor and the
#: passivity layer get ``acc[A_GIVEN]`` as the command (GIVEN), or the law's command plus it (GIVEN | RESIDUAL),
#: in place of the law's command. The law still runs (its state, its stimulation, its stored energy for the tank):
#: only the torque it asks for is replaced. The command sent to the supervisor is left in ``acc[A_COMMAND]``.
GIVEN, RESIDUAL = 8, 16

# the runtime's accumulator ``acc``: the controller's dissipated energy as it books it (J), the pulse width sent
# (us, the elbow), why a period returned NaN (0: it did not), the torque given from outside (N m, with GIVEN) and
# the command the supervisor got (N m)
A_DISSIPATED, A_PULSE, A_REFUSED, A_GIVEN, A_COMMAND = 0, 1, 2, 3, 4
ACC_SIZE = 5
#: ``acc[A_REFUSED]``: a non-finite measurement with no supervisor to catch it, refused before any state changed
REFUSED_INPUT = 1.0
#: ``acc[A_REFUSED]``: the law's torque was not finite (no supervisor to catch it)
BAD_TORQUE = 2.0


@kernel
def no_applied(cp, q, y, o, out, command, torque, xd, dt):
    """The per-period ``applied`` kernel of a family with no virtual energy store (RISE, isokinetic, isotonic,
    plug-ins): a torque cut between the law and the plant changes nothing the law keeps."""


@kernel(inline=True)
def controller_rk4_step(law, cp, q, t, dt, ang, xd, f_meas, y, out, work):
    """One RK4 step of the controller's state ``y[N_PLANT:]`` with its measured inputs held; ``out``
    keeps the outputs at the sample itself (the first stage)."""
    n = y.shape[0]
    s1 = work[0]
    s2 = work[1]
    s3 = work[2]
    s4 = work[3]
    ys = work[4]
    tmp = work[5]
    o = N_PLANT
    law(cp, q, t, ang, xd, f_meas, y, s1, o, out, True)
    for i in range(o, n):
        ys[i] = y[i] + 0.5 * dt * s1[i]
    law(cp, q, t + 0.5 * dt, ang, xd, f_meas, ys, s2, o, tmp, False)
    for i in range(o, n):
        ys[i] = y[i] + 0.5 * dt * s2[i]
    law(cp, q, t + 0.5 * dt, ang, xd, f_meas, ys, s3, o, tmp, False)
    for i in range(o, n):
        ys[i] = y[i] + dt * s3[i]
    law(cp, q, t + dt, ang, xd, f_meas, ys, s4, o, tmp, False)
    for i in range(o, n):
        y[i] += dt / 6.0 * (s1[i] + 2.0 * s2[i] + 2.0 * s3[i] + s4[i])


@kernel(inline=True)
def measure(t, dt, x, xd, force, fresh, io):
    """Take the sample at t of the true position, velocity and user torque: the sensors (and whether a fresh frame
    arrived: ``fresh`` and the sensors' own faults), the supervisor, then kept in io until the law runs on it.
    Returns the supervised (position, velocity), which the period's discrete update sees."""
    xm, xdm, fm, arrived = sense(io, t, dt, x, xd, force)
    xs, xds, _fs = supervise(io, t, dt, xm, xdm, fm, arrived and fresh)
    hold_sample(io, force)
    return xs, xds


@kernel(inline=True)
def crank_act(law, applied, step, t, dt, y, mp, cp, q, out, work, io):
    """The law on the sample taken by :func:`measure` (its state stepped when ``step``; the batch loop's last
    sample only records), the supervisor's torque through the actuator's faults and its saturation, then, for a
    stepped state, the family's ``applied`` on the law's torque and the torque applied (the supervisor's rate
    limit, its safe state, the passivity tank, an actuator fault: cuts the law does not know). Returns (the true
    user force kept with the sample, the applied torque)."""
    xs, xds, fs, force = take_sample(io)
    ang = angle(xs)
    if step:
        controller_rk4_step(law, cp, q, t, dt, ang, xds, fs, y, out, work)
    else:
        law(cp, q, t, ang, xds, fs, y, work[0], N_PLANT, out, True)
    torque = saturate_torque(mp, actuator(io, t, actuate(io, t, dt, out[0], out[3])))
    book_applied(io, xs, torque)
    if step:
        applied(cp, q, y, N_PLANT, out, out[0], torque, xds, dt)
    return force, torque


@kernel(inline=True)
def crank_act_on_outputs(t, dt, mp, out, io):
    """:func:`crank_act` for a law run outside the compiled code (a Python plug-in,
    :class:`smartgym.plugins.PythonController`): the law's outputs at the sample are given in ``out`` (torque,
    desired velocity, dissipated power, stored energy, then its columns) and its state is stepped by the caller;
    the rest is :func:`crank_act`'s, in its order: the sample taken, the supervisor's torque (and the passivity
    tank) through the actuator's faults and its saturation. Returns (the true user force kept with the sample, the
    applied torque)."""
    xs, _xds, _fs, force = take_sample(io)
    torque = saturate_torque(mp, actuator(io, t, actuate(io, t, dt, out[0], out[3])))
    book_applied(io, xs, torque)
    return force, torque


@kernel(inline=True)
def elbow_act(law, step, t, dt, y, mp, cp, q, out, work, io):
    """:func:`crank_act` for the elbow: the law on the supervised (q, qd) (the position on the real line, the
    muscle's torque not measured), the supervisor's motor torque through the actuator, and the pulse width, which
    a fault or an untrusted measurement also stops. Returns (pulse width, motor command)."""
    xs, xds, _fs, _f = take_sample(io)
    if step:
        controller_rk4_step(law, cp, q, t, dt, xs, xds, 0.0, y, out, work)
    else:
        law(cp, q, t, xs, xds, 0.0, y, work[0], N_PLANT, out, True)
    command = saturate_torque(mp, actuator(io, t, actuate(io, t, dt, out[0], out[3])))
    book_applied(io, xs, command)
    pulse = out[2] if running(io) else 0.0
    return pulse, command


@kernel(inline=True)
def _given_command(law_command, phase, acc):
    """The command the supervisor gets: the law's, or with :data:`GIVEN` the torque given in ``acc`` (added to the
    law's with :data:`RESIDUAL`); kept in ``acc[A_COMMAND]``."""
    command = law_command
    if phase & GIVEN:
        command = acc[A_GIVEN] + (law_command if phase & RESIDUAL else 0.0)
    acc[A_COMMAND] = command
    return command


@kernel(inline=True)
def crank_act_given(law, applied, phase, t, dt, y, mp, cp, q, out, work, io, acc):
    """:func:`crank_act` with the command of :func:`_given_command`: the law runs and steps its state, then the
    supervisor, the passivity layer, the actuator's faults and its saturation act on the given command, as on a
    law's. The family's ``applied`` gets the law's own torque (which its state was stepped with) and the torque
    applied: a virtual store books the given torque's work, not its law's. Returns the applied torque."""
    xs, xds, fs, _force = take_sample(io)
    controller_rk4_step(law, cp, q, t, dt, angle(xs), xds, fs, y, out, work)
    command = _given_command(out[0], phase, acc)
    torque = saturate_torque(mp, actuator(io, t, actuate(io, t, dt, command, out[3])))
    book_applied(io, xs, torque)
    applied(cp, q, y, N_PLANT, out, out[0], torque, xds, dt)
    return torque


@kernel(inline=True)
def elbow_act_given(law, phase, t, dt, y, mp, cp, q, out, work, io, acc):
    """:func:`elbow_act` with the motor command of :func:`_given_command` (the stimulation stays the law's).
    Returns (pulse width, motor command)."""
    xs, xds, _fs, _f = take_sample(io)
    controller_rk4_step(law, cp, q, t, dt, xs, xds, 0.0, y, out, work)
    command = _given_command(out[0], phase, acc)
    command = saturate_torque(mp, actuator(io, t, actuate(io, t, dt, command, out[3])))
    book_applied(io, xs, command)
    pulse = out[2] if running(io) else 0.0
    return pulse, command


@kernel(inline=True)
def _unchecked_nonfinite(io, x, xd, f):
    """A non-finite measurement with no supervisor (no [safety] table) to catch it: nothing would stand between it
    and the law."""
    return io[ENABLED] == 0.0 and not (math.isfinite(x) and math.isfinite(xd) and math.isfinite(f))


@kernel(inline=True)
def crank_period(law, update, applied, phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """One control period of a crank's controller on the measurement (x, xd, f) at t, in the batch loop's order
    (:func:`smartgym.engine.closed_loop.sampled_steps`, ``applied`` as there): the parts of ``phase``
    (:data:`MEASURE`, :data:`UPDATE`, :data:`ACT`). Returns the applied torque (0 when the period does not act),
    and books the controller's dissipation over the period it starts into ``acc`` (as the batch loop books it into
    the ledger).

    Without a supervisor a non-finite measurement is refused before any state changes, and a non-finite torque is
    flagged: both return NaN with the reason in ``acc[A_REFUSED]`` (the caller raises). With one, the supervisor
    treats them (:func:`smartgym.engine.safety.supervise`, :func:`~smartgym.engine.safety.actuate`): never NaN."""
    acc[A_REFUSED] = 0.0
    if phase & MEASURE:
        if _unchecked_nonfinite(io, x, xd, f):
            acc[A_REFUSED] = REFUSED_INPUT
            return math.nan
        xs, xds = measure(t, dt, x, xd, f, fresh, io)
        if phase & UPDATE:
            update(cp, q, t, y, N_PLANT, out, xs, xds)
    if not phase & ACT:
        return 0.0
    if phase & GIVEN:
        torque = crank_act_given(law, applied, phase, t, dt, y, mp, cp, q, out, work, io, acc)
    else:
        _force, torque = crank_act(law, applied, True, t, dt, y, mp, cp, q, out, work, io)
    acc[A_DISSIPATED] += out[2] * dt
    if torque != torque:
        acc[A_REFUSED] = BAD_TORQUE
    return torque


@kernel(inline=True)
def elbow_period(law, update, phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """:func:`crank_period` for the elbow (:func:`smartgym.engine.elbow_loop.elbow_sampled_steps`): ``f`` is not
    read (the muscle's torque is not measured: the sensors get 0, as in the batch loop); the pulse width sent is
    left in ``acc[A_PULSE]`` (us). Returns the motor command."""
    acc[A_REFUSED] = 0.0
    if phase & MEASURE:
        if _unchecked_nonfinite(io, x, xd, 0.0):
            acc[A_REFUSED] = REFUSED_INPUT
            return math.nan
        xs, xds = measure(t, dt, x, xd, 0.0, fresh, io)
        if phase & UPDATE:
            update(cp, q, t, y, N_PLANT, out, xs, xds)
    if not phase & ACT:
        return 0.0
    if phase & GIVEN:
        pulse, command = elbow_act_given(law, phase, t, dt, y, mp, cp, q, out, work, io, acc)
    else:
        pulse, command = elbow_act(law, True, t, dt, y, mp, cp, q, out, work, io)
    acc[A_PULSE] = pulse
    if command != command or pulse != pulse:
        acc[A_REFUSED] = BAD_TORQUE
    return command
