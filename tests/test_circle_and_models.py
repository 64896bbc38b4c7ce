"""Periodic functions, the machine of Part I eq. 1 and the optimal field of eq. 6."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smartgym.circle import PeriodicFunction as P
from smartgym.machines import ConstantInertiaMachine, RotaryMachine
from smartgym.objectives import ModifiedPower
from smartgym.users import AffineHillUser, DamperUser, Effort, ExponentialHillUser, RandomUser, RecordedUser

X = np.linspace(-7.0, 13.0, 401)


def test_fourier_value_and_derivative_are_the_series():
    """c0 + c1 cos x + c2 cos 2x + s1 sin x + s2 sin 2x and its term-by-term derivative."""
    f = P.fourier([1.0, 0.2, -0.05], [0.1, 0.03])
    v, dv = f.value_and_derivative(X)
    exact = 1 + 0.2 * np.cos(X) - 0.05 * np.cos(2 * X) + 0.1 * np.sin(X) + 0.03 * np.sin(2 * X)
    dexact = -0.2 * np.sin(X) + 0.1 * np.sin(2 * X) + 0.1 * np.cos(X) + 0.06 * np.cos(2 * X)
    np.testing.assert_allclose(v, exact, atol=1e-14)
    np.testing.assert_allclose(dv, dexact, atol=1e-14)


def test_table_spline_interpolates_is_periodic_and_smooth():
    """A periodic cubic spline passes through its table, repeats every 2 pi and is C1 across the wrap."""
    ang = np.linspace(0.3, 0.3 + 2 * np.pi, 13, endpoint=False)
    val = 0.5 + 0.1 * np.cos(ang) + 0.05 * np.sin(3 * ang)
    f = P.table(ang, val)
    np.testing.assert_allclose(f(ang), val, atol=1e-12)
    np.testing.assert_allclose(f(X), f(X + 2 * np.pi), atol=1e-12)
    eps = 1e-7
    for knot in (0.3, 0.3 + 2 * np.pi):
        assert f.derivative(knot - eps) == pytest.approx(f.derivative(knot + eps), abs=1e-5)
    # derivative against a central difference (analytic truth for a smooth function)
    h = 1e-6
    np.testing.assert_allclose(f.derivative(X), (f(X + h) - f(X - h)) / (2 * h), atol=1e-6)


@given(st.lists(st.floats(-0.2, 0.2), min_size=1, max_size=4), st.lists(st.floats(-0.2, 0.2), max_size=4))
def test_coriolis_is_half_the_inertia_slope(cos_tail, sin):
    """Part I, below eq. 1: dM/dx = 2C, checked against a central difference of M."""
    m = RotaryMachine(P.fourier([1.5, *cos_tail], sin))
    x = np.linspace(0, 2 * np.pi, 17)
    h = 1e-6
    np.testing.assert_allclose(m.coriolis(x), 0.5 * (m.inertia(x + h) - m.inertia(x - h)) / (2 * h), atol=1e-7)


def test_machine_acceleration_is_eq1():
    """xdd = (F + T - C xd^2) / M, Part I eq. 1."""
    m = RotaryMachine(P.fourier([0.5, 0.08], [0.03]))
    x, xd, F, T = 0.7, 2.0, 5.0, -3.0
    M, dM = m.inertia.value_and_derivative(x)
    assert m.acceleration(x, xd, F, T) == pytest.approx((F + T - 0.5 * dM * xd**2) / M, rel=1e-14)
    j = ConstantInertiaMachine.from_inertia(2.0)
    assert j.acceleration(1.0, 3.0, 4.0, 1.0) == pytest.approx(2.5)  # Kapadia eq. 1: J qdd = tau + u


def test_extrema_finds_the_fourier_extremes():
    """1 + 0.2 cos x + 0.1 sin x has extremes 1 +/- sqrt(0.2^2 + 0.1^2)."""
    lo, hi = P.fourier([1, 0.2], [0.1]).extrema()
    r = math.hypot(0.2, 0.1)
    assert lo == pytest.approx(1 - r, abs=1e-9) and hi == pytest.approx(1 + r, abs=1e-9)


@pytest.mark.parametrize("rho", [0.5, 1.0, 2.0])
def test_optimal_field_affine_is_eq6_and_matches_a_numeric_search(rho):
    """Part I eq. 6: V* = rho/(rho+1) a/b, F* = a/(rho+1); and the bounded search finds the same V*."""
    user = AffineHillUser(P.fourier([20, 4], [2]), P.fourier([4, 0.5]))
    J = ModifiedPower(rho)
    x = np.linspace(0, 2 * np.pi, 9)
    a, b = user.a(x), user.b(x)
    np.testing.assert_allclose(J.optimal_field(user)(x), rho / (rho + 1) * a / b, rtol=1e-13)
    np.testing.assert_allclose(J.optimal_force(user, x), a / (rho + 1), rtol=1e-12)
    numeric = [J.optimal_velocity_numeric(user, xi) for xi in x]
    np.testing.assert_allclose(numeric, rho / (rho + 1) * a / b, rtol=1e-6)


@pytest.mark.parametrize("rho", [1.0, 2.0])
def test_optimal_field_exponential_is_rho_over_a(rho):
    """d/dv [b exp(-a v) v^rho] = 0 at v = rho/a (Kapadia et al. Sec. VI: 10 rad/s for a = 0.1, rho = 1)."""
    user = ExponentialHillUser(0.1, 16.0)
    J = ModifiedPower(rho)
    assert J.optimal_field(user)(1.0) == pytest.approx(rho / 0.1)
    assert J.optimal_velocity_numeric(user, 1.0) == pytest.approx(rho / 0.1, rel=1e-6)


class _Surface:
    """A force-velocity relation of no user class of the package: the protocol ModifiedPower reads
    (smartgym.objectives.ForceVelocity), here the affine surface F = 20 - 4 v (Part I eq. 4, a and b constant)."""

    def hill(self, x, v):
        return 20.0 - 4.0 * np.asarray(v, float) + 0.0 * np.asarray(x, float)


class _SurfaceWithOptimum(_Surface):
    """The same surface, giving its optimum in closed form as a Hill user does (eq. 6) and refusing the search."""

    def modified_power_optimum(self, rho):
        from smartgym.references import ConstantField

        return ConstantField(rho / (rho + 1.0) * 20.0 / 4.0)

    def hill(self, x, v):
        raise AssertionError("searched numerically although the user gives V* in closed form")


@pytest.mark.parametrize("rho", [0.5, 1.0, 2.0])
def test_optimal_field_asks_the_users_force_velocity_relation_not_its_class(rho):
    """V* of any user with a force-velocity relation: searched numerically on hill(x, v) when the user gives no
    closed form, taken from the user when it does; both eq. 6's rho/(rho+1) a/b = rho/(rho+1) 5 rad/s."""
    J = ModifiedPower(rho)
    x = np.linspace(0, 2 * np.pi, 5)
    expected = rho / (rho + 1) * 5.0
    np.testing.assert_allclose(J.optimal_field(_Surface(), grid=8)(x), expected, rtol=1e-6)
    np.testing.assert_allclose(J.optimal_field(_SurfaceWithOptimum())(x), expected, rtol=1e-15)


def test_effort_factors():
    """Step: 1 before `at`, `factor` after. Decay: floor + (1 - floor) exp(-rate (t - start))."""
    a, b = P.constant(20.0), P.constant(4.0)
    step = AffineHillUser(a, b, Effort("step", at=10.0, factor=0.6))
    assert step.force(9.9, 0, 1.0) == pytest.approx(16.0) and step.force(10.0, 0, 1.0) == pytest.approx(9.6)
    decay = AffineHillUser(a, b, Effort("decay", rate=0.1, floor=0.5, start=5.0))
    assert decay.force(4.0, 0, 0.0) == pytest.approx(20.0)
    assert decay.force(15.0, 0, 0.0) == pytest.approx(20.0 * (0.5 + 0.5 * math.exp(-1.0)))


def test_fluctuating_effort():
    """Fluctuating: F = (1 + A sum_k w_k sin(2 pi f_k t + phi_k)) F_h with sum w_k = 1, so within (1 +- A) F_h;
    the same for an exponential surface, whose body is packed differently (the sinusoids sit after it)."""
    a, b = P.constant(20.0), P.constant(4.0)
    eff = Effort("fluctuating", amplitude=0.05, bandwidth=0.5, components=8, seed=3)
    freqs, phases, weights = eff.tail().reshape(3, 8)
    assert weights.sum() == pytest.approx(1.0) and np.all(freqs > 0) and np.all(freqs <= 0.5 * 1.001)
    t = np.linspace(0.0, 60.0, 3001)
    expected = 1.0 + 0.05 * np.sin(2 * np.pi * np.outer(t, freqs) + phases) @ weights
    for user, f_h in ((AffineHillUser(a, b, eff), 20.0 - 4.0 * 1.5), (ExponentialHillUser(0.1, 16.0, eff), None)):
        f_h = f_h if f_h is not None else 16.0 * math.exp(-0.1 * 1.5)
        f = np.array([user.force(ti, 0.3, 1.5) for ti in t])
        np.testing.assert_allclose(f, expected * f_h, rtol=1e-12)
        assert np.all(np.abs(f / f_h - 1.0) <= 0.05) and np.std(f / f_h) > 0.005


def test_effort_factors_of_a_record_follow_the_fluctuation():
    """A record's effort factors (the power gap's current surface, smartgym.studies.metrics) are the fluctuation's
    closed form ``1 + A sum_k w_k sin(2 pi f_k t + phi_k)`` at every sample: along a 1 kHz record of 300 s (its
    sinusoids turned sample by sample, resynchronized every 1000), across a change of spacing and a gap, along a
    spacing that creeps (each step within 1e-9 of the first, the times 4.5e-10 s off a uniform grid after 1000: no
    stretch of one spacing), and on a record of one sample."""
    from smartgym.users.effort import effort_factors

    a, b = P.constant(20.0), P.constant(4.0)
    eff = Effort("fluctuating", amplitude=0.05, bandwidth=0.5, components=16, seed=5)
    freqs, phases, weights = eff.tail().reshape(3, 16)
    up = np.asarray(AffineHillUser(a, b, eff).effort_array(), float)
    records = (
        np.arange(300_001) / 1000.0,
        np.concatenate([np.arange(2500) / 1000.0, 2.5 + np.arange(700) / 100.0, [40.0, 41.5, 41.75]]),
        np.cumsum(np.concatenate([[5.0], 1e-3 * (1.0 + 9e-10 * np.arange(1, 3000) / 1000.0)])),
        np.array([7.25]),
    )
    for t in records:
        out = np.empty_like(t)
        effort_factors(up, t, out)
        expected = 1.0 + 0.05 * np.sin(2 * np.pi * np.outer(t, freqs) + phases) @ weights
        np.testing.assert_allclose(out, expected, rtol=0.0, atol=1e-12)


def test_non_hill_users():
    """A damper brakes, F = -c xd; a random force stays within its amplitude; a record replays linearly."""
    assert DamperUser(2.0).force(0.0, 0.0, 3.0) == -6.0
    r = RandomUser(5.0, 3.0, seed=4)
    f = np.array([r.force(t, 0.0, 0.0) for t in np.linspace(0, 20, 4001)])
    assert np.max(np.abs(f)) <= 5.0 and np.std(f) > 0.1
    rec = RecordedUser((0.0, 1.0, 3.0), (0.0, 2.0, -2.0))
    assert rec.force(0.5, 0, 0) == pytest.approx(1.0) and rec.force(2.0, 0, 0) == pytest.approx(0.0)
    assert rec.force(9.0, 0, 0) == -2.0 and rec.force(-1.0, 0, 0) == 0.0
