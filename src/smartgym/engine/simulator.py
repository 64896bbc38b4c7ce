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

from smartgym._jit import PURE_PYTHON
from smartgym.engine import closed_loop as cl
from smartgym.engine import record_memory
from smartgym.engine.safety import CONTINUOUS_SAFETY_KEYS, continuous_port, make_io, supervised
from smartgym.engine.user_state import record_columns
from smartgym.machines import RotaryMachine
from smartgym.users import User


@dataclass(frozen=True)
class ClosedLoop:
    """What is simulated: the true machine, the true user and the controller (with what it assumes)."""

    machine: RotaryMachine
    user: User
    controller: object  # a controller design, see :class:`Controller`
    #: the loops run (``rhs``, ``continuous_loop``, ``sampled_loop``): the controller's own (None), or its family's
    #: rebuilt on a plug-in user (:func:`smartgym.users.plugin.loader.family_loops`)
    loops: object = None


@dataclass(frozen=True)
class Trajectory:
    """The recorded samples: ``data[:, j]`` is column ``columns[j]``, one row per control sample."""

    columns: tuple[str, ...]
    data: np.ndarray
    final_state: np.ndarray
    final_discrete_state: np.ndarray
    io: np.ndarray | None = None  # the sensors' and the supervisor's final state (engine.safety)
    #: the user's packed array at the end: a user with a state of its own holds it there (engine.user_state)
    final_user: np.ndarray | None = None

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


class DivergenceError(RuntimeError):
    """A run whose state became non-finite (nan or infinite): an integration step too large for the dynamics,
    gains that make the loop unstable, or a non-finite input that reached the plant. ``variable`` names the first
    recorded quantity that did (``"xdot"``, ``"motor_torque"``..., or a state entry), ``time`` (s) when it was
    first seen (within one recorded sample), ``value`` its value; the message is one line, ending with a fix."""

    def __init__(self, variable: str, time: float, value: float, step: float, note: str = ""):
        self.variable, self.time, self.value, self.step = variable, float(time), float(value), float(step)
        self.note = note
        super().__init__(
            f"the run diverged: {variable} became {value} at t = {time:.6g} s{note}; the integration step of "
            f"{step:.3g} s may be too large for the machine, the user and the gains: try a smaller step "
            "(more simulation.substeps or a higher control_rate) or smaller gains"
        )

    def __reduce__(self):  # picklable across worker processes
        return type(self), (self.variable, self.time, self.value, self.step, self.note)


def supervisor_note(io: np.ndarray | None) -> str:
    """What a :class:`DivergenceError` adds when the supervisor had stopped the controller for a non-finite output
    (:data:`smartgym.engine.safety.BAD_COMMAND`: its torque or its stored energy), its safe torque applied from then
    on: the plant was safe, the controller was not. Empty otherwise."""
    from smartgym.engine.safety import BAD_COMMAND, CAUSES, ENABLED, events

    if io is None or io[ENABLED] == 0.0:
        return ""
    stops = [e["time"] for e in events(io) if e["cause"] == CAUSES[BAD_COMMAND]]
    if not stops:
        return ""
    return f" (the supervisor had stopped the controller at t = {stops[0]:.6g} s: {CAUSES[BAD_COMMAND]})"


def noted(err: DivergenceError, io: np.ndarray | None) -> DivergenceError:
    """``err`` with :func:`supervisor_note`'s note, when there is one."""
    note = supervisor_note(io)
    return DivergenceError(err.variable, err.time, err.value, err.step, note) if note else err


#: the recorded columns that are finite in every sound run (the plant, the torques, the ledger): the first
#: non-finite one names a divergence (the other columns may hold nan by design, e.g. a tank that is off)
CHECKED_COLUMNS = ("x", "xdot", "user_force", "motor_torque", "stored_energy", "supplied_energy",
                   "dissipated_energy", "motor_work")  # fmt: skip
#: the names of the entries of the state y (:func:`initial_state`), for a divergence of the final state
STATE_NAMES = ("x", "xdot", "supplied_energy", "motor_work", "dissipated_energy")


def _first_non_finite(rows: np.ndarray, columns: tuple[str, ...]) -> tuple[int, str, float] | None:
    """(row, column, value) of the first non-finite entry of the checked columns of ``rows``, else None; column
    by column (the record is column-major), so that it costs no copy of the record."""
    best = None
    for name in CHECKED_COLUMNS:
        if name not in columns:
            continue
        j = columns.index(name)
        col = rows[:, j]
        if np.isfinite(col).all():
            continue
        i = int(np.argmax(~np.isfinite(col)))
        if best is None or i < best[0]:
            best = (i, name, float(col[i]))
    return best


def _diverged(y: np.ndarray, rows: np.ndarray, columns: tuple[str, ...], t_rows: float, t_end: float, dt: float,
              step: float) -> DivergenceError:  # fmt: skip
    """The error of a chunk whose final state ``y`` is not finite: the first bad recorded sample (rows from
    time ``t_rows``, ``dt`` apart), else the state at ``t_end``."""
    hit = _first_non_finite(rows, columns)
    if hit is not None:
        i, name, value = hit
        return DivergenceError(name, t_rows + i * dt, value, step)
    j = int(np.argmax(~np.isfinite(y)))
    name = STATE_NAMES[j] if j < len(STATE_NAMES) else f"the controller's state z[{j - len(STATE_NAMES)}]"
    return DivergenceError(name, t_end, float(y[j]), step)


#: samples per chunk of a decimated run (its full-rate buffer: about 3 MB for 40 columns)
DECIMATION_CHUNK = 10000


def torque_noise_samples(torque_noise: float, seed: int, n_steps: int) -> np.ndarray | None:
    """The torque sensor's Gaussian error (N m) at each of the run's n_steps + 1 samples, drawn from ``seed``; None
    without noise (``torque_noise = 0``)."""
    if not torque_noise:
        return None
    return torque_noise * np.random.default_rng([seed, 1]).standard_normal(n_steps + 1)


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
    sensors: dict | None = None,
) -> Trajectory:
    """Simulate ``duration`` seconds; one recorded row per ``record_every`` control periods (the samples k
    with ``k % record_every == 0``, the last one included: the duration must be a whole number of them).

    ``torque_noise`` (N m, sampled mode only) is the standard deviation of a Gaussian error added to each
    sample of the measured user torque, drawn from ``seed``; the true torque drives the plant and the ledger.

    ``safety`` (the settings of :func:`smartgym.engine.safety.make_io`) puts the safety supervisor between the
    controller and the actuator, ``faults`` (dicts with kind, signal, start, duration, size) corrupts the
    sensors or the actuator, ``sensors`` (the [sensors] table: :func:`smartgym.engine.safety.make_io`) are the rig's
    always-on sensor properties; all need the sampled mode, except the torque limit and the passivity layer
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
    if sensors and mode != "sampled":
        raise ValueError("a rig's sensors act on samples: they need mode='sampled'")
    if safety is not None and mode != "sampled" and not set(safety) <= set(CONTINUOUS_SAFETY_KEYS):
        extra = sorted(set(safety) - set(CONTINUOUS_SAFETY_KEYS))
        raise ValueError(
            f"the safety settings {extra} act on samples: they need mode='sampled' (the continuous "
            f"mode takes {list(CONTINUOUS_SAFETY_KEYS)})"
        )
    ctrl = loop.controller
    h = dt / int(substeps)  # the plant's integration step, in both modes
    mp, up, cp = loop.machine.pack(), loop.user.pack(), ctrl.pack()
    if safety is not None and mode == "continuous":
        continuous_port(mp, safety, 1.0 / (control_rate * int(substeps)), loop.machine.inertia_bounds()[0])
    y = initial_state(loop, x0, xdot0)
    q = ctrl.initial_discrete_state()
    # the controller's outputs, then its scratch (a law may not allocate)
    # the user's own columns (its state's outputs, engine/user_state.py) end the record; the output array is as
    # much longer, so that the row's engine part stays in bounds before the user's hook overwrites them
    ucols = tuple(name for name, _ in record_columns(loop.user))
    n_out = 4 + len(ctrl.output_columns) + ctrl.scratch_size
    out = np.zeros(n_out + len(ucols))
    work = cl.make_work(len(y), n_out)
    columns = cl.BASE_COLUMNS + tuple(loop.controller.output_columns) + ucols
    # Column-major, so that the DataFrame of the result wraps the columns without copying them.
    # Every row is written by the loop, so the record needs no initial fill, and may reuse the memory of an
    # earlier run's record that nothing refers to any more (record_memory)
    rec = record_memory.record(n_steps // every + 1, len(columns))
    loops = ctrl if loop.loops is None else loop.loops
    step = loops.continuous_loop if mode == "continuous" else loops.sampled_loop
    io = make_io(n_steps, dt, torque_noise_samples(torque_noise, seed, n_steps), safety, faults, sensors=sensors)
    sampled = mode == "sampled"
    ahead = (getattr(ctrl, "compile_ahead", None) or {}).get(mode) if loop.loops is None else None
    if ahead and not PURE_PYTHON:
        from smartgym import _ahead

        # the loop's first compilation on both cores (a no-op when the loop is in the cache already)
        _ahead.start_for(step, (0, 0, 0.0, dt, int(substeps), y, rec, mp, up, cp, q, out, work, io, False), ahead)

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
        try:
            if every == 1:
                step(k, k1, 0.0, dt, int(substeps), y, rec, mp, up, cp, q, out, work, io, last)
                written = rec[k : k1 + (1 if last else 0)]
            else:
                step(0, k1 - k, k * dt, dt, int(substeps), y, buf, mp, up, cp, q, out, work, io, last)
                first = -k % every  # the buffer's first row that is a recorded sample
                rows = buf[first : k1 - k + (1 if last else 0) : every]
                rec[(k + first) // every : (k + first) // every + len(rows)] = rows
                written = buf[: k1 - k + (1 if last else 0)]
        except (OverflowError, ZeroDivisionError, ValueError) as exc:
            if not PURE_PYTHON:
                raise
            # uncompiled, math raises (range, domain, division) where the kernels (error_model="numpy") give inf or
            # nan
            raise DivergenceError(f"a quantity ({type(exc).__name__}: {exc})", k * dt, math.inf, h) from None
        # nan is absorbing: a diverged loop ends its chunk on a non-finite state (a check per chunk, not per step)
        if not np.isfinite(y).all():
            raise noted(_diverged(y, written, columns, k * dt, k1 * dt, dt, h), io)
        k = k1
        if k == k_event and k < n_steps:
            ctrl.on_event(k * dt, y, q, measured())
        if progress is not None:
            progress(k / n_steps)
    # a quantity that went non-finite and came back (a clamp, a wrapped angle) is still a failed run
    hit = _first_non_finite(rec, columns)
    if hit is not None:
        i, name, value = hit
        raise DivergenceError(name, i * every * dt, value, h, supervisor_note(io))
    return Trajectory(columns, rec, y.copy(), q.copy(), io, up.copy())
