"""Passivity (Part I eq. 7, Theorem 2.1) for users that ignore the Hill model: hypothesis-generated."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, target
from hypothesis import strategies as st

from conftest import dd_loop
from smartgym.circle import PeriodicFunction as P
from smartgym.engine import ClosedLoop, run
from smartgym.machines import RotaryMachine
from smartgym.users import AffineHillUser, DamperUser, RandomUser, RecordedUser

machines = st.builds(
    lambda m0, c1, s1: RotaryMachine(P.fourier([m0, c1 * m0], [s1 * m0])),
    st.floats(0.1, 1.0),
    st.floats(-0.4, 0.4),
    st.floats(-0.4, 0.4),
)
hills = st.builds(
    lambda a0, a1, b0, b1: AffineHillUser(P.fourier([a0, a1 * a0]), P.fourier([b0, b1 * b0])),
    st.floats(5.0, 40.0),
    st.floats(-0.5, 0.5),
    st.floats(1.0, 8.0),
    st.floats(-0.5, 0.5),
)
recorded = st.lists(st.floats(-60.0, 60.0), min_size=2, max_size=30).map(
    lambda f: RecordedUser(tuple(np.linspace(0.0, 4.0, len(f))), tuple(f))
)
users = st.one_of(
    st.builds(RandomUser, st.floats(0.0, 80.0), st.floats(0.05, 5.0), st.integers(0, 2**31)),
    st.builds(DamperUser, st.floats(0.0, 20.0)),
    recorded,
)


@given(
    machines,
    hills,
    users,
    st.floats(-3.0, 6.0),
    st.floats(0.0, 5.0),
    st.sampled_from(["pvfc", "dynamic_damping"]),
)
def test_supplied_energy_never_below_minus_initial_stored(machine, hill, user, xdot0, gamma, kind):
    """int_0^t F xd >= -kappa_a(0) for ANY force (eq. 7): the controller stores and dissipates only.

    The theorem is one of continuous time, so the RK4 step must resolve the PVFC coupling, whose rate is
    at most 4 gamma Ebar (eq. 29): the step is chosen so that this rate times the step stays below 0.05."""
    design = dd_loop(machine=machine, user=hill, kind=kind, gamma=gamma).controller
    substeps = max(1, math.ceil(4 * gamma * design.energy * 1e-3 / 0.05))
    tr = run(ClosedLoop(machine, user, design), 4.0, substeps=substeps, x0=0.0, xdot0=xdot0)
    supplied, stored = tr.column("supplied_energy"), tr.column("stored_energy")
    margin = supplied.min() + stored[0]
    target(-float(margin / max(stored[0], 1e-9)), label="relative passivity margin (lower is worse)")
    scale = max(1.0, stored[0], np.abs(supplied).max())
    assert margin >= -1e-8 * scale
