"""Li & Horowitz Part II: force observer, PAA, projection, excitation and the supervisor's theorems."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from conftest import crank
from smartgym.circle import PeriodicFunction as P
from smartgym.circle.basis import PeriodicBasis
from smartgym.controllers import self_optimizing_kernels as k
from smartgym.controllers.self_optimizing import Adaptation, Bounds, SelfOptimizingController, Supervisor, Training
from smartgym.engine import ClosedLoop, run
from smartgym.engine.closed_loop import N_PLANT
from smartgym.users import AffineHillUser, DamperUser, Effort, RandomUser

X = np.linspace(0.0, 2 * math.pi, 64, endpoint=False)
# A user who can push at the paper's V_high = 6 rad/s (a/b > 6.8 everywhere), V* = a/2b in 3.4-5.8 rad/s.
A = P.fourier([36.0, 6.0], [3.0])
B = P.fourier([4.0, 0.3])
BOUNDS = Bounds(a_min=28.0, b_min=3.0, b_max=4.4)


def user(effort=None):
    return AffineHillUser(A, B, effort)


def controller(kind="fourier", size=5, rule="stochastic", **kw):
    sup = Supervisor(rule=rule, threshold=kw.pop("threshold", 1.0), seed=kw.pop("seed", 0))
    return SelfOptimizingController.design(
        crank(), PeriodicBasis(kind, size), BOUNDS, Adaptation(20.0, 0.05, 1.0), Training(), sup, **kw
    )


def state(c, y):
    """(rho, P, d, theta) views of the controller's part of the final state."""
    n = c.n_params
    rho, p, d, th, _ = (N_PLANT + i for i in k.state_offsets(n))
    return y[rho : rho + n], c.p_matrix(y), y[d : d + n], y[th : th + n]


def true_theta(c):
    """The truth in the basis: a, b are trigonometric polynomials of degree 1, exact in a Fourier basis."""
    return np.concatenate([c.basis.fit(X, A(X)), c.basis.fit(X, B(X))])


@pytest.fixture(scope="module")
def long_run():
    c = controller()
    loop = ClosedLoop(crank(), user(), c)
    return c, run(loop, 200.0, x0=0.0, xdot0=1.0)


def test_observer_output_is_the_filtered_user_force(long_run):
    """Eq. 11: F_f = lambda/(s + lambda) F, from x, xd and T only (eq. 12 with the NOTES.md erratum).
    Reference: the same first-order filter applied to the simulated true force by an adaptive solver."""
    c, tr = long_run
    t, F, Ff = tr.column("t")[:20001], tr.column("user_force")[:20001], tr.column("observed_force")[:20001]
    lam = c.adaptation.observer_rate
    force = CubicSpline(t, F)
    ref = solve_ivp(lambda s, f: lam * (force(s) - f), (0, t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-10).y[0]
    assert np.max(np.abs(Ff - ref)) < 1e-4 * np.max(np.abs(F))


def test_d_equals_P_theta_along_a_run():
    """Eq. 24: P(t) Theta and d(t) obey the same linear ODE from zero, so d = P Theta (Hill user, exact basis)."""
    c = controller()
    theta = true_theta(c)
    for T in (7.0, 31.0):
        tr = run(ClosedLoop(crank(), user(), c), T, x0=0.0, xdot0=1.0)
        _, Pm, d, _ = state(c, tr.final_state)
        assert np.linalg.norm(Pm @ theta - d) < 1e-6 * np.linalg.norm(d)


def test_training_field_excites(long_run):
    """Proposition 1: with the training field, int rho rho^T >= alpha I after T_max: the smallest
    eigenvalue of P becomes positive within the first training phase (T_max = T1 + T2)."""
    c = controller()
    T = round(c.training.t_max + 1.0, 3)  # a whole number of 1 ms periods
    tr = run(ClosedLoop(crank(), user(), c), T, x0=0.0, xdot0=1.0)
    _, Pm, _, _ = state(c, tr.final_state)
    early = run(ClosedLoop(crank(), user(), c), round(0.5 * c.training.t1, 3), x0=0.0, xdot0=1.0)
    _, P0, _, _ = state(c, early.final_state)
    r_after, r_early = np.linalg.eigvalsh(Pm).min(), np.linalg.eigvalsh(P0).min()
    assert r_after > 1e-3 * np.linalg.eigvalsh(Pm).max()
    assert r_after > 1000 * r_early  # half of T1: one velocity level only, nearly rank-deficient


def test_theorem1_tracking_and_convergence(long_run):
    """Theorem 1.2-1.3: e1 -> 0, and with training recurring (int r = inf) Theta_tilde -> 0."""
    c, tr = long_run
    _, _, _, theta = state(c, tr.final_state)
    a_hat, b_hat = c.hill_estimate(theta)
    assert np.max(np.abs(a_hat(X) - A(X)) / A(X)) < 1e-4
    assert np.max(np.abs(b_hat(X) - B(X)) / B(X)) < 1e-4
    e1 = tr.column("e1")
    assert np.sqrt(np.mean(e1[-20000:] ** 2)) < 1e-3


def test_last_control_phase_follows_the_true_optimum(long_run):
    """Theorem 2.3: in control the user exercises at V*(x) = a/2b (eq. 4, rho = 1)."""
    c, tr = long_run
    tail = slice(-5000, None)
    mode, x, xd = tr.column("mode")[tail], tr.column("x")[tail], tr.column("xdot")[tail]
    v_star = 0.5 * A(x) / B(x)
    assert np.all(mode == 1.0)
    assert np.max(np.abs(xd - v_star) / v_star) < 0.02


def test_projection_keeps_the_bounds_everywhere():
    """Eq. 21's projection with bounds that bind: b_max below the truth's maximum (4.3) forces the b
    estimate onto the boundary; it must stay within the bounds on the whole circle (checked exactly)."""
    tight = Bounds(a_min=28.0, b_min=3.0, b_max=4.1)
    for kind, size in (("fourier", 5), ("bspline", 8)):
        c = SelfOptimizingController.design(
            crank(), PeriodicBasis(kind, size), tight, Adaptation(20.0, 0.05, 5.0), Training(v_high=5.5), Supervisor()
        )
        tr = run(ClosedLoop(crank(), user(), c), 40.0, x0=0.0, xdot0=1.0)
        cols = [tr.columns.index(f"theta_{i}") for i in range(c.n_params)]
        nb = c.basis.size
        for row in tr.data[::500, cols]:
            lo_a, _ = c.basis.min_max(row[:nb])
            lo_b, hi_b = c.basis.min_max(row[nb:])
            assert lo_a >= tight.a_min - 1e-6 and lo_b >= tight.b_min - 1e-6 and hi_b <= tight.b_max + 1e-6
        _, hi_final = c.basis.min_max(tr.data[-1, cols][nb:])
        assert hi_final > tight.b_max - 0.05  # it did bind


def test_deterministic_rule_trains_finitely_often():
    """Theorem 2 (deterministic, eq. 35): after finitely many go_train, the state stays control."""
    c = controller(rule="deterministic", threshold=0.05)
    tr = run(ClosedLoop(crank(), user(), c), 200.0, x0=0.0, xdot0=1.0)
    mode, t = tr.column("mode"), tr.column("t")
    starts = t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]
    assert tr.final_discrete_state[k.Q_NTRAIN] <= 3
    assert np.all(mode[t > 100.0] == 1.0) and len(starts) <= 2


def test_stochastic_rule_trains_less_and_less_often():
    """Theorem 2 (stochastic, eq. 36): the probability of go_train vanishes as e_opt -> 0, so the second
    half of a run holds fewer training phases than the first."""
    c = controller(rule="stochastic", threshold=0.02, seed=3)
    tr = run(ClosedLoop(crank(), user(), c), 300.0, x0=0.0, xdot0=1.0)
    mode, t = tr.column("mode"), tr.column("t")
    starts = np.concatenate([[0.0], t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]])
    assert np.sum(starts < 150.0) > np.sum(starts >= 150.0)


def test_supervisor_goes_back_to_training_after_an_effort_change():
    """Sec. IV-C: a change of the Hill surface (effort 0.8 at t = 100 s, fatigue) moves the estimates during
    control, so that the commanded field and the estimate's optimum disagree (g1, eq. 34, evaluated over
    control phases: docs/errata.md); training resumes and the estimates converge to 0.8 a, 0.8 b."""
    # The bounds must hold for the fatigued user too (a_min <= 0.8 min a = 23.4): then Theorem 1's band,
    # (a_min - F_min)/b_max = 4.75 rad/s, caps the training field at V_high = 4.5 rad/s.
    c = SelfOptimizingController.design(
        crank(),
        PeriodicBasis("fourier", 5),
        Bounds(a_min=22.0, b_min=3.0, b_max=4.4),
        Adaptation(20.0, 0.05, 1.0),
        Training(v_high=4.5, v_low=2.5),
        Supervisor(rule="stochastic", threshold=0.02, seed=1),
    )
    tr = run(ClosedLoop(crank(), user(Effort("step", at=100.0, factor=0.8)), c), 300.0, x0=0.0, xdot0=1.0)
    mode, t, e_opt = tr.column("mode"), tr.column("t"), tr.column("e_opt")
    starts = t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]
    assert np.any((starts > 100.0) & (starts < 160.0))
    assert e_opt[(t > 100.0) & (t < 200.0)].max() > 10 * e_opt[(t > 60.0) & (t < 100.0)].max()
    _, _, _, theta = state(c, tr.final_state)
    a_hat, b_hat = c.hill_estimate(theta)
    assert np.max(np.abs(a_hat(X) - 0.8 * A(X)) / A(X)) < 0.02
    assert np.max(np.abs(b_hat(X) - 0.8 * B(X)) / B(X)) < 0.02


@settings(max_examples=15, deadline=None)
@given(
    st.one_of(
        st.builds(RandomUser, st.floats(0.0, 60.0), st.floats(0.1, 4.0), st.integers(0, 2**31)),
        st.builds(DamperUser, st.floats(0.0, 10.0)),
    ),
    st.floats(-2.0, 6.0),
)
def test_passive_for_any_user_force(u, xdot0):
    """Theorem 1.1: passive for any force, since the projection keeps F_d_hat V_d > 0 (Appendix I)."""
    c = controller()
    tr = run(ClosedLoop(crank(), u, c), 6.0, x0=0.0, xdot0=xdot0)
    supplied, stored = tr.column("supplied_energy"), tr.column("stored_energy")
    assert supplied.min() + stored[0] >= -1e-8 * max(1.0, stored[0], np.abs(supplied).max())


SCENARIO = """
name = "so"
[simulation]
duration = 2.0
[machine]
kind = "rotary"
inertia = 0.5
[user]
kind = "hill"
a = 36.0
b = 4.0
[controller]
kind = "self_optimizing"
[controller.bounds]
a_min = 28.0
b_min = 3.0
b_max = 4.4
"""


@pytest.mark.parametrize(
    "extra, key, fragment",
    [
        # Theorem 1: V_d < (a_min - F_min)/b_max = (28 - 1.4)/4.4 = 6.05 rad/s; V_high = 7 is outside
        ("[controller.training]\nv_high = 7.0", "controller.training.v_high", "Theorem 1"),
        ("[controller.training]\nv_high = 2.0", "controller.training.v_low", "v_high > v_low"),
        ('[controller.basis]\nkind = "bspline"\nsize = 3', "controller.basis.size", ">= 4"),
        ('[reference]\nkind = "constant"\nvalue = 3.0', "reference.kind", "own reference"),
    ],
)
def test_bad_self_optimizing_scenarios_name_the_key(extra, key, fragment):
    """Parameters are validated at the edge: each error names the scenario key and what is wrong."""
    from smartgym import ScenarioError, parse_scenario
    from smartgym.build import build

    with pytest.raises(ScenarioError) as err:
        build(parse_scenario(SCENARIO + extra))
    assert err.value.key == key and fragment in str(err.value)


def test_b_bounds_must_be_ordered():
    from smartgym import ScenarioError, parse_scenario
    from smartgym.build import build

    with pytest.raises(ScenarioError) as err:
        build(parse_scenario(SCENARIO.replace("b_max = 4.4", "b_max = 2.0")))
    assert err.value.key == "controller.bounds.b_max"
