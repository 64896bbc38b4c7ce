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
from smartgym.engine import ClosedLoop, run
from smartgym.engine.closed_loop import N_PLANT
from smartgym.families.self_optimizing import kernels as k
from smartgym.families.self_optimizing.design import Adaptation, Bounds, SelfOptimizingController, Supervisor, Training
from smartgym.users import AffineHillUser, DamperUser, Effort, RandomUser

X = np.linspace(0.0, 2 * math.pi, 64, endpoint=False)
# A user who can push at the paper's V_high = 6 rad/s: a/b in 7.82-10.06 over the circle, so V* = a/2b (Part I eq. 6,
# rho = 1: dJ/dxd = a - 2 b xd = 0) in 3.91-5.03 rad/s, and the optimal power a^2/4b in 57-107 W.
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
    half of a run holds fewer training phases than the first. A statement about a random process (zeta_k of
    eq. 36): one seed shows it or not by chance, so it is checked on the total over five seeds, and no seed may
    train more in its second half than in its first."""
    first = second = 0
    for seed in (3, 4, 5, 6, 7):
        c = controller(rule="stochastic", threshold=0.02, seed=seed)
        tr = run(ClosedLoop(crank(), user(), c), 300.0, x0=0.0, xdot0=1.0)
        mode, t = tr.column("mode"), tr.column("t")
        starts = np.concatenate([[0.0], t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]])
        n1, n2 = int(np.sum(starts < 150.0)), int(np.sum(starts >= 150.0))
        assert n2 <= n1, f"seed {seed}: {n1} training phases in the first half, {n2} in the second"
        first, second = first + n1, second + n2
    assert second < first


def test_supervisor_goes_back_to_training_after_an_effort_change():
    """Sec. IV-C: a change of the Hill surface (effort 0.8 at t = 100 s, fatigue) moves the estimates during
    control, so that the commanded field and the estimate's optimum disagree (g1, eq. 34, evaluated over
    control phases: docs/errata.md); training resumes and the estimates converge to 0.8 a, 0.8 b."""
    # The bounds must hold for the fatigued user too (a_min <= 0.8 min a = 23.4, b_min <= 0.8 min b = 2.96): then
    # Theorem 1's band, (a_min - F_min)/b_max = 4.75 rad/s, caps the training field at V_high = 4.5 rad/s.
    c = SelfOptimizingController.design(
        crank(),
        PeriodicBasis("fourier", 5),
        Bounds(a_min=22.0, b_min=2.5, b_max=4.4),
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
    # relative to the tired user's surface, 0.8 a and 0.8 b (dividing by a, b would allow 2.5% of it)
    assert np.max(np.abs(a_hat(X) - 0.8 * A(X)) / (0.8 * A(X))) < 0.02
    assert np.max(np.abs(b_hat(X) - 0.8 * B(X)) / (0.8 * B(X))) < 0.02


def _tired_design(narrowing):
    return SelfOptimizingController.design(
        crank(),
        PeriodicBasis("fourier", 5),
        Bounds(a_min=22.0, b_min=2.5, b_max=4.4, narrowing=narrowing),
        Adaptation(20.0, 0.05, 1.0),
        Training(v_high=4.5, v_low=2.5),
        Supervisor(rule="stochastic", threshold=0.02, seed=1),
    )


def test_narrowed_bounds_let_a_tired_user_exercise_at_v_star():
    """Bounds wide enough for a tired user (a_min = 22 <= 0.8 min a = 23.4) give Theorem 1's band
    (a_min - F_min)/b_max = (22 - 1.1)/4.4 = 4.75 rad/s, below V* = a/2b, which reaches 5.03 rad/s (Part I eq. 6;
    an effort factor scales a and b alike, so the tired user's V* is the fresh one's): the field the supervisor
    commands is lowered to 98% of the band, 4.66 rad/s, and the velocity misses V* by 7% where a/b peaks. With the
    bounds narrowed around the identified surface after training (Bounds.narrowing), the band is recomputed
    pointwise, (a* - delta_a - F_min)/(b* + delta_b), about 1.6 V* here: after the effort drops (t = 100 s) the
    supervisor trains again with the wide bounds, returns to control, and there (the last control phase, as in the
    reproduction: the threshold 0.02 W of crank-part2-fatigue lets a control phase start with estimates a few
    percent off) the velocity reaches V* of the tired user within 2% (the reproduction's tolerance); the estimates
    converge to 0.8 a, 0.8 b."""
    c = _tired_design(0.1)
    assert c.v_band < 0.98 * np.max(0.5 * A(X) / B(X))  # the premise: the wide band caps V*
    tr = run(ClosedLoop(crank(), user(Effort("step", at=100.0, factor=0.8)), c), 300.0, x0=0.0, xdot0=1.0)
    mode, t, x, xd = tr.column("mode"), tr.column("t"), tr.column("x"), tr.column("xdot")
    retrain = t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]
    retrain = retrain[retrain > 100.0]
    assert retrain.size > 0 and retrain[0] < 160.0
    back = t[1:][(mode[1:] == 1.0) & (mode[:-1] == 0.0)]
    back = back[back > retrain[0]]
    assert back.size > 0, "never back to control after retraining"
    # the last control phase (the estimates are best there), after the blend (1 s) and the tracking transient (2 s)
    ends = t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]
    ends = ends[ends > back[-1]]
    stop = ends[0] if ends.size else t[-1] + 1.0
    keep = (t > back[-1] + 3.0) & (t < stop) & (mode == 1.0)
    assert keep.sum() > 2000
    v_star = 0.5 * A(x[keep]) / B(x[keep])
    assert np.max(np.abs(xd[keep] - v_star) / v_star) < 0.02
    assert np.max(xd[keep]) > 0.98 * c.v_band  # above the wide band's cap: the narrowing did it
    _, _, _, theta = state(c, tr.final_state)
    a_hat, b_hat = c.hill_estimate(theta)
    assert np.max(np.abs(a_hat(X) - 0.8 * A(X)) / (0.8 * A(X))) < 0.02
    assert np.max(np.abs(b_hat(X) - 0.8 * B(X)) / (0.8 * B(X))) < 0.02
    supplied, stored = tr.column("supplied_energy"), tr.column("stored_energy")
    assert supplied.min() + stored[0] >= 0.0  # Theorem 1.1 with the narrowed bounds too


def test_narrowing_keeps_the_bounds_and_widens_for_training():
    """The narrowed set: in control, a_hat >= a* - delta_a and |b_hat - b*| <= delta_b on the whole circle
    (checked exactly, basis.min_max), a set inside the wide bounds. And the rule that comes with it: a user who
    leaves it sends the machine back to training. The deterministic rule with a threshold no e_opt reaches
    (eq. 35) would stay in control for ever after the first training phase; the user tires to 80% at t = 60 s,
    twice the half-widths (10%), so the estimate must reach a narrowed bound and the supervisor train again."""
    c = SelfOptimizingController.design(
        crank(),
        PeriodicBasis("fourier", 5),
        Bounds(a_min=22.0, b_min=2.5, b_max=4.4, narrowing=0.1),
        Adaptation(20.0, 0.05, 1.0),
        Training(v_high=4.5, v_low=2.5),
        Supervisor(rule="deterministic", threshold=1e9),
    )
    tr = run(ClosedLoop(crank(), user(Effort("step", at=60.0, factor=0.8)), c), 90.0, x0=0.0, xdot0=1.0)
    cols = [tr.columns.index(f"theta_{i}") for i in range(c.n_params)]
    mode, t = tr.column("mode"), tr.column("t")
    nb = c.basis.size
    assert mode[np.searchsorted(t, 59.0)] == 1.0  # the premise: in control when the user tires
    into = np.flatnonzero((mode[1:] == 1.0) & (mode[:-1] == 0.0)) + 1
    for i0 in into:
        snap = tr.data[i0 - 1, cols]  # the estimate at T_k (one sample before): the snapshot of the control phase
        da, db = c.narrowing_widths(snap)
        a_lo, _ = c.basis.min_max(snap[:nb])
        b_lo, b_hi = c.basis.min_max(snap[nb:])
        assert da > 0.0 and db > 0.0
        assert a_lo - da >= 22.0 - 1e-9 and b_lo - db >= 2.5 - 1e-9 and b_hi + db <= 4.4 + 1e-9  # inside the wide
        i1 = i0 + int(np.argmax(mode[i0:] == 0.0)) if np.any(mode[i0:] == 0.0) else len(t)
        for row in tr.data[i0:i1:100, cols]:
            lo_a, _ = c.basis.min_max(row[:nb] - snap[:nb])
            lo_b, hi_b = c.basis.min_max(row[nb:] - snap[nb:])
            assert lo_a >= -da * (1 + 1e-3) and lo_b >= -db * (1 + 1e-3) and hi_b <= db * (1 + 1e-3)
    retrain = t[1:][(mode[1:] == 0.0) & (mode[:-1] == 1.0)]
    # only the narrowed-bound rule can do this (no e_opt reaches the threshold); measured: at 75.4 s, when the
    # estimate, moving at the PAA's pace (mu = 1, forgetting 0.05 1/s), has crossed the 10% half-widths
    assert np.any(retrain > 60.0)


def test_an_estimate_on_a_narrowed_bound_is_seen_as_one():
    """The rule behind the return to training: at_narrowed_bound is True for an estimate on the narrowed set's
    boundary and False inside it. The boundary as the projection leaves it: basis.restore onto
    a_hat - a* >= -delta_a from outside (a harmonic of amplitude 2 delta_a), where the Fourier set's margin keeps
    the exact minimum up to 1.9% of the amplitude above the bound, more than a relative tolerance of 1e-3 would see.
    Half-widths from the design's start (a* = 33, b* = 3.45, uniform): delta_a = 0.1 x 33, delta_b = 0.1 x 3.45."""
    c = _tired_design(0.1)
    nb, n = c.basis.size, c.n_params
    q = c.initial_discrete_state()
    q[k.Q_HEADER : k.Q_HEADER + n] = c.theta0
    q[k.Q_DA], q[k.Q_DB] = c.narrowing_widths(c.theta0)
    assert (q[k.Q_DA], q[k.Q_DB]) == pytest.approx((3.3, 0.345))
    root = math.sqrt(2 * math.pi)  # the constant function 1 is root * psi_0
    inside = c.theta0.copy()
    inside[0] -= 0.5 * 3.3 * root
    inside[nb] += 0.5 * 0.345 * root
    assert not c.at_narrowed_bound(inside, q)
    on_b = c.theta0.copy()
    on_b[nb] += 0.345 * root
    assert c.at_narrowed_bound(on_b, q)
    diff = np.zeros(nb)
    diff[1] = 2 * 3.3 * math.sqrt(math.pi)  # 2 delta_a cos x: below -delta_a over a third of the circle
    restored, changed = c.basis.restore(diff, -3.3)
    assert changed and c.basis.min_max(restored)[0] > -3.3 * (1 - 1e-3)  # the margin: inside by more than 1e-3
    on_a = c.theta0.copy()
    on_a[:nb] += restored
    assert c.at_narrowed_bound(on_a, q)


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
        # the narrowing is a fraction of the identified surface's least value: 1 would allow a_hat = 0
        ("narrowing = 1.0", "controller.bounds.narrowing", "< 1"),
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


# -- the summary: identification against the basis's best fit, and estimates pinned at a bound ----------------
MEASURED_A = P.table(
    np.radians(np.arange(0.0, 360.0, 15.0)),
    [30.0, 30.01, 30.09, 30.62, 32.68, 37.34, 42.63, 43.64, 39.26, 33.95, 31.06, 30.18]
    + [30.02, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0],
)


def test_best_fit_is_the_truncated_fourier_series():
    """The L2 projection onto the orthonormal Fourier basis of size 5 is the Fourier series truncated at degree 2
    (orthogonality, eq. 5 with Z = I), and its error is the energy of the harmonics beyond (Parseval). Reference:
    numpy's FFT of the crank-part2-measured table on 4096 angles, independent of the basis and of the summary."""
    from smartgym.families.self_optimizing.metrics import GRID, best_fit

    c = controller()
    xs = 2 * math.pi * np.arange(4096) / 4096
    v = MEASURED_A(xs)
    ck = np.fft.rfft(v) / len(xs)
    trunc = ck[0].real + sum(2 * (ck[j] * np.exp(1j * j * GRID)).real for j in (1, 2))
    floor = math.sqrt(np.sum(2 * np.abs(ck[3:]) ** 2) / (ck[0].real ** 2 + np.sum(2 * np.abs(ck[1:]) ** 2)))
    best = best_fit(c, MEASURED_A, B)
    np.testing.assert_allclose(best["a_best"], trunc, rtol=1e-9)
    assert best["a_best_error_l2"] == pytest.approx(floor, rel=1e-6)
    assert best["a_best_error_l2"] > 0.01  # the table is not in the span: the floor is real
    assert best["b_best_error_l2"] < 1e-12  # b = 4 + 0.3 cos x is


def test_estimate_pinned_at_a_min_is_reported_in_the_summary_and_on_the_terminal():
    """a_min = 40 N m lies above the user's a(x) = 36 + 6 cos x + 3 sin x over the arc where
    cos(x - phi) < 4/sqrt(45): a share 1 - arccos(4/sqrt(45))/pi = 0.7034 of the circle. Assumption 1 fails
    there, the projection holds a_hat >= 40, and the summary must say so (which bound, over what share of the
    circle, the truth's share beyond it), in the headline that the terminal prints."""
    from smartgym import parse_scenario
    from smartgym.cli import _summary_lines
    from smartgym.scenarios import builtin_path, load_scenario
    from smartgym.simulate import simulate

    data = load_scenario(builtin_path("crank-part2")).data
    data["simulation"]["duration"] = 30.0
    data["controller"]["bounds"]["a_min"] = 40.0
    s = simulate(parse_scenario(data)).summary
    pins = {p["bound"]: p for p in s["pinned_bounds"]}
    assert "a_min" in pins and pins["a_min"]["value"] == 40.0
    assert 0.0 < pins["a_min"]["fraction_of_circle"] <= 1.0
    assert pins["a_min"]["truth_beyond_fraction"] == pytest.approx(1 - math.acos(4 / math.sqrt(45)) / math.pi, abs=1e-3)
    lines = _summary_lines(s)
    assert any("pinned at the projection bound a_min" in line and "70.3%" in line for line in lines)


def test_offline_fit_of_a_user_who_tired_fits_them_after_the_change():
    """Part II Sec. V's off-line fit judges the final estimate, so it must fit the user the estimate ends on:
    samples on F = 20 - 4 v before a step of the effort to 0.8 at t = 150 s and on F = 0.8 (20 - 4 v) = 16 -
    3.2 v after it (noise-free lines: the least-squares fit is exact). Fitted from the step on (the time
    ``user_steady_since`` finds from the user's effort), a = 16, b = 3.2; over the whole run it would be a
    blend of the two people."""
    import pandas as pd

    from smartgym.families.self_optimizing.metrics import offline_fit, user_steady_since

    user = AffineHillUser(P.constant(20.0), P.constant(4.0), effort=Effort("step", at=150.0, factor=0.8))
    assert user_steady_since(user, 300.0) == pytest.approx(150.0, abs=0.1)
    assert user_steady_since(AffineHillUser(P.constant(20.0), P.constant(4.0)), 300.0) == 0.0
    n = 64 * 40
    t = np.linspace(0.0, 300.0, 2 * n)
    j = np.arange(2 * n)
    x = (j % 64 + 0.5) / 64 * 2 * math.pi
    v = 1.0 + (j // 64 % 40) / 20.0
    e = np.where(t >= 150.0, 0.8, 1.0)
    df = pd.DataFrame({"t": t, "x": x, "xdot": v, "observed_force": e * (20.0 - 4.0 * v)})
    a, b = offline_fit(df, since=user_steady_since(user, 300.0))
    assert np.allclose(a, 16.0) and np.allclose(b, 3.2)
    a_all, _ = offline_fit(df)
    assert not np.allclose(a_all, 16.0, rtol=0.02)
