"""Passive realization of the dynamic damping controller (Li & Horowitz Part I, Sec. IV, eqs. 40-42).

Reference values come from the paper's equations (cited per test) or from the derivations in
docs/passive-realization.md, restated in each docstring.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from smartgym.realization import (
    RealizationError,
    check_assumption2,
    d_dagger,
    mechanism_power_balance,
    proposition1,
    realize,
    simulate_mechanism,
)

# ----------------------------------------------------------------------------- helpers and fixtures


def _random_D(rng: np.random.Generator, n: int, sign: float) -> tuple[np.ndarray, ...]:
    """Positive definite D with skew off-diagonals: D11, D22 > 0 log-uniform, |D12| = sqrt(kappa D11 D22).

    kappa = D12^2/(D11 D22) <= 100 bounds the conditioning of eq. 40's interval (its relative width is
    1/kappa), so rounding stays ~1e3 eps (see test_d_dagger_property).
    """
    d11 = 10.0 ** rng.uniform(-3, 3, n)
    d22 = 10.0 ** rng.uniform(-3, 3, n)
    kappa = 10.0 ** rng.uniform(-4, 2, n)
    return d11, sign * np.sqrt(kappa * d11 * d22), d22


def _interior_delta(d11: np.ndarray, d12: np.ndarray, d22: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """delta = |D12|^(1-theta) r^theta with r = (D11 D22 + D12^2)/|D12|: strictly inside eq. 40."""
    a = np.abs(d12)
    r = (d11 * d22 + a * a) / a
    return a ** (1 - theta) * r**theta


def _paper_literal(delta: float, D11: float, D12: float, D22: float) -> tuple[float, ...]:
    """Proposition 1 exactly as printed, with the NOTES.md erratum (d3 uses delta, not alpha)."""
    a = abs(D12)
    if D12 > 0:
        d1 = delta * D11 / a
        d2 = 0.0
        d3 = delta * D11 / (delta - a)
        d4 = delta**2 * (d1 + d3) / (D22 * (d1 + d3) - delta**2)
    else:
        d2 = delta * D11 / (delta - a)
        d3 = 0.0
        d4 = delta * D11 / a
        d1 = delta**2 * (d2 + d4) / (D22 * (d2 + d4) - delta**2)
    return d1, d2, d3, d4


# Synthetic schedule for the mechanism tests: smooth, D12 changes sign (both branches of Prop. 1 and
# their switch) and is exactly 0 at t = 0 (the rigid-link case).
M2 = 0.8
V2_0 = 1.2


def D11f(t):
    return 2.0 + 0.5 * np.sin(1.3 * t)


def D12f(t):
    return 0.6 * np.sin(0.9 * t)


def D22f(t):
    return 1.5 + 0.4 * np.cos(0.7 * t)


def xdotf(t):
    return 3.0 + np.sin(2.0 * t) + 0.5 * np.sin(5.0 * t)


T_GRID = np.linspace(0.0, 10.0, 4001)


@pytest.fixture(scope="module")
def synthetic():
    """Realization of the synthetic D(t) and the controller's own run (eq. 35) from v2(0) = V2_0.

    The controller: M2 v2dot = -(D21 xdot + D22 v2) with D21 = -D12, T_ctrl = -(D11 xdot + D12 v2).
    """
    t = T_GRID
    real = realize(t, D11f(t), D12f(t), D22f(t), M2)

    def flywheel(s, y):
        return [(D12f(s) * xdotf(s) - D22f(s) * y[0]) / M2]

    sol = solve_ivp(flywheel, (t[0], t[-1]), [V2_0], t_eval=t, method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    v2 = sol.y[0]
    T_ctrl = -(D11f(t) * xdotf(t) + D12f(t) * v2)
    return real, v2, T_ctrl


# ------------------------------------------------------------------------------ eq. 42 = D (Prop. 1)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_d_dagger_reproduces_D(sign):
    """Proposition 1: Ddag(delta, d1..d4) = D for both signs of D12, to 1e-12 relative per entry.

    D21 = -D12 (skew, eq. 32 structure). delta = geometric mean of the ends of eq. 40 (the default of
    realize on a single sample) and two other interior points.
    """
    rng = np.random.default_rng(1997)
    d11, d12, d22 = _random_D(rng, 300, sign)
    for theta in (0.2, 0.5, 0.8):
        delta = _interior_delta(d11, d12, d22, np.full(d11.shape, theta))
        for i in range(d11.size):
            ds = proposition1(delta[i], d11[i], d12[i], d22[i])
            dd = d_dagger(delta[i], *ds)
            for got, want in zip(dd, (d11[i], d12[i], -d12[i], d22[i]), strict=True):
                assert abs(got - want) <= 1e-12 * abs(want)


@settings(max_examples=400, deadline=None)
@given(
    log_d11=st.floats(-3, 3),
    log_d22=st.floats(-3, 3),
    log_kappa=st.one_of(st.just(-np.inf), st.floats(-6, 2)),
    sign=st.sampled_from([1.0, -1.0]),
    theta=st.floats(0.1, 0.9),
)
def test_d_dagger_property(log_d11, log_d22, log_kappa, sign, theta):
    """Property: Ddag(Prop. 1 dampers) = D to 1e-12 relative, D12 of either sign or exactly 0.

    Rounding bound (why 1e-12 is attainable): the closed forms use products and quotients of positive
    numbers and the differences delta - |D12| and D11 D22 - |D12|(delta - |D12|); with kappa <= 100 and
    theta in [0.1, 0.9] their condition numbers are <= ~2e3, i.e. errors <= ~5e-13. For D12 = 0 the
    interval of eq. 40 is (0, inf); delta = sqrt(D11 D22) e^(theta - 1/2), and Ddag12 must be exactly 0.
    """
    d11, d22 = 10.0**log_d11, 10.0**log_d22
    d12 = sign * np.sqrt(10.0**log_kappa * d11 * d22)
    if d12 == 0:
        delta = np.sqrt(d11 * d22) * np.exp(theta - 0.5)
    else:
        delta = float(_interior_delta(np.array(d11), np.array(d12), np.array(d22), np.array(theta)))
    ds = proposition1(delta, d11, d12, d22)
    assert all(np.all(d >= 0) for d in ds)
    dd = d_dagger(delta, *ds)
    for got, want in zip(dd, (d11, d12, -d12, d22), strict=True):
        assert abs(got - want) <= 1e-12 * abs(want)


def test_proposition1_closed_form_equals_paper_literal():
    """proposition1's closed forms equal Prop. 1 as printed (erratum applied), D12 != 0.

    Derivation (docs): substituting the two other dampers, delta^2 (d1+d3)/(D22 (d1+d3) - delta^2) =
    delta^2 D11/(D11 D22 - |D12|(delta - |D12|)). The printed form subtracts two numbers of size
    ~delta^2 kappa, so it is compared at 1e-9 (kappa <= 100, theta in [0.2, 0.8]).
    """
    rng = np.random.default_rng(42)
    for sign in (1.0, -1.0):
        d11, d12, d22 = _random_D(rng, 200, sign)
        delta = _interior_delta(d11, d12, d22, rng.uniform(0.2, 0.8, d11.size))
        for i in range(d11.size):
            got = proposition1(delta[i], d11[i], d12[i], d22[i])
            want = _paper_literal(delta[i], d11[i], d12[i], d22[i])
            np.testing.assert_allclose([float(g) for g in got], want, rtol=1e-9, atol=0)


def test_d_dagger_equals_nodal_analysis_of_fig7():
    """Eq. 42 (corrected) is the hybrid matrix of the derived Fig. 7 network, by nodal analysis.

    Network: X --d3-- a --d1-- G, X --d2-- b --d4-- G, spring between a and b carrying compressive f
    (fdot = K (v_a - v_b)). Force balance at a, b: [[d1+d3, 0], [0, d2+d4]] [v_a, v_b] = [d3 u - f,
    d2 u + f]; T = -(d3 (u - v_a) + d2 (u - v_b)). With f' = f/delta: (T, delta (v_a - v_b)) =
    -Ddag (u, f'), and delta (v_a - v_b) = delta fdot/K = M2 f'dot since K M2 = delta^2.
    """
    rng = np.random.default_rng(7)
    for _ in range(200):
        d1, d2, d3, d4 = 10.0 ** rng.uniform(-2, 2, 4)
        delta = 10.0 ** rng.uniform(-1, 1)
        G = np.array([[d1 + d3, 0.0], [0.0, d2 + d4]])
        H = np.empty((2, 2))
        for j, (u, fp) in enumerate(((1.0, 0.0), (0.0, 1.0))):
            f = delta * fp
            va, vb = np.linalg.solve(G, [d3 * u - f, d2 * u + f])
            T = -(d3 * (u - va) + d2 * (u - vb))
            H[:, j] = -np.array([T, delta * (va - vb)])
        dd = np.array(d_dagger(delta, d1, d2, d3, d4), dtype=float).reshape(2, 2)
        np.testing.assert_allclose(dd, H, rtol=1e-12, atol=1e-14 * np.abs(H).max())


def test_printed_eq42_offdiagonal_is_an_erratum():
    """The printed Ddag12 = delta (d2/(d1+d3) - d3/(d2+d4)) does not reproduce D12; the corrected one does.

    Analytic (D12 > 0, so d2 = 0): printed Ddag12 = -delta d3/d4 = -(D11 D22 + D12^2 - delta D12)/(delta -
    D12) < 0 < D12, while the corrected delta d3/(d1+d3) = D12. Reference values from Prop. 1.
    """
    D11, D12, D22, delta = 1.3, 0.4, 0.7, 1.1
    d1, d2, d3, d4 = (float(x) for x in proposition1(delta, D11, D12, D22))
    printed = delta * (d2 / (d1 + d3) - d3 / (d2 + d4))
    assert printed == pytest.approx(-(D11 * D22 + D12**2 - delta * D12) / (delta - D12), rel=1e-12)
    assert abs(printed - D12) > 1.0
    assert float(d_dagger(delta, d1, d2, d3, d4)[1]) == pytest.approx(D12, rel=1e-12)


# ------------------------------------------------------------------- dampers, spring, Assumption 2


def test_dampers_nonnegative_finite_and_spring(synthetic):
    """Where eq. 41 holds: d_i >= 0, finite where D12 != 0; K = delta^2/M2 (Prop. 1, K M2 = delta^2).

    At D12 = 0 (t = 0 here) the D12 <= 0 branch gives d4 = delta D11/|D12| = inf (rigid link) and the
    limits d1 = delta^2/D22, d2 = D11, d3 = 0 (docs, "D12 = 0"); Ddag = diag(D11, D22) there.
    """
    real, _, _ = synthetic
    ds = np.stack([real.d1, real.d2, real.d3, real.d4])
    assert np.all(ds >= 0)
    nz = real.D12 != 0
    assert np.all(np.isfinite(ds[:, nz]))
    assert np.count_nonzero(nz) == real.t.size - 1 and real.D12[0] == 0.0
    assert real.K == pytest.approx(real.delta**2 / M2, rel=1e-15)
    assert np.isinf(real.d4[0])
    assert real.d1[0] == pytest.approx(real.delta**2 / real.D22[0], rel=1e-14)
    assert real.d2[0] == pytest.approx(real.D11[0], rel=1e-14)
    assert real.d3[0] == 0.0
    dd = d_dagger(real.delta, real.d1, real.d2, real.d3, real.d4)
    for got, want in zip(dd, (real.D11, real.D12, -real.D12, real.D22), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    # Both branches of Prop. 1 are exercised: D12 of both signs on the grid.
    assert np.any(real.D12 > 0) and np.any(real.D12 < 0)


def test_default_delta_is_geometric_mean_inside_eq40(synthetic):
    """delta = sqrt(max|D12| * min ratio), strictly inside eq. 40's interval; it equalizes the worst
    blow-up factors 1/(1 - max|D12|/delta) (near dampers) and 1/(1 - delta/min ratio) (far dampers)."""
    real, _, _ = synthetic
    a = np.abs(real.D12)
    lo = a.max()
    nz = a > 0
    hi = np.min((real.D11[nz] * real.D22[nz] + a[nz] ** 2) / a[nz])
    assert real.delta == pytest.approx(np.sqrt(lo * hi), rel=1e-14)
    assert lo < real.delta < hi
    assert 1 / (1 - lo / real.delta) == pytest.approx(1 / (1 - real.delta / hi), rel=1e-12)


def test_delta_outside_eq40_is_rejected(synthetic):
    """A user delta on or outside (max|D12|, min ratio) (eq. 40) makes a damper infinite or negative."""
    real, _, _ = synthetic
    t = real.t
    for delta in (real.report.max_abs_D12, 0.5 * real.report.max_abs_D12, real.report.min_ratio * 1.01):
        with pytest.raises(RealizationError, match="strictly inside"):
            realize(t, real.D11, real.D12, real.D22, M2, delta=delta)


def test_check_assumption2_fails_with_clear_message():
    """A D(t) violating eq. 41, with hand-computed bounds (D11 = D22 = 0.5, so D11 D22 = 0.25).

    ratio_k = (0.25 + D12_k^2)/|D12_k|: samples D12 = 0, 0.5, 0.8, 1.5, -2 give inf, 1.0, 1.1125, 1.6667,
    2.125. max|D12| = 2 (sample 4) > min ratio = 1.0 (sample 1): eq. 41 fails by 1.0. Running check: at
    sample 3 the running max |D12| = 1.5 first exceeds the running min ratio 1.0, by 0.5.
    """
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    D11 = D22 = np.full(5, 0.5)
    D12 = np.array([0.0, 0.5, 0.8, 1.5, -2.0])
    rep = check_assumption2(D11, D12, D22, t=t)
    assert not rep.holds and rep.delta is None and rep.positive_definite
    assert rep.max_abs_D12 == 2.0 and rep.argmax_abs_D12 == 4
    assert rep.min_ratio == pytest.approx(1.0, rel=1e-15) and rep.argmin_ratio == 1
    assert rep.first_break == 3 and rep.first_break_gap == pytest.approx(0.5, rel=1e-15)
    msg = rep.explain()
    assert "Eq. 41 FAILS" in msg
    assert "by 1 (50.000% of max|D12|)" in msg
    assert "sample 4 (t = 0.4)" in msg and "sample 1 (t = 0.1)" in msg
    assert "first breaks at sample 3 (t = 0.3)" in msg and "by 0.5" in msg
    with pytest.raises(RealizationError) as exc:
        realize(t, D11, D12, D22, M2)
    assert isinstance(exc.value, ValueError) and "Eq. 41 FAILS" in str(exc.value)


def test_check_assumption2_not_positive_definite():
    """D22 <= 0 at a sample: D is not positive definite (eq. 35 needs D > 0), Assumption 2 cannot hold."""
    rep = check_assumption2([1.0, 1.0, 1.0], [0.1, 0.1, 0.1], [1.0, -0.2, 1.0], t=[0.0, 1.0, 2.0])
    assert not rep.holds and not rep.positive_definite and rep.first_not_pd == 1
    assert "not positive definite at sample 1 (t = 1)" in rep.explain()


def test_check_assumption2_zero_coupling():
    """D12 = 0 everywhere: eq. 40 is (0, inf); delta is the geometric mean of min/max sqrt(D11 D22)."""
    rep = check_assumption2([1.0, 4.0], [0.0, 0.0], [1.0, 4.0])
    assert rep.holds and np.isinf(rep.min_ratio) and rep.max_abs_D12 == 0.0
    assert rep.delta == pytest.approx(np.sqrt(1.0 * 4.0), rel=1e-15)


# ---------------------------------------------------------------------------- mechanism simulation


def test_mechanism_reproduces_controller(synthetic):
    """The Fig. 7 mechanism started at f0 = delta v2(0) outputs the controller's torque (eq. 35).

    Reference: the controller's own flywheel ODE integrated by solve_ivp (fixture). Also f = delta v2
    along the run (the map f' = f/delta = v2 derived in the docs).
    """
    real, v2, T_ctrl = synthetic
    t = real.t
    T_mech, f = simulate_mechanism(t, xdotf(t), real, real.spring_force(V2_0))
    assert np.max(np.abs(T_mech - T_ctrl)) / np.max(np.abs(T_ctrl)) < 1e-6
    assert np.max(np.abs(f / real.delta - v2)) / np.max(np.abs(v2)) < 1e-6


def test_mechanism_initial_force_map(synthetic):
    """Only f0 = delta v2(0) reproduces the controller; the printed "f' = delta f" (f0 = v2(0)/delta)
    does not, and its error is the flywheel's free mode.

    Analytic: two runs of the linear eq. 35 differ by dv2(t) = dv2(0) exp(-int_0^t D22/M2), with
    int_0^t D22 = 1.5 t + (0.4/0.7) sin(0.7 t), so T_wrong - T_ctrl = -D12(t) dv2(t) and
    dv2(0) = V2_0 (1/delta^2 - 1).
    """
    real, _, T_ctrl = synthetic
    t = real.t
    assert abs(real.delta - 1.0) > 0.5  # otherwise the two maps would coincide
    T_wrong, f_wrong = simulate_mechanism(t, xdotf(t), real, V2_0 / real.delta)
    dv2 = V2_0 * (1 / real.delta**2 - 1) * np.exp(-(1.5 * t + 0.4 / 0.7 * np.sin(0.7 * t)) / M2)
    scale = np.max(np.abs(T_ctrl))
    np.testing.assert_allclose(T_wrong - T_ctrl, -D12f(t) * dv2, rtol=0, atol=1e-6 * scale)
    assert np.max(np.abs(T_wrong - T_ctrl)) > 1e-3 * scale  # far above the 1e-6 of the right map


def test_mechanism_power_balance(synthetic):
    """Energy of the mechanism: f^2/(2K) - f0^2/(2K) = int (-T xdot) - int sum d_i dv_i^2.

    Derivation (docs, "Energy"): multiply the node balances by the node velocities. Per-damper
    dissipation is >= 0 (d_i >= 0), and its sum is the quadratic form of D: D11 xdot^2 + D22 (f/delta)^2
    (the skew off-diagonals cancel). Reference for the stored energy: the flywheel's M2 v2^2/2.
    """
    real, v2, _ = synthetic
    t = real.t
    pb = mechanism_power_balance(t, xdotf(t), real, real.spring_force(V2_0))
    assert pb.max_relative_residual < 1e-8
    assert np.all(pb.dissipation >= 0)
    fp = pb.f / real.delta
    total = real.D11 * xdotf(t) ** 2 + real.D22 * fp**2
    np.testing.assert_allclose(pb.dissipation.sum(axis=0), total, rtol=1e-11)
    np.testing.assert_allclose(pb.stored_energy, 0.5 * M2 * v2**2, rtol=1e-6)
    assert pb.passive()


def test_mechanism_releases_stored_energy_passively():
    """A charged spring returns energy to the machine ("the spring can ... release energy", Sec. IV) but
    never more than a bounded fraction of what it stored (passivity, eq. 7).

    Constant D = [[1, a], [-a, 1]], a = 1.5 (eq. 40 interval (1.5, 2.1667)). In flywheel terms
    dE/dt = a v2 u - v2^2 and the power returned is P_out = -u^2 - a v2 u. With y = -u/v2,
    P_out/(-dE/dt) = (a y - y^2)/(a y + 1) <= ((sqrt(1 + a^2) - 1)/a)^2 = 0.2864 (maximum at
    y = (sqrt(1 + a^2) - 1)/a), so the energy returned is <= 0.2864 E0 < E0.
    """
    t = np.linspace(0.0, 20.0, 2001)
    n = t.size
    a = 1.5
    real = realize(t, np.ones(n), np.full(n, a), np.ones(n), M2)
    xdot = -2.0 * np.exp(-t)  # moves against the spring's push: the device does work on the machine
    pb = mechanism_power_balance(t, xdot, real, real.spring_force(5.0))
    bound = ((np.sqrt(1 + a**2) - 1) / a) ** 2
    returned = -pb.input_work.min()
    assert 0.2 * pb.stored_energy[0] < returned <= bound * pb.stored_energy[0] * (1 + 1e-8)
    assert pb.passive()
    assert pb.max_relative_residual < 1e-8
    assert np.all(pb.dissipation >= 0)


def test_passive_realization_reproduces_the_simulated_controller():
    """Proposition 1 on a real closed-loop run: the spring-and-dampers mechanism of Fig. 7, driven by the
    simulated xdot(t) and started from f0 = delta v2(0), produces the dynamic damping controller's torque."""
    from conftest import dd_loop
    from smartgym.engine import run

    loop = dd_loop()
    tr = run(loop, 4.0, control_rate=2000.0, x0=0.0, xdot0=1.0)
    t = tr.column("t")
    real = realize(t, tr.column("damping_D11"), tr.column("damping_D12"), tr.column("damping_D22"), 1.0)
    assert real.report.holds
    torque, _ = simulate_mechanism(t, tr.column("xdot"), real, real.spring_force(tr.column("flywheel_velocity")[0]))
    T = tr.column("motor_torque")
    assert np.max(np.abs(torque - T)) < 1e-4 * np.max(np.abs(T))
