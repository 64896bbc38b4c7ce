"""Every law and every discrete update sees only what the machine measured (smartgym.engine.closed_loop's
``update`` contract): never the simulated truth.

Reference values: a position sensor with a constant offset b from t = 0 passes every plausibility check (a
constant offset is invisible to checks that compare positions with each other and with velocities: docs/
reliability.md), so the supervised position is the true one plus b at every sample. What a controller stores of the
position is therefore the true position at that sample plus b, exactly; the true position alone would mean the
controller read the simulation's state, which no machine has.
"""

from __future__ import annotations

import numpy as np

from smartgym.build import build
from smartgym.engine.safety import events
from smartgym.families.icl import kernels as icl
from smartgym.families.rise import kernels as rise
from smartgym.simulate import run_plan
from test_safety import scenario

OFFSET = 0.05  # rad


def _run(name, duration):
    bias = dict(kind="bias", signal="position", start=0.0, duration=1e9, size=OFFSET)
    plan = build(scenario(name, [bias], duration=duration))
    traj = run_plan(plan)
    assert not events(traj.io), "the offset must go unseen"
    return plan, traj


def test_rise_search_window_starts_on_the_measured_position():
    """Kapadia Sec. V's averaging window starts at the measured position (``Q_X0``) at the window's start time
    (``Q_T0``): the true position there plus the sensor's offset."""
    plan, traj = _run("kapadia-sec6", 0.9)  # settling to 0.5 s, then a window of at least 0.5 s
    q = traj.final_discrete_state
    assert q[rise.Q_PHASE] == rise.AVERAGING and q[rise.Q_T0] > 0.0
    t = traj.column("t")
    i = int(np.argmin(np.abs(t - q[rise.Q_T0])))
    assert abs(t[i] - q[rise.Q_T0]) < 1e-9
    x = traj.column("x")[i]
    assert abs(q[rise.Q_X0] - (x + OFFSET)) <= 1e-12 * (1.0 + abs(x)), (q[rise.Q_X0], x)


def test_icl_history_stores_the_measured_position():
    """Allen et al.'s history stack is filled from the ring buffer of past samples (eqs. 19-20): its newest entry,
    the sample at the run's last update (t = duration), holds the measured position, the true one plus the
    offset."""
    plan, traj = _run("elbow-icl", 2.0)
    cp = plan.loop.controller.pack()
    q = traj.final_discrete_state
    head = int(q[icl.Q_RING_HEAD])
    row = int(cp[icl.O_RING]) + head * icl.RING_WIDTH
    x_end = traj.column("x")[-1]
    assert abs(q[row + 1] - (x_end + OFFSET)) <= 1e-12, (q[row + 1], x_end)
