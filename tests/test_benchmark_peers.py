"""The benchmark's peers integrate the same closed loop as smartgym (benchmarks/peers_part1.py).

Short runs, no timing: each independent implementation of the Part I loop of ``crank-part1`` (written
from the paper, not from smartgym's kernels) must follow smartgym's trajectory. The fixed-step RK4
peers take the same steps, so they agree to rounding; the adaptive RK45 ones to their tolerance. Agreement
alone would also pass if both copied the same mistake, so the model the peers and smartgym share is checked
against values derived from the scenario's file and Part I, and the numpy peer against Theorem 2.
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


#: the scenario's Part I model, from crank-part1.toml: M = 0.5 + 0.08 cos x + 0.03 sin x, a = 20 + 4 cos x + 2 sin x,
#: b = 4 + 0.5 cos x, M2 = 1; evaluated here on 2^18 points for the extremes of Part I's Assumption 1
_X = np.linspace(0.0, 2.0 * np.pi, 2**18, endpoint=False)
_M = 0.5 + 0.08 * np.cos(_X) + 0.03 * np.sin(_X)
_A = 20.0 + 4.0 * np.cos(_X) + 2.0 * np.sin(_X)
_B = 4.0 + 0.5 * np.cos(_X)
EBAR = 1.25 * float(np.max(0.5 * _M * (_A / (2.0 * _B)) ** 2))  # eqs. 13-14 with the scenario's margin 0.25
P_MIN = float(np.min(_A * _A / (4.0 * _B)))  # F_d V_d = (a/2)(a/2b) on the optimal field (eq. 6, Assumption 1)


def test_peers_and_smartgym_model_the_paper_scenario(peers, plan):
    """Reference values from crank-part1.toml and Part I, derived here, for the peers and for smartgym: M(0) = 0.58
    and M(pi/2) = 0.53 kg m^2; V_d = a/(2b) (eq. 6, rho = 1) = 24/9 rad/s at x = 0 and 22/8 at pi/2; Ebar =
    1.25 max_x 1/2 M V_d^2 (eqs. 13-14), here on 2^18 points, to 1e-5 (the peers and smartgym take it on 1024
    points); v2(0) = V_d2(0) = sqrt((2 Ebar - M(0) V_d(0)^2) / M2) (eq. 14, the flywheel started on its field)."""
    c = plan.loop.controller
    x = np.array([0.0, np.pi / 2])
    for m in (peers.inertia(x)[0], plan.loop.machine.inertia(x)):
        np.testing.assert_allclose(m, [0.58, 0.53], rtol=1e-14)
    for v in (peers.desired_velocity(x)[0], c.field(x)):
        np.testing.assert_allclose(v, [24.0 / 9.0, 22.0 / 8.0], rtol=1e-14)
    assert peers.EBAR == pytest.approx(EBAR, rel=1e-5) and c.energy == pytest.approx(EBAR, rel=1e-5)
    v2_0 = math.sqrt(2.0 * EBAR - 0.58 * (24.0 / 9.0) ** 2)
    assert peers.flywheel_v0() == pytest.approx(v2_0, rel=1e-5)
    assert c.initial_state(0.0, 1.0)[0] == pytest.approx(v2_0, rel=1e-5)


def test_the_numpy_peer_meets_theorem_2(peers):
    """The peer checked against the paper rather than against smartgym: Part I Theorem 2.3, ||e(t)||_Ma <=
    ||e(0)||_Ma exp(-zeta t / 2) with zeta = P_min / Ebar (the statement; NOTES.md erratum), e = (xd - V_d(x),
    v2 - V_d2(x)), Ma = diag(M, M2). From xd(0) = 1 rad/s, ||e(0)||_Ma = sqrt(0.58) (24/9 - 1) = 1.27, and
    zeta = 16.89 / 2.800 = 6.03 1/s: after 2 s the bound is 0.24% of that."""
    t, x, xdot, v2 = peers.plain_numpy_rk4(DURATION)
    m = 0.5 + 0.08 * np.cos(x) + 0.03 * np.sin(x)
    a, b = 20.0 + 4.0 * np.cos(x) + 2.0 * np.sin(x), 4.0 + 0.5 * np.cos(x)
    vd = a / (2.0 * b)
    vd2 = np.sqrt(2.0 * peers.EBAR - m * vd * vd)  # the peer's Ebar (the test above: the paper's to 1e-5)
    err = np.sqrt(m * (xdot - vd) ** 2 + (v2 - vd2) ** 2)
    assert err[0] == pytest.approx(math.sqrt(0.58) * (24.0 / 9.0 - 1.0), rel=1e-5)
    zeta = P_MIN / peers.EBAR
    assert zeta == pytest.approx(6.0324, abs=1e-4)
    assert np.all(err <= err[0] * np.exp(-0.5 * zeta * t) * (1.0 + 1e-5))
    assert err[-1] < 0.5 * err[0] * math.exp(-0.5 * zeta * t[-1])  # and the bound is not vacuous here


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
