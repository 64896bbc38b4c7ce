"""A scenario's controller on a drive at a fixed rate: the loop of a session on a machine (a first version).

:func:`run_session` brings the drive up (configure, then an explicit request for operation enabled, refused when
the drive does not enable within ``enable_timeout``), then runs ``rate`` periods a second for ``duration`` s: each
period waits for its absolute deadline (sleeping, then a busy-wait for the last ``spin`` s), polls the drive (CiA
402: SYNC and its TPDOs), steps the :class:`smartgym.Runtime` on the measurement at the period's nominal time (so
that the reference and the supervisor see the simulation's clock), and writes the torque. The garbage collector is
held off inside the loop; SCHED_FIFO and mlockall are asked for when ``realtime`` and reported when refused.

It ends, whatever happens (the duration, a trip of the drive, ``miss_limit`` consecutive deadline misses, Ctrl-C,
an exception), with :meth:`~smartgym.hardware.drive.Drive.close` (zero torque, the drive disabled) and returns the
record up to that period: time series and timing (the measured period of each loop, deadline misses) with the
reason it ended. Writing it as a simulation's output folder and the ``smartgym session`` command are not done yet.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from smartgym.hardware.cia402 import State
from smartgym.hardware.drive import DriveError

__all__ = ["SessionRecord", "realtime", "run_session", "undo_realtime"]


@dataclass
class SessionRecord:
    """What a session recorded, one row per period run (``k`` periods): the nominal time t (s), the measurement
    (x rad, xdot rad/s, fresh), the torque commanded (N m), the drive's state (its code), the period measured
    from the previous loop's start (s; NaN for the first) and whether the loop started late (a deadline miss: it
    began after its deadline plus the ``late`` margin); ``timing`` sums them up, ``ended`` says why it stopped,
    ``realtime`` what the system granted."""

    rate: float
    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    fresh: np.ndarray
    torque: np.ndarray
    state: np.ndarray
    period: np.ndarray
    missed: np.ndarray
    ended: str = ""
    realtime: dict = field(default_factory=dict)

    @property
    def timing(self) -> dict:
        """``rate``, ``period_p99_us``, ``jitter_p99_us`` (|period - 1/rate|), ``deadline_misses``."""
        p = self.period[1:]
        p = p[np.isfinite(p)]
        if p.size == 0:
            return {"rate": self.rate, "period_p99_us": math.nan, "jitter_p99_us": math.nan, "deadline_misses": 0}
        return {
            "rate": self.rate,
            "period_p99_us": float(np.percentile(p, 99) * 1e6),
            "jitter_p99_us": float(np.percentile(np.abs(p - 1.0 / self.rate), 99) * 1e6),
            "deadline_misses": int(self.missed.sum()),
        }


def _threads() -> list[int]:
    """This process's threads (the bus's receiving threads take the TPDOs: they need the priority as much)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def realtime(priority: int = 50) -> dict:
    """SCHED_FIFO for every thread of this process and mlockall, where the system permits them; what was refused,
    and why (``{"sched_fifo": "granted" | "refused (...)", "mlockall": ...}``)."""
    granted = {}
    try:
        for tid in _threads():
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        granted["sched_fifo"] = "granted"
    except (OSError, AttributeError) as e:
        granted["sched_fifo"] = f"refused ({e})"
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
            raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        granted["mlockall"] = "granted"
    except (OSError, AttributeError) as e:
        granted["mlockall"] = f"refused ({e})"
    return granted


def undo_realtime(granted: dict) -> None:
    """Back to the default scheduler and unlocked memory, for what :func:`realtime` was granted."""
    if granted.get("sched_fifo") == "granted":
        for tid in _threads():
            with contextlib.suppress(OSError):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
    if granted.get("mlockall") == "granted":
        ctypes.CDLL(None).munlockall()


_realtime_for_loop = realtime


def _wait_until(deadline: float, spin: float) -> None:
    left = deadline - time.perf_counter() - spin
    if left > 0:
        time.sleep(left)
    while time.perf_counter() < deadline:
        pass


def run_session(runtime, drive, *, rate: float, duration: float, enable_timeout: float = 1.0,
                spin: float = 2e-4, late: float | None = None, miss_limit: int = 10,
                realtime: bool = True) -> SessionRecord:  # fmt: skip
    """Runs ``runtime`` (a :class:`smartgym.Runtime` whose control rate is ``rate``) on ``drive`` (configured
    here) at ``rate`` Hz for ``duration`` s (the module's docstring). ``late``: the margin past a deadline that is a
    miss (default: a quarter period). A drive that does not reach operation enabled within ``enable_timeout`` is a
    :class:`DriveError` (``drive: ...``), after the drive is closed."""
    period = 1.0 / rate
    if not math.isclose(runtime.dt, period, rel_tol=1e-9):
        raise ValueError(f"rate {rate:g} Hz is not the runtime's control rate {1.0 / runtime.dt:g} Hz")
    late = period / 4 if late is None else late
    n = int(round(duration * rate))
    t, x, xd, tq, pe = (np.full(n, math.nan) for _ in range(5))
    fresh, missed = np.zeros(n, bool), np.zeros(n, bool)
    state = np.zeros(n, np.int8)
    record = SessionRecord(rate, t, x, xd, fresh, tq, state, pe, missed)
    k = 0
    granted: dict = {}
    try:
        drive.configure()
        drive.write_torque(0.0)
        drive.poll(0.5 * period)
        drive.request(State.ENABLED)
        up = time.perf_counter() + enable_timeout
        while True:
            drive.write_torque(0.0)
            s = drive.poll(0.5 * period)
            if s == State.ENABLED:
                break
            if time.perf_counter() > up or drive.cause:
                reason = drive.cause or f"it reports {s.name} after {enable_timeout:g} s"
                raise DriveError("drive", f"node {drive.settings.node_id} did not enable: {reason}")
            time.sleep(period)
        granted = _realtime_for_loop() if realtime else {"sched_fifo": "not asked", "mlockall": "not asked"}
        record.realtime = granted
        gc_was = gc.isenabled()
        gc.disable()
        try:
            start = time.perf_counter()
            previous = math.nan
            misses = 0
            for k in range(n):  # noqa: B007 (k is the record's length after the loop)
                deadline = start + k * period
                _wait_until(deadline, spin)
                began = time.perf_counter()
                pe[k] = began - previous
                previous = began
                missed[k] = began > deadline + late
                misses = misses + 1 if missed[k] else 0
                s = drive.poll(0.5 * period)
                m = drive.read()
                tk = k * period
                f = m.force if math.isfinite(m.force) else 0.0  # no force channel: the controller is given 0
                tau = runtime.step(tk, m.x, m.xdot, f, fresh=m.fresh) if math.isfinite(m.x) else 0.0
                drive.write_torque(tau if s == State.ENABLED else 0.0)
                t[k], x[k], xd[k], fresh[k], tq[k], state[k] = tk, m.x, m.xdot, m.fresh, tau, int(s)
                if drive.cause:
                    record.ended = f"drive tripped: {drive.cause}"
                    k += 1
                    break
                if misses >= miss_limit:
                    record.ended = f"{misses} consecutive deadline misses"
                    k += 1
                    break
            else:
                k = n
                record.ended = "duration"
        finally:
            if gc_was:
                gc.enable()
    except KeyboardInterrupt:
        record.ended = "interrupted"
    finally:
        try:
            drive.close()
        finally:
            undo_realtime(granted)
    for name in ("t", "x", "xdot", "fresh", "torque", "state", "period", "missed"):
        setattr(record, name, getattr(record, name)[:k])
    return record
