"""The Simulator: advances a closed loop in time and returns its trajectory.

Behaviour lives in the models (machine, user, controller); state lives in the arrays this module
allocates and passes to the compiled loops (:mod:`smartgym.engine.closed_loop`); this module only
decides the time grid, runs the loop in chunks (so a progress bar can follow) and names the columns.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from smartgym.engine import closed_loop as cl
from smartgym.engine.safety import CONTINUOUS_SAFETY_KEYS, continuous_port, make_io, supervised
from smartgym.machines import RotaryMachine
from smartgym.users import User


@dataclass(frozen=True)
class ClosedLoop:
    """What is simulated: the true machine, the true user and the controller (with what it assumes)."""

    machine: RotaryMachine
    user: User
    controller: object  # a controller design, see :class:`Controller`


@dataclass(frozen=True)
class Trajectory:
    """The recorded samples: ``data[:, j]`` is column ``columns[j]``, one row per control sample."""

    columns: tuple[str, ...]
    data: np.ndarray
    final_state: np.ndarray
    final_discrete_state: np.ndarray
    io: np.ndarray | None = None  # the sensors' and the supervisor's final state (engine.safety)

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


#: samples per chunk of a decimated run (its full-rate buffer: about 3 MB for 40 columns)
DECIMATION_CHUNK = 10000


def initial_state(loop: ClosedLoop, x0: float, xdot0: float) -> np.ndarray:
    """y(0) = [x0, xdot0, 0, 0, 0, z0]: the ledger starts at zero, the controller at its own z0."""
    z0 = loop.controller.initial_state(x0, xdot0)
    return np.concatenate([[x0, xdot0, 0.0, 0.0, 0.0], z0])


def run(
    loop: ClosedLoop,
    duration: float,
    *,
    mode: str = "continuous",
    control_rate: float = 1000.0,
    substeps: int = 1,
    x0: float = 0.0,
    xdot0: float = 0.0,
    progress: Callable[[float], None] | None = None,
    torque_noise: float = 0.0,
    seed: int = 0,
    record_every: int = 1,
    safety: dict | None = None,
    faults: list[dict] | None = None,
) -> Trajectory:
    """Simulate ``duration`` seconds; one recorded row per ``record_every`` control periods (the samples k
    with ``k % record_every == 0``, the last one included: the duration must be a whole number of them).

    ``torque_noise`` (N m, sampled mode only) is the standard deviation of a Gaussian error added to each
    sample of the measured user torque, drawn from ``seed``; the true torque drives the plant and the ledger.

    ``safety`` (the settings of :func:`smartgym.engine.safety.make_io`) puts the safety supervisor between the
    controller and the actuator, ``faults`` (dicts with kind, signal, start, duration, size) corrupts the
    sensors or the actuator; both need the sampled mode, except the torque limit and the passivity layer
    (:data:`~smartgym.engine.safety.CONTINUOUS_SAFETY_KEYS`), which the continuous mode applies at the actuator
    port (:func:`~smartgym.engine.safety.continuous_port`).

    ``mode="continuous"`` integrates plant, controller and ledger as one ODE with RK4 steps of
    ``1/(control_rate*substeps)``; ``mode="sampled"`` holds the controller's torque between samples.
    """
    if mode not in ("continuous", "sampled"):
        raise ValueError(f"mode must be 'continuous' or 'sampled', not {mode!r}")
    dt = 1.0 / control_rate
    n_steps = int(round(duration * control_rate))
    if n_steps < 1 or not math.isclose(n_steps * dt, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError("duration must be a positive whole number of control periods")
    every = int(record_every)
    if every < 1 or n_steps % every:
        raise ValueError(f"record_every must be >= 1 and divide the run's {n_steps} control periods, not {every}")
    if torque_noise and mode != "sampled":
        raise ValueError("torque_noise needs mode='sampled': a continuous closed loop has no samples to measure")
    if faults and mode != "sampled":
        raise ValueError("injected faults act on samples: they need mode='sampled'")
    if safety is not None and mode != "sampled" and not set(safety) <= set(CONTINUOUS_SAFETY_KEYS):
        extra = sorted(set(safety) - set(CONTINUOUS_SAFETY_KEYS))
        raise ValueError(
            f"the safety settings {extra} act on samples: they need mode='sampled' (the continuous "
            f"mode takes {list(CONTINUOUS_SAFETY_KEYS)})"
        )
    ctrl = loop.controller
    mp, up, cp = loop.machine.pack(), loop.user.pack(), ctrl.pack()
    if safety is not None and mode == "continuous":
        continuous_port(mp, safety, 1.0 / (control_rate * int(substeps)), loop.machine.inertia_bounds()[0])
    y = initial_state(loop, x0, xdot0)
    q = ctrl.initial_discrete_state()
    # the controller's outputs, then its scratch (a law may not allocate)
    n_out = 4 + len(ctrl.output_columns) + ctrl.scratch_size
    out = np.zeros(n_out)
    work = cl.make_work(len(y), n_out)
    columns = cl.BASE_COLUMNS + tuple(loop.controller.output_columns)
    # Column-major, so that the DataFrame of the result wraps the columns without copying them.
    # Every row is written by the loop, so the record needs no initial fill.
    rec = np.empty((n_steps // every + 1, len(columns)), order="F")
    step = ctrl.continuous_loop if mode == "continuous" else ctrl.sampled_loop
    noise = None
    if torque_noise:
        noise = torque_noise * np.random.default_rng([seed, 1]).standard_normal(n_steps + 1)
    io = make_io(n_steps, dt, noise, safety, faults)
    sampled = mode == "sampled"

    def measured() -> tuple[float, float]:
        # what the controller may see of the plant: the supervised sample in the sampled mode (the loop has
        # just taken it), the state itself in the continuous mode
        return supervised(io) if sampled else (float(y[0]), float(y[1]))

    if sampled:
        step(0, 0, 0.0, dt, int(substeps), y, rec, mp, up, cp, q, out, work, io, False)  # the sample at t = 0
    ctrl.on_start(y, q, measured())
    chunk = n_steps if progress is None else max(1, n_steps // 100)
    if every > 1:
        # A decimated record: each chunk is recorded at full rate into a buffer, from which every
        # record_every-th sample is kept. The loop then runs on samples 0 .. k1-k from time k dt.
        chunk = min(chunk, DECIMATION_CHUNK)
        buf = np.empty((chunk + 1, len(columns)), order="F")
    k = 0
    while k < n_steps:
        # Events happen at samples: the loop stops at the first sample at or after the event time.
        t_event = ctrl.next_event(q)
        k_event = n_steps if not t_event < n_steps * dt else max(k + 1, math.ceil(t_event / dt - 1e-9))
        k1 = min(n_steps, k + chunk, k_event)
        last = k1 == n_steps  # the last chunk also records the state the run ends on
        if every == 1:
            step(k, k1, 0.0, dt, int(substeps), y, rec, mp, up, cp, q, out, work, io, last)
        else:
            step(0, k1 - k, k * dt, dt, int(substeps), y, buf, mp, up, cp, q, out, work, io, last)
            first = -k % every  # the buffer's first row that is a recorded sample
            rows = buf[first : k1 - k + (1 if last else 0) : every]
            rec[(k + first) // every : (k + first) // every + len(rows)] = rows
        k = k1
        if k == k_event and k < n_steps:
            ctrl.on_event(k * dt, y, q, measured())
        if progress is not None:
            progress(k / n_steps)
    return Trajectory(columns, rec, y.copy(), q.copy(), io)
