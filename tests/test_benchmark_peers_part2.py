"""The Part II benchmark's numpy peer integrates the same closed loop as smartgym (benchmarks/peers_part2.py).

Short runs, no timing. The peer is an independent transcription of the papers (not of smartgym's kernels) of
the self-optimizing loop of ``crank-part2`` with ``controller.basis.size=10`` in its first training phase. It
takes the same RK4 steps, so it must follow smartgym's trajectory to rounding. The run lasts 1.5 s so that it
covers the first activation of the projection (the b_hat block reaches a bound at t = 1.21 s) and the
per-period restore step, not only the free adaptation: both implementations agree to ~1e-14 there too (the
projection onto the tangent cone is unique, whatever NNLS solver finds it), so no looser tolerance is needed.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import smartgym
from smartgym.build import build
from smartgym.engine import run
from smartgym.engine.plant import N_PLANT
from smartgym.scenarios.loader import load_scenario

DURATION = 1.5  # simulated s: past the projection's first activation at 1.21 s
PEERS_FILE = Path(__file__).resolve().parents[1] / "benchmarks" / "peers_part2.py"
OVERRIDES = ["controller.basis.size=10"]


@pytest.fixture(scope="module")
def peers():
    spec = importlib.util.spec_from_file_location("peers_part2", PEERS_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def plan():
    return build(load_scenario(smartgym.builtin_path("crank-part2"), OVERRIDES))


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
    theta = np.column_stack([traj.column(f"theta_{i}") for i in range(plan.loop.controller.n_params)])
    return traj.column("t"), traj.column("x"), traj.column("xdot"), traj.column("flywheel_velocity"), theta


def test_peer_models_the_scenario(peers, plan):
    """The numbers the peer hard-codes are the scenario's (benchmark and scenario cannot drift apart)."""
    c = plan.loop.controller
    user = plan.loop.user
    assert plan.mode == "continuous" and plan.control_rate == peers.RATE and plan.substeps == 1
    assert plan.duration == peers.DURATION
    assert (plan.x0, plan.xdot0) == (peers.X0, peers.XD0)
    assert math.isinf(plan.loop.machine.torque_limit)
    x = np.linspace(0.0, 6.0, 13)
    np.testing.assert_allclose(peers.inertia(x)[0], plan.loop.machine.inertia(x), rtol=1e-14)
    # the truth, with its fluctuating effort
    e = user.effort
    assert (e.kind, e.amplitude, e.bandwidth, e.components, e.seed) == (
        "fluctuating",
        peers.EFFORT_AMPLITUDE,
        peers.EFFORT_BANDWIDTH,
        peers.EFFORT_COMPONENTS,
        peers.EFFORT_SEED,
    )
    a, b = peers.true_hill(x)
    np.testing.assert_allclose(user.hill(x, 2.0 * np.ones_like(x)), a - 2.0 * b, rtol=1e-14)
    a1, b1 = peers.true_hill(1.0)
    for t in (0.0, 0.7, 3.3, 41.0, 250.0):
        assert user.force(t, 1.0, 3.0) == pytest.approx(peers.effort(t) * (a1 - 3.0 * b1), rel=1e-13)
    # the controller's design
    assert c.kind == "self_optimizing" and c.supervisor.rule == "stochastic"
    assert (c.basis.kind, c.basis.size, c.basis.grid_points) == ("fourier", peers.N, peers.G)
    assert (c.bounds.a_min, c.bounds.b_min, c.bounds.b_max) == (peers.A_MIN, peers.B_MIN, peers.B_MAX)
    assert c.f_min == pytest.approx(peers.F_MIN, rel=1e-15) and c.v_band == pytest.approx(peers.V_BAND, rel=1e-15)
    ad, tr = c.adaptation, c.training
    assert (ad.observer_rate, ad.forgetting, ad.gain) == (peers.LAM, peers.LAM_F, peers.MU)
    assert (tr.v_high, tr.v_low, tr.turns, tr.filter_rate) == (peers.V_HIGH, peers.V_LOW, peers.TURNS, peers.LAM_L)
    assert (tr.t1, tr.t2, tr.t_max) == (peers.T1, peers.T2, peers.T_MAX)
    assert (c.flywheel_inertia, c.gamma, c.rho) == (peers.M2, peers.GAMMA, peers.RHO)
    assert peers.EBAR == pytest.approx(c.energy, rel=1e-14)
    np.testing.assert_allclose(peers.initial_theta(), c.theta0, rtol=0.0, atol=1e-12)  # lstsq leaves ~1e-14
    np.testing.assert_allclose(peers.basis(x), c.basis.values(x), rtol=0.0, atol=1e-15)
    # the initial state: x, xd, flywheel, observer filter (the ledger states are smartgym's own)
    z = c.initial_state(plan.x0, plan.xdot0)
    y = peers.initial_state()
    assert (y[peers.I_V2], y[peers.I_W]) == pytest.approx((z[0], z[1]), rel=1e-15)
    # the first supervisor event ends the phase the peer models
    assert c.next_event(c.initial_discrete_state()) == pytest.approx(peers.T_MAX, rel=1e-15)


def test_projection_set_is_smartgyms(peers, plan):
    """The peer's facet construction (margin, slacks, restore) is the set smartgym documents and keeps."""
    basis = plan.loop.controller.basis
    rng = np.random.default_rng(7)
    moved_cases = 0
    for _ in range(10):
        theta = np.zeros(peers.N)
        theta[0] = 3.7 * math.sqrt(2 * math.pi)
        theta[1:] = rng.normal(scale=1.5, size=peers.N - 1) / np.arange(1, peers.N)
        lo, hi = peers.B_MIN, peers.B_MAX
        assert peers.margin(theta) == pytest.approx(basis.margin(theta), rel=1e-13)
        assert peers.facet_slacks(theta, lo, hi).min() == pytest.approx(basis.slack(theta, lo, hi), abs=1e-13)
        restored, moved = peers.restore(theta, lo, hi)
        expected, expected_moved = basis.restore(theta, lo, hi)
        assert moved == expected_moved
        np.testing.assert_allclose(restored, expected, rtol=0.0, atol=1e-12)
        moved_cases += moved
    assert moved_cases >= 5  # most of these estimates leave [b_min, b_max] somewhere and are restored


def test_plain_numpy_follows_smartgym(peers, reference):
    res = peers.plain_numpy_rk4(DURATION)
    rt, rx, rxdot, rv2, rtheta = reference
    assert len(res.t) == len(rt) == int(round(DURATION * 1000)) + 1
    np.testing.assert_allclose(res.t, rt, rtol=0.0, atol=1e-12)
    assert res.projection_start is not None and 1.0 < res.projection_start < DURATION  # the bound was reached
    for name, a, b, tol in (
        ("x", res.x, rx, 1e-8),
        ("xdot", res.xdot, rxdot, 1e-8),
        ("v2", res.v2, rv2, 1e-8),
        ("theta", res.theta, rtheta, 1e-8),
    ):
        err = float(np.max(np.abs(a - b)))
        assert err <= tol, f"{name}: max |peer - smartgym| = {err:.3g} > {tol:g}"


def test_peer_rhs_matches_smartgyms_rhs_at_the_start(peers, plan):
    """One evaluation of the closed loop at t = 0 (before any state has moved): the same derivatives."""
    c = plan.loop.controller
    loop = plan.loop
    from smartgym.engine.simulator import initial_state
    from smartgym.families.self_optimizing.kernels import state_offsets

    y = initial_state(loop, plan.x0, plan.xdot0)
    dy = np.empty_like(y)
    out = np.zeros(4 + len(c.output_columns) + c.scratch_size)
    c.rhs(0.0, y, dy, loop.machine.pack(), loop.user.pack(), c.pack(), c.initial_discrete_state(), out, False)
    mine = peers.paper_rhs(0.0, peers.initial_state())
    n = c.n_params
    rho, _, d, th, lw = (N_PLANT + i for i in state_offsets(n))
    np.testing.assert_allclose(
        mine[: peers.I_RHO], [dy[0], dy[1], dy[N_PLANT], dy[N_PLANT + 1]], rtol=1e-13, atol=1e-13
    )
    np.testing.assert_allclose(mine[peers.I_RHO : peers.I_P], dy[rho : rho + n], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(mine[peers.I_TH : peers.I_L], dy[th : th + n], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(mine[peers.I_L :], dy[lw : lw + 2], rtol=1e-13, atol=1e-13)
