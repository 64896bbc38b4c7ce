"""RISE velocity tracking and the online extremum search (Kapadia, Tatlicioglu & Dawson; issue 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import smartgym
from smartgym import ScenarioError, parse_scenario
from smartgym.build import build
from smartgym.families.rise.design import ConstantSetpoint, RiseController

BASE = {
    "name": "rise",
    "simulation": {"duration": 60.0},
    "machine": {"kind": "constant_inertia", "inertia": 1.0},
    "user": {"kind": "exponential", "a": 0.1, "b": 16.0},
    # the tests' fast set-point filters break eq. 21's sufficient condition: reported (a test below refuses it)
    "controller": {"kind": "rise", "ks": 5.0, "beta": 2.0, "gain_condition": "report"},
}
#: a faster search than the built-in scenario's (shorter experiments), to keep the tests short
FAST = {"kind": "extremum_search", "bracket": [1.0, 30.0], "settle_time": 12.0, "average_time": 3.0,
        "smoothing": 1.0, "tolerance": 0.02}  # fmt: skip


def scenario(**tables):
    data = {**BASE, **tables}
    return parse_scenario(data)


@pytest.mark.parametrize("inertia", [0.2, 1.0, 5.0])
def test_tracking_converges_for_an_inertia_the_controller_does_not_know(inertia):
    """Theorem 1: qd -> qd_d. The controller's parameters do not depend on J (it is never given J), and the
    same design tracks a 8 rad/s set-point on machines of 0.2, 1 and 5 kg m^2 (for 5, eq. 21's sufficient
    condition fails, so it is reported rather than refused)."""
    sc = scenario(
        machine={"kind": "constant_inertia", "inertia": inertia, "xdot0": 2.0},
        reference={"kind": "constant", "value": 8.0},
        controller={**BASE["controller"], "gain_condition": "report"},
    )
    plan = build(sc)
    np.testing.assert_array_equal(
        plan.loop.controller.pack(), build(scenario(reference=sc.data["reference"])).loop.controller.pack()
    )
    r = smartgym.simulate(sc)
    df = r.timeseries
    assert abs(df.xdot.iloc[-1] - 8.0) < 1e-3
    assert r.summary["tracking"]["e1_rms_final"] < 1e-4


def test_auxiliary_input_starts_at_zero_and_cancels_the_user():
    """Eq. 18's ``e(t0)`` term makes ``T(t0) = 0`` (the paper: "to ensure u(t0) = 0"; with eq. 8 it is
    ``u(t0) = -tau(t0)``). smartgym starts the set-point filter at the initial velocity, so that e(t0) = 0
    also when the machine starts away from the set-point: here at 3 rad/s with a set-point of 8. Then
    ``u(t0) = -16 exp(-0.3) = -11.853 N m`` (eq. 23 at the initial speed). A filter started at rest would give
    ``e(t0) = 3`` and, without the e(t0) term, ``T(t0) = -(ks + 1) 3 = -18 N m``.

    After t0, eq. 19 bounds the growth: ``|Tdot| <= (ks + 1)|r| + beta``, and with ``J qdd = T`` (eq. 9)
    ``|r| = |edot + e| <= |T|/J + int |T|/J + |qdd_d| + |qd_d - qd(t0)|``, where the filter's
    ``qd_d - qd(t0) = 5 (1 - e^-u sum_{k<4} u^k/k!) <= 5 u^4/24`` (u = t/1.5) is below 1e-8 rad/s for t <= 20 ms.
    Gronwall's lemma then gives ``|T(t)| <= beta (e^(ct) - 1)/c``, ``c = (ks + 1)(1 + t)/J``, which is below
    ``beta t (1 + (ks + 1) t / J)`` there ((e^x - 1)/x <= 1.07 for x = ct <= 0.123)."""
    ks, beta, j = 5.0, 2.0, 1.0
    sc = scenario(
        machine={"kind": "constant_inertia", "inertia": j, "xdot0": 3.0},
        reference={"kind": "constant", "value": 8.0},
        simulation={"duration": 0.1},
    )
    df = smartgym.simulate(sc).timeseries
    assert df.xdot.iloc[0] == 3.0 and df.v_desired.iloc[0] == 3.0
    assert df.auxiliary_input.iloc[0] == pytest.approx(0.0, abs=1e-12)
    assert df.motor_torque.iloc[0] == pytest.approx(-16.0 * math.exp(-0.3), rel=1e-12)
    early = df[df.t <= 0.02]
    bound = beta * early.t * (1.0 + (ks + 1.0) * early.t / j)
    assert np.all(np.abs(early.auxiliary_input) <= bound + 1e-12)


def test_the_closed_loop_search_is_brents_method():
    """The set-points the compiled loop tried are those scipy's bounded Brent chooses when given the same
    measured values (a replay), to round-off: the state machine inside the loop is Brent's method. The
    measured values themselves are the user's power 16 exp(-0.1 v) v at each set-point (eq. 24), to the
    tracking and settling error."""
    r = smartgym.simulate(scenario(reference=FAST, simulation={"duration": 250.0}))
    ex = r.summary["extremum"]
    tried = [e["setpoint"] for e in ex["evaluations"]]
    measured = {round(e["setpoint"], 12): e["average_objective"] for e in ex["evaluations"]}
    asked = []

    def f(v):
        asked.append(v)
        return -measured.get(round(v, 12), math.nan)

    minimize_scalar(f, bounds=(1.0, 30.0), method="bounded", options={"xatol": 0.02, "maxiter": len(tried)})
    np.testing.assert_allclose(asked[: len(tried)], tried, rtol=0, atol=1e-12)
    power = 16.0 * np.exp(-0.1 * np.array(tried)) * np.array(tried)
    np.testing.assert_allclose([e["average_objective"] for e in ex["evaluations"]], power, rtol=2e-3)
    assert ex["done"] and abs(ex["final_setpoint"] - 10.0) / 10.0 < 0.01


def test_search_finds_rho_over_rho_plus_one_a_over_b_on_an_affine_user():
    """On F = a - b qd (constant a, b), tau qd^rho peaks at rho/(rho+1) a/b (Part I eq. 6): 2.5 rad/s for
    a = 20, b = 4, rho = 1."""
    ref = {**FAST, "bracket": [0.5, 4.5]}
    r = smartgym.simulate(scenario(user={"kind": "hill", "a": 20.0, "b": 4.0}, reference=ref,
                                   simulation={"duration": 200.0}))  # fmt: skip
    ex = r.summary["extremum"]
    assert ex["done"] and abs(ex["final_setpoint"] - 2.5) / 2.5 < 0.01


def test_search_finds_two_over_a_for_rho_two():
    """For tau = b exp(-a qd), d/dqd [tau qd^rho] = 0 at rho/a (eq. 25): 20 rad/s for rho = 2, a = 0.1."""
    ref = {**FAST, "bracket": [1.0, 40.0]}
    r = smartgym.simulate(scenario(objective={"rho": 2.0}, reference=ref, simulation={"duration": 300.0}))
    ex = r.summary["extremum"]
    assert ex["done"] and abs(ex["final_setpoint"] - 20.0) / 20.0 < 0.01


def test_passive_with_a_pushing_user_and_not_with_a_braking_one():
    """Theorem 2 needs tau >= 0 (eq. 2): then int tau qd >= 0 here (zero initial energy, qd >= 0). A braking
    user (tau = -2 qd) breaks the premise, and the ledger shows the machine supplying the energy."""
    good = smartgym.simulate(scenario(reference={"kind": "constant", "value": 5.0}, simulation={"duration": 20.0}))
    assert good.summary["passivity"]["passive"] and good.summary["passivity"]["premise"]["tau_nonnegative"]
    bad = smartgym.simulate(scenario(user={"kind": "damper", "c": 2.0}, reference={"kind": "constant", "value": 5.0},
                                     simulation={"duration": 20.0}))  # fmt: skip
    p = bad.summary["passivity"]
    assert not p["premise"]["tau_nonnegative"] and not p["passive"]
    # the machine tracks 5 rad/s against -2 * 5 = -10 N m: it feeds the user about 50 W
    assert p["min_supplied_energy"] < -0.8 * 50.0 * 15.0


def test_torque_noise_gives_the_analytic_error_variance():
    """A noisy torque sensor (sampled mode): the controller cancels the measured torque, ``u = T - tau - n``
    (eq. 8), so the plant is ``J qdd = T - n`` (eq. 9 plus the noise), while the true torque drives the plant
    and the ledger. At a constant set-point held from the start (qd_d = qd(t0) = 5 rad/s), eq. 19 with the
    sgn term made small (beta = 0.05: the loop is then linear) gives ``J edd + (ks + 1)(edot + e) = -ndot``,
    ``e(s) = -s n(s) / (J s^2 + (ks + 1) s + (ks + 1))``. The noise is Gaussian, independent from sample to
    sample, held over each period h: below the loop's bandwidth (a few rad/s << pi/h) it is white with
    two-sided spectral density ``sigma^2 h``. The H2 norm of ``s / (J s^2 + a1 s + a0)`` is
    ``1 / (2 J a1)`` (for ``(b1 s + b0)/(s^2 + a1 s + a0)`` it is ``(b1^2 a0 + b0^2) / (2 a0 a1)``), so

        ``rms e = sigma sqrt(h / (2 J (ks + 1)))``: 9.13e-3, 4.88e-3 and 5.27e-3 rad/s for (ks, J) = (5, 1),
        (20, 1), (5, 3) with sigma = 1 N m, h = 1 ms.

    Over 98 s the rms has a sampling error of about 2% (the loop's correlation time is about a second):
    checked to 8%. With the paper's beta = 2 the sgn term's switching adds about 7%."""
    for ks, j in ((5.0, 1.0), (20.0, 1.0), (5.0, 3.0)):
        sim = {"duration": 100.0, "mode": "sampled", "control_rate": 1000.0, "seed": 4, "torque_noise": 1.0}
        r = smartgym.simulate(
            scenario(
                machine={"kind": "constant_inertia", "inertia": j, "xdot0": 5.0},
                reference={"kind": "constant", "value": 5.0},
                controller={"kind": "rise", "ks": ks, "beta": 0.05, "gain_condition": "report"},
                simulation=sim,
            )
        )
        df = r.timeseries
        rms = float(np.sqrt(np.mean(df.e1[df.t > 2.0] ** 2)))
        assert rms == pytest.approx(math.sqrt(1e-3 / (2.0 * j * (ks + 1.0))), rel=0.08), (ks, j)
        np.testing.assert_allclose(df.user_force, 16.0 * np.exp(-0.1 * df.xdot), rtol=1e-12)


def test_noise_needs_the_sampled_mode():
    with pytest.raises(ScenarioError, match="simulation.torque_noise"):
        build(scenario(reference={"kind": "constant", "value": 5.0}, simulation={"duration": 1.0, "torque_noise": 1.0}))


#: the closed forms of docs/rise.md, computed here from the roots of g'' and g''' (not from rise_kernels)
_U2 = 3.0 - math.sqrt(3.0)  # the root of g'' = u (1 - u + u^2/6) e^-u where |g'| is largest
_U3 = float(min(r.real for r in np.roots([1.0, -9.0, 18.0, -6.0]) if abs(r.imag) < 1e-12))  # g''' = 0
G1_MAX = _U2**2 * (3.0 - _U2) * math.exp(-_U2) / 6.0  # max |g'|, 0.13060
G2_MAX = _U3 * (1.0 - _U3 + _U3**2 / 6.0) * math.exp(-_U3)  # max |g''|, 0.16818


def test_theorem1_zetas_bound_the_second_and_third_derivatives_of_the_desired_velocity():
    """Eq. 21's bounds, derived from the paper. e = qd - qd_d (eq. 5) is a velocity error, so r = edot + e
    (eq. 6) gives ``J rdot = J q''' - J q_d''' + J edot`` (eq. 7) with ``J q''' = Tdot`` (eq. 9), and
    ``N = -J q_d''' + J edot + e`` (eq. 13). At e = edot = 0, ``N_d = -J q_d''' = -J qd_d''`` (eq. 14): the second
    derivative of the desired velocity qd_d, and ``Ndot_d = -J qd_d'''`` its third. So (eq. 17)
    ``zeta1 = J max|qd_d''|`` and ``zeta2 = J max|qd_d'''|``.

    A set-point step of D through four lags of rate omega gives
    ``qd_d = qd(t0) + D (1 - e^-u sum_{k<4} u^k/k!)``, u = omega t, whose derivative is ``D omega g(u)`` with
    ``g = u^3 e^-u / 6``; so ``qd_d'' = D omega^2 g'(u)``, ``g' = u^2 (3 - u) e^-u / 6``, largest in modulus
    where g'' = 0, at u = 3 - sqrt 3: ``(2 sqrt 3 - 3) e^(sqrt 3 - 3) = 0.13060``; and
    ``qd_d''' = D omega^3 g''(u)``, ``g'' = u (1 - u + u^2/6) e^-u``, largest where
    ``g''' = (1 - 3u + 3u^2/2 - u^3/6) e^-u = 0``, at the smallest root of u^3 - 9u^2 + 18u - 6, u = 0.41577:
    0.16818. For a 10 rad/s step from rest through lags of 2 s (omega = 0.5) and J = 1:
    ``zeta1 = 10 0.25 0.13060 = 0.32650`` and ``zeta2 = 10 0.125 0.16818 = 0.21023`` N m/s, so beta = 0.6 meets
    eq. 21 and beta = 0.5 does not. (The third and fourth derivatives instead would give 0.210 and 0.625.)
    Linear in J and in the step: J = 3 from 5 rad/s (D = 5) gives 1.5 times these."""
    assert G1_MAX == pytest.approx((2.0 * math.sqrt(3.0) - 3.0) * math.exp(math.sqrt(3.0) - 3.0), rel=1e-14)
    c = RiseController.design(5.0, 0.6, ConstantSetpoint(10.0, smoothing=2.0))
    a, b = c.theorem1(1.0), c.theorem1(3.0, xdot0=5.0)
    assert a.zeta1 == pytest.approx(10.0 * 0.5**2 * G1_MAX, rel=1e-12)
    assert a.zeta2 == pytest.approx(10.0 * 0.5**3 * G2_MAX, rel=1e-12)
    assert (a.zeta1, a.zeta2) == (pytest.approx(0.32650, abs=1e-5), pytest.approx(0.21023, abs=1e-5))
    assert b.zeta1 == pytest.approx(1.5 * a.zeta1, rel=1e-12) and b.zeta2 == pytest.approx(1.5 * a.zeta2, rel=1e-12)
    assert a.holds and not RiseController.design(5.0, 0.5, ConstantSetpoint(10.0, smoothing=2.0)).theorem1(1.0).holds


def test_theorem1_zetas_are_those_of_the_desired_velocity_the_controller_tracks():
    """The bounds against the run: the recorded qd_d (``v_desired``) of a 10 rad/s constant set-point from rest
    (the constant set-point's lags of 1.5 s, omega = 2/3), differentiated by finite differences at the 1 ms
    samples. Its largest |qd_d''| and |qd_d'''| are zeta1 and zeta2 of the summary (J = 1): never above them (a
    bound) and equal to 1e-5 (the closed form of the test above is attained)."""
    r = smartgym.simulate(scenario(reference={"kind": "constant", "value": 10.0}, simulation={"duration": 15.0}))
    t, v = r.timeseries.t.to_numpy(), r.timeseries.v_desired.to_numpy()
    h = t[1] - t[0]
    d2 = float(np.max(np.abs(np.diff(v, 2)))) / h**2
    d3 = float(np.max(np.abs(np.diff(v, 3)))) / h**3
    t1 = r.summary["theorem1"]
    w = 1.0 / 1.5
    assert t1["zeta1"] == pytest.approx(10.0 * w**2 * G1_MAX, rel=1e-12)
    assert t1["zeta2"] == pytest.approx(10.0 * w**3 * G2_MAX, rel=1e-12)
    assert d2 <= t1["zeta1"] * (1 + 1e-6) and d2 == pytest.approx(t1["zeta1"], rel=1e-5)
    assert d3 <= t1["zeta2"] * (1 + 1e-6) and d3 == pytest.approx(t1["zeta2"], rel=1e-5)


@pytest.mark.parametrize(
    ("reference", "key", "fragment"),
    [
        ({"kind": "extremum_search", "bracket": [5.0, 2.0]}, "reference.bracket", "0 < lo < hi"),
        ({"kind": "extremum_search", "bracket": [1.0, 2.0, 3.0]}, "reference.bracket", "at most 2"),
        ({"kind": "optimal"}, "reference.kind", "set-point"),
        ({"kind": "extremum_search", "bracket": [1.0, 30.0], "method": "golden"}, "reference.method", "brent"),
    ],
)
def test_bad_rise_scenarios_name_the_key(reference, key, fragment):
    with pytest.raises(ScenarioError, match=key) as err:
        build(scenario(reference=reference))
    assert fragment in str(err.value)


def test_extremum_search_is_refused_for_a_velocity_field_controller():
    data = {**BASE, "reference": FAST, "controller": {"kind": "dynamic_damping"}}
    with pytest.raises(ScenarioError, match="reference.kind"):
        build(parse_scenario(data))


def test_validate_prints_theorem1s_gain_condition():
    """The check a user can run before a session: `smartgym validate` states eq. 21 for the scenario."""
    from click.testing import CliRunner

    from smartgym.cli import cli

    out = CliRunner().invoke(cli, ["validate", "kapadia-sec6"])
    line = next(ln for ln in out.output.splitlines() if "Kapadia Theorem 1 (eq. 21)" in ln)
    assert out.exit_code == 0 and line.endswith("; holds"), out.output
    out = CliRunner().invoke(
        cli, ["validate", "kapadia-sec6", "--set", "machine.inertia=3", "--set", "controller.gain_condition=report"]
    )
    line = next(ln for ln in out.output.splitlines() if "Kapadia Theorem 1 (eq. 21)" in ln)
    assert out.exit_code == 0 and "does not hold" in line, out.output


def test_a_failing_gain_condition_is_refused_unless_reported():
    """Eq. 21 for a machine three times heavier than the search's filter allows: refused at loading, exit code 2,
    naming controller.beta and the beta it would need; with gain_condition = "report" it is only reported."""
    from click.testing import CliRunner

    from smartgym.cli import cli

    out = CliRunner().invoke(cli, ["validate", "kapadia-sec6", "--set", "machine.inertia=3"])
    assert out.exit_code == 2 and out.output.startswith("error: controller.beta: Theorem 1's gain condition")
    assert "Traceback" not in out.output


@pytest.mark.parametrize(
    ("smoothing", "beta", "refused"),
    [
        # lags of 5 s (omega = 0.2), steps up to 30 rad/s, J = 1: zeta1 + zeta2 = 30 (0.04 0.13060 + 0.008 0.16818)
        # = 0.197 (the third and fourth derivatives would give 0.088, and accept beta = 0.15)
        ("5.0", "0.15", True),
        ("5.0", "0.25", False),
        # lags of 1 s: 30 (0.13060 + 0.16818) = 8.96 (the third and fourth derivatives would give 35.0, and refuse 10)
        ("1.0", "10", False),
        ("1.0", "8.5", True),
    ],
)
def test_the_gain_condition_at_loading_uses_the_desired_velocitys_second_and_third_derivatives(
    smoothing, beta, refused
):
    """Eq. 21 at loading (``gain_condition = "refuse"``, the default) with zeta1 = J D omega^2 max|g'| and
    zeta2 = J D omega^3 max|g''| (derived in the tests above), D = 30 rad/s the largest step of kapadia-sec6's
    search from rest over the bracket [1, 30]."""
    from click.testing import CliRunner

    from smartgym.cli import cli

    args = ["validate", "kapadia-sec6", "--set", f"reference.smoothing={smoothing}", "--set", f"controller.beta={beta}"]
    out = CliRunner().invoke(cli, args)
    w = 1.0 / float(smoothing)
    need = 30.0 * (w**2 * G1_MAX + w**3 * G2_MAX)
    if refused:
        assert out.exit_code == 2 and out.output.startswith("error: controller.beta: Theorem 1's gain condition")
        assert f"zeta1 + zeta2 = {need:.4g} N m/s" in out.output
    else:
        assert out.exit_code == 0 and " holds" in out.output, out.output


def test_an_unfinished_search_says_so():
    """A run shorter than the search reports the set-point it held, marked as not found yet."""
    r = smartgym.simulate(scenario(reference=FAST, simulation={"duration": 20.0}))
    ex = r.summary["extremum"]
    assert not ex["done"] and "note" in ex
    assert any("NOT finished" in item["label"] for item in r.summary["headline"])
