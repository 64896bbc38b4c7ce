"""Switched motor/FES control with integral concurrent learning (Allen, Stubbs & Dixon 2020), issue 5.

Reference values: eqs. 27-28 (the integral regressors are exact on noise-free data), eqs. 6-7 (the switching
follows the sign of qd_d), eqs. 21-22 (the learning switches), the Lyapunov function of eq. 40 with Theorems 1-2
(eqs. 49, 54), Theorem 2's inequality for a learning phase (derived in
:func:`test_inactive_learning_decays_at_theorem2_rate`), eq. 43 with Property 2's c_b, the paper's threshold, the
matrix exponential (scipy's expm), numpy's eigvalsh for the stack selection, the elbow's energy balance, and an
independent numpy transcription of the paper (benchmarks/peers_icl.py).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

import smartgym
from smartgym.families.icl import kernels as k
from smartgym.families.icl.design import true_parameters
from smartgym.numerics.symmetric_eigen import jacobi_eigen
from smartgym.scenarios import ScenarioError, builtin_path, load_scenario
from smartgym.users import FesMuscle

ROOT = Path(__file__).resolve().parents[1]
DURATION = 60.0  # s: three curls; both stacks fill and both learning switches turn on (at 7.16 s and 16.35 s)


def scenario(*overrides: str):
    # every control sample recorded: the tests look at single periods
    base = [f"simulation.duration={DURATION}", "simulation.output_rate=1000"]
    return load_scenario(builtin_path("elbow-icl"), [*base, *overrides])


@pytest.fixture(scope="module")
def run():
    return smartgym.simulate(scenario())


@pytest.fixture(scope="module")
def final(run):
    """The run's controller, final discrete state and truth (simulate keeps only the record)."""
    from smartgym.build import build
    from smartgym.engine import run as engine_run

    plan = build(run.scenario)
    traj = engine_run(plan.loop, plan.duration, control_rate=plan.control_rate, x0=plan.x0, xdot0=plan.xdot0)
    c = plan.loop.controller
    return c, traj, true_parameters(plan.loop.machine, plan.loop.user, c.k_m)


def test_integral_regressors_satisfy_eqs_27_28(final):
    """Every stack entry satisfies Y_i theta = U_i (eq. 27 for the motor's theta_e, eq. 28 for FES's theta_m =
    theta_e / B_m) up to RK4's error: the integrals are states of the same integrator as the plant."""
    c, traj, (theta_e, theta_m) = final
    for which, truth in (("motor", theta_e), ("fes", theta_m)):
        Y, U = c.stack(traj.final_discrete_state, which)
        assert len(U) == c.stack_size
        assert np.max(np.abs(Y @ truth - U)) < 1e-9 * np.max(np.abs(U))
        # the window's length is the regressor's last entry (the integral of 1, eq. 29)
        np.testing.assert_allclose(Y[:, 4], c.window, rtol=0, atol=0)


def test_stacks_fill_only_while_their_subsystem_is_active(run):
    """A candidate is taken at the end of a period whose window lies in the active phase (eqs. 23-26): the count
    of the motor stack grows only over motor periods, the FES one only over FES periods, and never before the
    window Delta t has elapsed in the phase."""
    df = run.timeseries
    active = df["active_code"].to_numpy()
    t = df["t"].to_numpy()
    for column, code, first_phase in (("stack_motor", k.MOTOR, 10.0), ("stack_fes", k.FES, 0.0)):
        grows = np.flatnonzero(np.diff(df[column].to_numpy()) > 0)  # over the period starting at row i
        assert len(grows) > 0
        assert np.all(active[grows] == code)
        assert t[grows[0] + 1] >= first_phase + run.scenario.data["controller"]["window"] - 1e-9


def test_switching_follows_the_sign_of_qd_d(run):
    """Eqs. 6-7: FES where qd_d > 0, motor where qd_d < 0; the switches at the half-periods 10, 20, ... s."""
    sw = run.summary["switching"]
    assert sw["follows_sign_of_qd_d"]
    assert sw["first_switch_times"][:5] == pytest.approx([10.0, 20.0, 30.0, 40.0, 50.0], abs=1e-9)
    df = run.timeseries
    fes = df["active"] == "fes"
    # one subsystem at a time (below eq. 7): no motor current during FES, no stimulation during the motor's
    assert np.all(df["motor_input"][fes] == 0.0)
    assert np.all(df["fes_input"][~fes] == 0.0)


def test_an_inactive_estimator_moves_exactly_when_its_switch_is_on(run):
    """Eqs. 17-18, 21-22: over a control period in which its subsystem is inactive, an estimate changes if and only
    if its stack's lambda_min is at least the threshold (sigma_el = 1, resp. sigma_ml = 1), and is held otherwise.
    Checked at every such period of the run (every sample is recorded, and a period where the stack changed is left
    out), in both directions: the motor's stack is empty over the first FES phase and past the threshold in later
    ones, so both cases occur."""
    df = run.timeseries
    lam = run.summary["stacks"]["threshold"]
    active = df["active_code"].to_numpy()
    for which, inactive, both in (("motor", k.FES, True), ("fes", k.MOTOR, False)):
        th = np.column_stack([df[f"theta_{which}_{i}"].to_numpy() for i in range(5)])
        lam_min = df[f"lambda_min_{which}"].to_numpy()
        rows = np.flatnonzero((active[:-1] == inactive) & (active[1:] == inactive) & (lam_min[:-1] == lam_min[1:]))
        moved = np.any(th[rows + 1] != th[rows], axis=1)
        on = lam_min[rows] >= lam
        assert len(rows) > 1000
        np.testing.assert_array_equal(moved, on)
        if both:
            assert on.any() and (~on).any()
        else:
            assert on.any()


def test_inactive_learning_decays_at_theorem2_rate(run):
    """Theorem 2 in a learning phase. While FES is inactive and its switch is on, theta_m_tilde' = -k4 Gamma_m G
    theta_m_tilde with G fixed (the stack changes only while FES is active; eq. 36). For W = tilde^T Gamma^-1
    tilde: W' = -2 k4 tilde^T G tilde <= -2 k4 lambda_min(G) |tilde|^2 <= -2 k4 lambda_min(G) gamma_min W, so
    W(t) <= W(t0) exp(-delta (t - t0)) with delta = 2 k4 lambda_min(G) min(Gamma_m). Checked on the motor phase
    10-20 s, where the exponential update is exact."""
    df = run.timeseries
    c = run.scenario.data["controller"]
    _, theta_m = true_parameters(
        smartgym.build.build(run.scenario).loop.machine, smartgym.build.build(run.scenario).loop.user, c["k_m"]
    )
    t = df["t"].to_numpy()
    phase = (t >= 10.0 + 1e-9) & (t < 20.0)
    th = np.column_stack([df[f"theta_fes_{i}"].to_numpy() for i in range(5)])[phase]
    tilde = theta_m - th
    W = np.einsum("ij,j,ij->i", tilde, 1.0 / np.asarray(c["gamma_fes"]), tilde)
    lam_g = df["lambda_min_fes"].to_numpy()[phase]
    assert np.all(lam_g == lam_g[0]) and lam_g[0] >= c["eigen_threshold"]
    delta = 2.0 * c["k4"] * lam_g[0] * min(c["gamma_fes"])
    bound = W[0] * np.exp(-delta * (t[phase] - t[phase][0]))
    assert np.all(W <= bound * (1 + 1e-9))
    assert np.all(np.diff(W) < 0.0)


def test_lyapunov_function_decreases_at_every_sample(run):
    """Theorems 1-2 on the paper's common Lyapunov function (eq. 40), ``V = e1^2/2 + J e2^2/2 + tilde_e^T Gamma_e^-1
    tilde_e / 2 + B_m tilde_m^T Gamma_m^-1 tilde_m / 2``, with the simulated J and B_m = b_m k_m:

    - eq. 49: ``V' <= -(alpha - 1/2) e1^2 - beta e2^2 <= 0`` on [0, T), and eqs. 52-53 after T, so V decreases
      between every two samples of the run (all recorded), across the switches of eqs. 6-7 and the stack changes;
    - eq. 54: ``V' <= -(delta / lambda_2) V`` from T = max(T_e, T_m) on (Assumption 1; T the later learning switch),
      so ``V(t) <= V(T) exp(-delta (t - T) / lambda_2)`` at every sample, with delta of Theorem 2 (lambda_e, lambda_m
      the threshold) and ``lambda_2 = max(1, J, max 1/Gamma_e, B_m max 1/Gamma_m) / 2`` (eq. 41)."""
    df = run.timeseries
    c = run.scenario.data["controller"]
    plan = smartgym.build.build(run.scenario)
    J, b_m = plan.loop.machine.inertia, plan.loop.user.effectiveness
    B_m = b_m * c["k_m"]
    theta_e, theta_m = true_parameters(plan.loop.machine, plan.loop.user, c["k_m"])
    g_e, g_m = np.asarray(c["gamma_motor"]), np.asarray(c["gamma_fes"])
    te = theta_e - np.column_stack([df[f"theta_motor_{i}"].to_numpy() for i in range(5)])
    tm = theta_m - np.column_stack([df[f"theta_fes_{i}"].to_numpy() for i in range(5)])
    e1, e2 = df["position_error"].to_numpy(), df["e2"].to_numpy()
    V = 0.5 * (
        e1**2 + J * e2**2 + np.einsum("ij,j,ij->i", te, 1 / g_e, te) + B_m * np.einsum("ij,j,ij->i", tm, 1 / g_m, tm)
    )
    assert np.all(np.diff(V) < 0.0)
    lam = c["eigen_threshold"]
    delta = min(c["alpha"] - 0.5, c["k1"], B_m * c["k2"] - 0.5, c["k3"] * lam, c["k4"] * lam * B_m)
    lambda_2 = 0.5 * max(1.0, J, np.max(1 / g_e), B_m * np.max(1 / g_m))
    T = max(run.summary["stacks"][w]["learning_from"] for w in ("motor", "fes"))
    t = df["t"].to_numpy()
    after = t >= T
    bound = V[after][0] * np.exp(-delta / lambda_2 * (t[after] - t[after][0]))
    assert np.all(V[after] <= bound)
    assert V[-1] < 0.1 * V[0]  # and the decrease is not rounding: most of V(0) is gone in three curls


def test_continuous_ledger_balances(run):
    """The elbow stores kinetic, gravitational and elastic energy: stored - stored(0) = W_muscle + W_motor -
    dissipated (engine.elbow_loop), to RK4's accuracy."""
    led = run.summary["ledger"]
    scale = abs(led["muscle_work"]) + abs(led["motor_work"]) + led["dissipated"]
    assert led["residual_max"] < 1e-6 * scale
    assert run.summary["passivity"]["applies"] is False  # an assistive machine


def test_exponential_update_is_the_matrix_exponential(final):
    """The estimators' period matrices (icl_kernels docstring) are expm(-A h) and phi1(-A h) = (A h)^-1 (I -
    expm(-A h)) for A = k Gamma G of the final stacks (scipy's expm as the reference)."""
    c, traj, _ = final
    q = traj.final_discrete_state.copy()
    cp = c.pack()
    h = 1.0 / c.control_rate
    for oe, gain, gamma, og in (
        (int(cp[k.O_EST_E]), c.k3, c.gamma_motor, k.GAMMA_E),
        (int(cp[k.O_EST_M]), c.k4, c.gamma_fes, k.GAMMA_M),
    ):
        if q[oe + k.E_STALE]:  # the stack changed after the estimator's last advance, which computes them
            k.period_matrices(cp, q, oe, gain, og)
        G = q[oe + k.E_G : oe + k.E_G + 25].reshape(5, 5)
        A = gain * np.diag(gamma) @ G
        E = q[oe + k.E_EXP : oe + k.E_EXP + 25].reshape(5, 5)
        PHI = q[oe + k.E_PHI : oe + k.E_PHI + 25].reshape(5, 5)
        ref = expm(-A * h)
        np.testing.assert_allclose(E, ref, atol=1e-12 * np.max(np.abs(ref)) + 1e-14)
        phi_ref = np.linalg.solve(A * h, np.eye(5) - ref)
        np.testing.assert_allclose(PHI, phi_ref, rtol=1e-8, atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
    spread=st.floats(0.0, 8.0),
)
def test_jacobi_eigen_matches_numpy(n, seed, spread):
    """jacobi_eigen on symmetric positive semi-definite matrices of condition up to 1e8: the eigenvalues (sorted)
    of numpy's eigh to 1e-13 of the norm, and A V = V diag(w) with V orthogonal."""
    rng = np.random.default_rng(seed)
    Y = rng.standard_normal((n + 3, n)) * np.logspace(0, spread, n)
    A = Y.T @ Y
    a, w, v = A.ravel().copy(), np.zeros(n), np.zeros(n * n)
    jacobi_eigen(a, 0, n, w, 0, v, 0)
    V = v.reshape(n, n)
    norm = np.max(np.abs(A))
    np.testing.assert_allclose(w, np.linalg.eigvalsh(A), atol=1e-13 * norm)
    np.testing.assert_allclose(A @ V, V * w, atol=1e-12 * norm)
    np.testing.assert_allclose(V.T @ V, np.eye(n), atol=1e-12)


def test_agrees_with_independent_numpy_transcription(run):
    """benchmarks/peers_icl.py, written from the paper alone, follows the same loop to rounding: the angle to
    1e-12 rad and both estimators to 1e-9 over the three curls, stack replacements included."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import peers_icl

    peer = peers_icl.simulate(DURATION)
    df = run.timeseries
    assert np.max(np.abs(df["x"].to_numpy() - peer["q"])) < 1e-12
    for which, key in (("motor", "theta_e"), ("fes", "theta_m")):
        th = np.column_stack([df[f"theta_{which}_{i}"].to_numpy() for i in range(5)])
        assert np.max(np.abs(th - peer[key])) < 1e-9
    assert np.array_equal(df["stack_motor"].to_numpy(), peer["n_e"])


def test_stimulator_range_is_kept_and_counted():
    """A pulse width is non-negative and bounded (eq. 5): the muscle model delivers clip(command, 0, max), and a
    stimulator too weak for the curl clips often; the summary counts it, and eq. 28 still holds because the
    controller learns from what was delivered."""
    m = FesMuscle(0.04, 60.0)
    assert m.torque(0.0, -5.0) == 0.0 and m.torque(0.0, 100.0) == pytest.approx(0.04 * 60.0)
    assert m.torque(0.0, 30.0) == pytest.approx(0.04 * 30.0)
    r = smartgym.simulate(scenario("user.pulse_width_max=60.0"))
    sti = r.summary["stimulation"]
    assert sti["command_above_max"] > 0 and sti["pulse_width_delivered_max"] <= 60.0
    assert r.timeseries["fes_input"].max() <= 60.0 and r.timeseries["fes_input"].min() >= 0.0
    assert r.summary["stacks"]["fes"]["identity_residual"] < 1e-9


def test_a_zero_true_parameter_has_a_defined_relative_error():
    """An elbow without gravity's torque or passive stiffness (mgl = k_e1 = 0, so -k_e1 k_e2 = 0 too), which the
    schema admits (found by tests/strategies.icl): the relative estimate error of a zero parameter is the limit of
    |e - t|/|t|, 0 for an exact estimate and infinite otherwise, in the summary and Fig. 4, with no division by
    zero (it warned, and 0/0 counted as within 5%), nor an overflow for a subnormal one."""
    import warnings

    from smartgym.families.icl.figures import icl_estimate_errors
    from smartgym.families.icl.metrics import relative_errors

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        errors = relative_errors(np.array([1.0, 0.0, 0.5, 1.0]), np.array([2.0, 0.0, 0.0, 1e-310]))
        assert errors.tolist() == [0.5, 0.0, math.inf, math.inf]
        r = smartgym.simulate(scenario("machine.mgl=0", "machine.k_e1=0", "simulation.duration=12"))
        assert icl_estimate_errors(r) is not None
    motor = r.summary["parameter_estimates"]["motor"]
    assert motor["true"][1] == motor["true"][2] == 0.0 and motor["true"][4] == 0.0  # -k_e1 k_e2 = -0.0
    assert motor["relative_error"][1] == math.inf and motor["within_5_percent_from"] is None


def test_sampled_mode_runs_the_same_controller():
    """The sampled loop (zero-order hold at 1 kHz, the controller's integrals from its samples) tracks as well
    as the continuous one to 1e-3 deg RMS, and eq. 27 holds to the rectangle rule's error, O(dt)."""
    cont = smartgym.simulate(scenario())
    samp = smartgym.simulate(scenario('simulation.mode="sampled"'))
    a = cont.summary["tracking"]["position_error_deg"]["rms"]
    b = samp.summary["tracking"]["position_error_deg"]["rms"]
    assert abs(a - b) < 1e-3
    assert samp.summary["stacks"]["motor"]["identity_residual"] < 5e-3


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("controller.alpha=0.5", "controller.alpha"),
        ("controller.window=12.0", "controller.window"),
        ("controller.window=0.0005", "controller.window"),
        ("controller.gamma_motor=[1.0, 2.0]", "controller.gamma_motor"),
        ("controller.stack_size=3", "controller.stack_size"),
    ],
)
def test_bad_designs_are_refused_with_their_key(override, key):
    """Theorem 1's alpha > 1/2 (eq. 43), a window that fits in a phase and in whole periods, Gamma's size,
    and a stack that can reach full rank."""
    with pytest.raises(ScenarioError) as err:
        smartgym.build.build(scenario(override))
    assert err.value.key == key, str(err.value)


@pytest.mark.parametrize(
    ("table", "value", "key"),
    [
        ("user", {"kind": "damper", "c": 1.0}, "user.kind"),
        ("controller", {"kind": "rise"}, "controller.kind"),
        ("reference", {"kind": "constant", "value": 1.0}, "reference.kind"),
    ],
)
def test_the_elbow_kinds_belong_together(table, value, key):
    """An elbow needs a stimulated muscle, the ICL controller and a trajectory: a scenario with some of them and
    not the others is refused, naming the first kind that does not fit."""
    from smartgym.scenarios import parse_scenario

    data = dict(scenario().data)
    data[table] = value
    with pytest.raises(ScenarioError) as err:
        smartgym.build.build(parse_scenario(data))
    assert err.value.key == key, str(err.value)


@pytest.mark.parametrize(
    ("fatigue", "k2", "needed"),
    [
        # c_b of Property 2 is the least B_m = b_m k_m over the session: a step to 0.7 at 5 s within a 12 s run
        # gives c_b = 0.7 * 0.04 * 20 = 0.56, so eq. 43 needs k2 > 1/(2 * 0.56) = 0.8929
        ('{kind = "step", at = 5.0, factor = 0.7}', 0.85, 0.8929),
        ('{kind = "step", at = 5.0, factor = 0.7}', 0.95, 0.8929),
        # the same step after the session's end leaves c_b = 0.8: k2 > 1/(2 * 0.8) = 0.625
        ('{kind = "step", at = 20.0, factor = 0.7}', 0.85, 0.625),
        ('{kind = "step", at = 20.0, factor = 0.7}', 0.60, 0.625),
    ],
)
def test_theorem1_gain_condition_uses_the_weakest_muscle_of_the_session(fatigue, k2, needed):
    """Eq. 43's ``k2 > 1/(2 c_b)`` with c_b the lower bound of B_m = b_m k_m over the run (Property 2), not its
    value at the start or the end: a k2 below the bound derived in the cases above is refused at loading, naming
    controller.k2 and the bound; with ``gain_condition = "report"`` the run goes on and its summary says the
    condition fails; a k2 above it runs and holds."""
    overrides = ("simulation.duration=12", f"user.fatigue={fatigue}", f"controller.k2={k2}")
    if k2 < needed:
        with pytest.raises(ScenarioError) as err:
            smartgym.build.build(scenario(*overrides))
        assert err.value.key == "controller.k2" and f"{needed:.4g}" in str(err.value)
        overrides += ('controller.gain_condition="report"',)
    t1 = smartgym.simulate(scenario(*overrides)).summary["theorem1"]
    assert t1["holds"] is (k2 > needed) and t1["k2_needed"] == pytest.approx(needed, rel=1e-4)


def test_output_contract(tmp_path, run):
    """The issue's columns and summary keys (../shared/tools/check_output.py)."""
    out = tmp_path / "icl"
    run.save(out)
    checker = ROOT.parent / "shared" / "tools" / "check_output.py"
    if not checker.is_file():
        pytest.skip("shared/tools/check_output.py is not beside this checkout")
    import subprocess

    res = subprocess.run([sys.executable, str(checker), str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    for col in ("x_desired", "active", "fes_input", "motor_input"):
        assert col in run.timeseries.columns
    for key in ("position_error_deg", "velocity_error_deg_s"):
        assert set(run.summary["tracking"][key]) == {"mean", "std", "rms"}
    assert math.isfinite(run.summary["parameter_estimates"]["motor"]["max_relative_error"])


def test_a_heavier_arm_curling_faster_starts_learning():
    """Issue 12: an arm 30% heavier than the built-in's (J = 0.117 kg m^2, mgl = 3.67 N m) curling at a 5 s period.
    A closely tracked curl excites four of the five directions of Y only (with q = q_d, the window's qd and q
    differences, int q and Dt are combinations of 1, cos and sin of its phase), so lambda_min rests on the first
    curls' transient windows. With the old selection (one victim per candidate, the entry least along lambda_min's
    eigenvector) the motor's lambda_min stalled at 0.0092 and the FES one at 0.0061, below the paper's threshold
    0.01 (Sec. V): the motor never learned and its estimates ended 15% off. Now both switches turn on (Assumption
    1) and both estimators end within 5% of the truth after 1200 s; lambda_min never decreases."""
    r = smartgym.simulate(
        load_scenario(builtin_path("elbow-icl"), ["machine.inertia=0.117", "machine.mgl=3.666", "reference.period=5"])
    )
    st = r.summary["stacks"]
    for which in ("motor", "fes"):
        assert st[which]["lambda_min"] >= 0.01 and st[which]["learning_from"] is not None, (which, st[which])
        assert not st[which]["never_learning"]
        assert r.summary["parameter_estimates"][which]["max_relative_error"] < 0.05
        # never decreasing, up to the rounding of a lambda_min of 0 while the stack has fewer than 5 entries
        assert np.all(np.diff(r.timeseries[f"lambda_min_{which}"].to_numpy()) >= -1e-15)
    assert st["never_learning"] == []


def test_a_full_stack_takes_the_best_swap():
    """offer_to_stack on a stack of 8 random entries of very different scales, against numpy's eigvalsh of every
    swapped sum: after each of 300 offers, lambda_min(G) is at least the largest lambda_min any single swap of the
    candidate could give (Chowdhary & Johnson's selection; a copy of a stored entry may raise it further), and at
    least its value before (it never decreases); every entry is one of the candidates offered, and G, lambda_min
    are those of the stored entries."""
    from smartgym.build import build

    # a threshold out of reach keeps step 2 (copies) on throughout
    c = build(scenario("controller.stack_size=8", "controller.eigen_threshold=1000.0")).loop.controller
    cp, q = c.pack(), c.initial_discrete_state()
    sc, oe, ostack = int(cp[k.O_SCRATCH]), int(cp[k.O_EST_E]), int(cp[k.O_STACK_E])
    rng = np.random.default_rng(7)
    scale = np.array([1.0, 0.3, 0.1, 0.03, 0.5])
    offered = []
    for n in range(300):
        y = rng.standard_normal(5) * scale
        Y_old, _ = c.stack(q, "motor")
        lam_old = float(q[oe + k.E_W])
        q[sc + k.SC_CAND : sc + k.SC_CAND + 5] = y
        q[sc + k.SC_CAND + 5] = float(n)  # U, to tell the entries apart
        offered.append(y)
        k.offer_to_stack(cp, q, oe, ostack, k.Q_NE, k.Q_REPLACED_E, k.Q_REWEIGHTED_E, c.k3, k.GAMMA_E)
        Y, U = c.stack(q, "motor")
        G = Y.T @ Y
        lam = float(q[oe + k.E_W])
        assert lam == pytest.approx(np.linalg.eigvalsh(G)[0], rel=1e-9, abs=1e-14)
        np.testing.assert_allclose(q[oe + k.E_G : oe + k.E_G + 25].reshape(5, 5), G, rtol=1e-12, atol=1e-14)
        for row, u in zip(Y, U, strict=True):
            np.testing.assert_array_equal(row, offered[int(u)])
        if len(Y_old) == 8:
            swaps = Y_old.T @ Y_old + np.outer(y, y) - Y_old[:, :, None] * Y_old[:, None, :]
            best = float(np.max(np.linalg.eigvalsh(swaps)[:, 0]))
            assert lam >= lam_old
            assert lam >= best * (1 - 1e-9), (n, lam, best)
    assert q[k.Q_REPLACED_E] > 0 and q[k.Q_REWEIGHTED_E] > 0


def test_a_subsystem_that_never_learns_is_reported():
    """Issue 12: a stack that never reaches the threshold (here 1000, far above what 12 s of curls give) is reported
    in summary.json (``never_learning`` with the largest lambda_min reached and the threshold) and in the lines
    ``smartgym run`` prints; before, the summary said only ``learning_from: null``."""
    from smartgym.cli import _summary_lines

    r = smartgym.simulate(scenario("simulation.duration=12", "controller.eigen_threshold=1000.0"))
    st = r.summary["stacks"]
    assert len(st["never_learning"]) == 2
    for which, label in (("motor", "motor"), ("fes", "FES")):
        s = st[which]
        assert s["never_learning"] and s["learning_from"] is None
        assert s["lambda_min_max"] == pytest.approx(r.timeseries[f"lambda_min_{which}"].max(), rel=1e-12)
        assert 0.0 < s["lambda_min_max"] < 1000.0
        line = next(x for x in st["never_learning"] if x.startswith(f"the {label} "))
        assert f"{s['lambda_min_max']:.4g}" in line and "threshold 1000" in line
    shown = "\n".join(_summary_lines(r.summary))
    assert shown.count("NEVER started learning") == 2 and "< threshold 1000" in shown
