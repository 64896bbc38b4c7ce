"""The benchmark's peers integrate the same closed loop as smartgym (benchmarks/peers_part1.py).

Short runs, no timing: each independent implementation of the Part I loop of ``crank-part1`` (written
from the paper, not from smartgym's kernels) must follow smartgym's trajectory. The fixed-step RK4
peers take the same steps, so they agree to rounding; the adaptive RK45 ones to their tolerance.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import smartgym
from smartgym.build import build
from smartgym.engine import run

DURATION = 2.0  # simulated s
PEERS_FILE = Path(__file__).resolve().parents[1] / "benchmarks" / "peers_part1.py"


@pytest.fixture(scope="module")
def peers():
    spec = importlib.util.spec_from_file_location("peers_part1", PEERS_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def plan():
    return build(smartgym.load_scenario(smartgym.builtin_path("crank-part1")))


@pytest.fixture(scope="module")
def reference(plan):
    traj = run(
        plan.loop,
        DURATION,
        mode=plan.mode,
        control_rate=plan.control_rate,
        substeps=plan.substeps,
        x0=plan.x0,
        xdot0=plan.xdot0,
    )
    return traj.column("t"), traj.column("x"), traj.column("xdot"), traj.column("flywheel_velocity")


def test_peers_model_the_scenario(peers, plan):
    """The numbers the peers hard-code are the scenario's (benchmark and scenario cannot drift apart)."""
    c = plan.loop.controller
    assert plan.mode == "continuous" and plan.control_rate == peers.RATE and plan.substeps == 1
    assert plan.duration == peers.DURATION
    assert (plan.x0, plan.xdot0) == (peers.X0, peers.XD0)
    assert c.kind == "dynamic_damping"
    assert (c.flywheel_inertia, c.gamma) == (peers.M2, peers.GAMMA)
    assert peers.EBAR == pytest.approx(c.energy, rel=1e-14)
    assert peers.flywheel_v0() == pytest.approx(c.initial_state(plan.x0, plan.xdot0)[0], rel=1e-14)
    x = np.linspace(0.0, 6.0, 13)
    np.testing.assert_allclose(peers.inertia(x)[0], plan.loop.machine.inertia(x), rtol=1e-14)
    np.testing.assert_allclose(peers.desired_velocity(x)[0], c.field(x), rtol=1e-14)


def check(peer_result, reference, tol):
    t, x, xdot, v2 = peer_result
    rt, rx, rxdot, rv2 = reference
    assert len(t) == len(rt) == int(round(DURATION * 1000)) + 1
    np.testing.assert_allclose(t, rt, rtol=0.0, atol=1e-12)
    for name, a, b in (("x", x, rx), ("xdot", xdot, rxdot), ("v2", v2, rv2)):
        err = float(np.max(np.abs(a - b)))
        assert err <= tol, f"{name}: max |peer - smartgym| = {err:.3g} > {tol:g}"


def test_plain_numpy_rk4_agrees(peers, reference):
    check(peers.plain_numpy_rk4(DURATION), reference, 1e-8)


def test_numba_limit_agrees(peers, reference):
    pytest.importorskip("numba")
    check(peers.numba_limit(DURATION), reference, 1e-8)


def test_scipy_solve_ivp_agrees(peers, reference):
    check(peers.scipy_solve_ivp(DURATION), reference, 1e-4)


def test_python_control_agrees(peers, reference):
    pytest.importorskip("control")
    check(peers.python_control(DURATION), reference, 1e-4)


def test_paper_rhs_matches_the_compiled_scalar_form(peers):
    """The matrix transcription (numpy, solve_ivp, python-control) and the scalar one (numba) agree."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = np.array([rng.uniform(0.0, 2 * np.pi), rng.uniform(-1.0, 5.0), rng.uniform(0.5, 3.0)])
        a = peers.paper_rhs(0.0, y)
        b = peers.numba_limit_rhs(*y)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
