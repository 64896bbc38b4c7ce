"""Faults from the first sample on: every fault kind x signal x start (t = 0, mid-run, the last sample, longer than
the run, overlapping) x safe state x built-in controller, sampled at 1 kHz behind the supervisor (docs/reliability.md,
"What is guaranteed").

Reference values, each derived from the supervisor's rules (smartgym.engine.safety) and the machine's physics:

- **Detection.** A non-finite value, or a user torque outside the sensor's range, is seen at the sample it appears
  in, the first one included. A jump (a spike or a bias of a size no motion within the acceleration bound can
  make) is seen at its first sample when a sample before it exists; at t = 0 there is none, so it is seen at the
  second sample, t = dt, when the two disagree. A constant position offset from t = 0 is invisible (positions are
  only compared with each other and with velocities). A lost or frozen sensor is seen when ``watchdog_timeout``
  has passed since the last accepted sample, or since the run's first sample when none was ever accepted: within
  one period of ``start + timeout``.
- **The safe state takes energy out or does nothing.** Over every control period spent in the safe state the
  motor's true work ``T_k (x_k+1 - x_k)`` is <= 0 (rounding aside), for the brake whatever the passivity layer.
- **Eq. 7 with the layer.** Part I eq. 7, ``int F xd >= -E(0)``, to the tank's tolerance and the integrator's
  energy error (:func:`test_safety.tank_tolerance`, :func:`test_safety.integration_error`); for the elbow, whose
  motor has no stored energy to give, the motor's net work never exceeds 0 by more than that tolerance.
- **The limits.** The torque limit at every sample; the safe state, once entered, held to the end (no reset is
  scheduled).
"""

from __future__ import annotations

import numpy as np
import pytest

import smartgym
from smartgym.build import build
from smartgym.simulate import run_plan
from test_safety import ENCODER, SAFETY, WATCHDOG, integration_error, scenario, tank_tolerance

DURATION = 1.0
DT = 1e-3
MID = 0.5
LONG = 10.0  # a fault that outlasts the run
#: (kind, signal, size): sizes that no motion of the built-in machines can make in a period, so that a jump
#: is implausible; a force spike of 100 N m is outside every built-in sensor's range
#: of either sign: a velocity read backwards is what turns a brake into a motor
JUMPS = [("spike", "position", 0.2), ("spike", "velocity", 5.0), ("spike", "all", 0.2), ("bias", "position", 0.2),
         ("bias", "velocity", 5.0), ("bias", "all", 5.0), ("spike", "position", -0.2), ("spike", "velocity", -5.0),
         ("bias", "velocity", -5.0), ("bias", "all", -5.0)]  # fmt: skip
UNSEEN = [("delay", "position", 0.002), ("delay", "velocity", 0.002), ("delay", "force", 0.002),
          ("delay", "all", 0.002), ("quantization", "position", ENCODER), ("quantization", "velocity", 0.01),
          ("quantization", "force", 0.05), ("quantization", "all", ENCODER), ("torque_saturation", "torque", 2.0),
          ("bias", "force", 0.5)]  # fmt: skip


def fault_cases():
    """(faults, expected first detection time or None, or "any" when a check may or may not see it)."""
    cases = []
    for start in (0.0, MID, DURATION):
        # one sample, or to the run's end
        for duration in (DT, LONG):
            for signal in ("position", "velocity", "force", "all"):
                cases.append(([dict(kind="nan", signal=signal, start=start, duration=duration)], start))
            cases.append(([dict(kind="spike", signal="force", start=start, duration=duration, size=100.0)], start))
            for kind, signal, size in JUMPS:
                seen = start if start > 0.0 else DT  # at t = 0, seen when the second sample disagrees
                if start == 0.0 and duration == LONG and signal != "velocity" and abs(size) < 1.0:
                    # from the first sample to the end: a constant position offset is invisible, and the small
                    # velocity offset of "all" is near what the position check can tell
                    seen = None if signal == "position" else "any"
                cases.append(([dict(kind=kind, signal=signal, start=start, duration=duration, size=size)], seen))
        for kind in ("dropout", "stale"):
            for duration in (0.003, 0.05, LONG):
                seen = start + WATCHDOG if duration > WATCHDOG and start + WATCHDOG <= DURATION else None
                cases.append(([dict(kind=kind, signal="all", start=start, duration=duration)], seen))
        for kind, signal, size in UNSEEN:
            seen = "any" if kind == "delay" else None
            cases.append(([dict(kind=kind, signal=signal, start=start, duration=LONG, size=size)], seen))
    # overlapping faults: the first one to become observable is the one detected (a spike at t = 0 with every
    # sample lost: no fresh sample ever comes, and the watchdog counts from the run's first sample)
    cases += [
        (
            [
                dict(kind="spike", signal="position", start=0.0, duration=DT, size=0.2),
                dict(kind="dropout", signal="all", start=0.0, duration=LONG),
            ],
            WATCHDOG,
        ),  # fmt: skip
        (
            [
                dict(kind="bias", signal="velocity", start=0.0, duration=LONG, size=5.0),
                dict(kind="torque_saturation", signal="torque", start=0.0, duration=LONG, size=2.0),
            ],
            DT,
        ),  # fmt: skip
        (
            [
                dict(kind="stale", signal="all", start=MID, duration=LONG),
                dict(kind="nan", signal="velocity", start=MID + 0.002, duration=DT),
            ],
            MID + WATCHDOG,
        ),  # fmt: skip
        (
            [
                dict(kind="delay", signal="all", start=0.0, duration=LONG, size=0.002),
                dict(kind="bias", signal="velocity", start=MID, duration=LONG, size=5.0),
            ],
            "any",
        ),  # fmt: skip
    ]
    return cases


CASES = fault_cases()
SETUPS = [("zero_torque", "tank"), ("brake", "tank"), ("brake", "off")]


def run_case(name, faults, safe_state, passivity):
    plan = build(scenario(name, faults, duration=DURATION, safe_state=safe_state, brake_gain=2.0, passivity=passivity))
    return plan, run_plan(plan)


@pytest.mark.parametrize(("safe_state", "passivity"), SETUPS)
@pytest.mark.parametrize("name", list(SAFETY))
def test_every_fault_schedule_from_the_first_sample(name, safe_state, passivity):
    """The module's reference values, over every fault case for one controller and one safe state."""
    failures = []
    brake_work = []
    for faults, seen in CASES:
        plan, traj = run_case(name, faults, safe_state, passivity)
        col = traj.column
        t, state, torque = col("t"), col("safety_state"), col("motor_torque")
        x = col("x")
        events = [e for e in smartgym.engine.safety.events(traj.io) if e["cause"] not in ("reset", "start")]
        label = f"{[(f['kind'], f['signal'], f['start'], f['duration']) for f in faults]}"
        # detection
        if seen is None and events:
            failures.append(f"{label}: unexpected alarm {events[0]}")
        if seen not in (None, "any"):
            if not events:
                failures.append(f"{label}: not detected (expected at {seen})")
            elif not seen - 1e-9 <= events[0]["time"] <= seen + DT * (1 + 1e-9):
                failures.append(f"{label}: detected at {events[0]['time']}, expected at {seen} (+ one period)")
        if events:
            first = events[0]["time"]
            if not np.all(state[t >= first - 1e-12] == 1.0):
                failures.append(f"{label}: the safe state was left")
        # the torque limit, and the safe state's work over each of its periods
        limit = SAFETY[name]["torque_limit"]
        if not np.all(np.abs(torque) <= limit * (1 + 1e-12)):
            failures.append(f"{label}: torque limit broken ({np.abs(torque).max()})")
        safe = state[:-1] == 1.0
        work = torque[:-1] * np.diff(x)
        if np.any(work[safe] > 1e-12):
            failures.append(f"{label}: the safe state gave {work[safe].max():.3g} J in one period")
        if safe_state == "brake":
            brake_work.append(float(np.sum(work[safe])))
        # eq. 7 with the layer
        if passivity == "tank":
            quantized = [
                f["size"] for f in faults if f["kind"] == "quantization" and f["signal"] in ("position", "all")
            ]
            tol = tank_tolerance(torque, max(quantized + [0.0]))
            supplied, motor = col("supplied_energy"), col("motor_work")
            if name == "elbow-icl":
                if not np.all(-motor <= tol + 1e-9):
                    failures.append(f"{label}: the elbow's motor gave {(-motor).max():.3g} J")
            else:
                tol += integration_error(plan.loop.machine, x, col("xdot"), supplied, motor)
                stored0 = col("stored_energy")[0]
                margin = float(np.min(supplied)) + stored0
                if margin < -tol:
                    failures.append(f"{label}: eq. 7 broken, margin {margin:.3g} J (tolerance {tol:.2g})")
    assert not failures, f"{len(failures)} of {len(CASES)} cases:\n" + "\n".join(failures[:40])
    if safe_state == "brake" and name != "elbow-icl":
        # the brake acts on trusted samples: it is not a zero torque by another name. (The elbow's brake never
        # acts here: its dead band, what the arm's least inertia, 0.09 kg m^2, and every torque at its bound can
        # change in a period, plus the position tolerance, is 1.0 rad/s at 1 kHz, above the curl's speed.)
        assert min(brake_work) < -1e-3, min(brake_work)


def test_the_cases_cover_every_kind_signal_and_start():
    """The matrix holds every fault kind on every signal it applies to, at t = 0, mid-run and the last sample, and
    faults longer than the run and overlapping ones."""
    kinds = {(f["kind"], f["signal"]) for faults, _ in CASES for f in faults}
    for kind in smartgym.engine.safety.FAULT_KINDS:
        signals = ("torque",) if kind == "torque_saturation" else ("position", "velocity", "force", "all")
        if kind in ("dropout", "stale"):
            signals = ("all",)  # they act on the whole frame
        for signal in signals:
            assert (kind, signal) in kinds, (kind, signal)
    starts = {f["start"] for faults, _ in CASES for f in faults}
    assert {0.0, MID, DURATION} <= starts
    assert any(f["start"] + f["duration"] > DURATION for faults, _ in CASES for f in faults)
    assert any(len(faults) > 1 for faults, _ in CASES)
