"""The safety supervisor, injected faults and the passivity layer (issue 6; smartgym.engine.safety).

Reference values: a fault is declared within one control period of becoming observable (the first faulty
sample for a NaN or an implausible jump; the watchdog's timeout for a lost or frozen sensor); the torque
limit at every sample; the safe state held until an explicit reset, and zero torque after it until an
explicit start (IEC 60204-1); and Part I eq. 7, ``int F xd >= -E(0)``, with the energy tank's tolerance
(derived in :func:`tank_tolerance`).
"""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, example, given, settings, target
from hypothesis import strategies as st

import smartgym
import strategies as S
from conftest import crank, hill_user
from smartgym.engine import ClosedLoop, run
from smartgym.families.velocity_field.design import VelocityFieldController
from smartgym.objectives import ModifiedPower
from smartgym.results.summary import passivity
from smartgym.scenarios import ScenarioError, builtin_path, load_scenario, parse_scenario
from smartgym.users import DamperUser, RandomUser

#: a supervisor for each built-in controller (the drawn runs' too): limits above what its scenario needs, a 5 ms
#: watchdog
SAFETY = S.SAFETY
WATCHDOG = S.WATCHDOG
START = 2.0
DT = 1e-3
ENCODER = 2 * math.pi / 4096  # a 12-bit encoder
#: (fault, how the supervisor sees it: "at once", "watchdog", or None when no check can, by design)
FAULTS = [
    (dict(kind="nan", signal="velocity", duration=0.005), "at once"),
    (dict(kind="nan", signal="position", duration=0.005), "at once"),
    (dict(kind="nan", signal="force", duration=0.005), "at once"),
    (dict(kind="spike", signal="velocity", duration=0.001, size=5.0), "at once"),
    (dict(kind="spike", signal="position", duration=0.001, size=0.2), "at once"),
    (dict(kind="dropout", signal="all", duration=0.05), "watchdog"),
    (dict(kind="stale", signal="all", duration=0.05), "watchdog"),
    (dict(kind="dropout", signal="all", duration=0.003), None),  # shorter than the watchdog: ridden through
    (dict(kind="bias", signal="force", duration=1.0, size=0.5), None),
    (dict(kind="delay", signal="velocity", duration=1.0, size=0.002), None),
    (dict(kind="quantization", signal="position", size=ENCODER), None),
    (dict(kind="torque_saturation", signal="torque", duration=1.0, size=2.0), None),
]


def scenario(name: str, faults=(), duration: float = 4.0, **safety):
    d = copy.deepcopy(load_scenario(builtin_path(name)).data)
    d["simulation"].update(mode="sampled", duration=duration)
    d["simulation"].pop("output_rate", None)
    d["safety"] = dict(SAFETY[name], watchdog_timeout=WATCHDOG, passivity="tank") | safety
    d["faults"] = [dict(f) for f in faults]
    if name == "kapadia-sec6":  # experiments short enough for a 4 s run
        d["reference"].update(settle_time=0.5, average_time=0.5, smoothing=0.1)
        d["controller"]["gain_condition"] = "report"  # eq. 21 is sufficient only; this filter is too fast for it
    return parse_scenario(d)


def tank_tolerance(torque: np.ndarray, encoder: float = 0.0) -> float:
    """How far below zero eq. 7's margin may go with the passivity layer. With an exact encoder, none: the
    command's work over a period is bounded for any motion within the acceleration bound (engine.safety
    ._tank_limit), so the tank never goes negative (1e-9 J for rounding). An encoder of step q rounds each
    position by e_k, |e_k| <= q/2, and the booked work sum T_k (x_k+1 - x_k) differs from the true one by
    sum T_k (e_k+1 - e_k) = T_n-1 e_n - T_0 e_0 - sum (T_k - T_k-1) e_k (summation by parts), at most
    q/2 (|T_0| + |T_n-1| + sum |T_k - T_k-1|)."""
    variation = abs(torque[0]) + abs(torque[-1]) + float(np.sum(np.abs(np.diff(torque))))
    return 1e-9 + 0.5 * encoder * variation


def integration_error(machine, x, xd, supplied, motor_work) -> float:
    """The plant integrator's own energy error, max |E_kin(t) - E_kin(0) - int F xd - int T xd|: the margin of
    eq. 7 is computed from the integrated ledger, the tank from exact T dx, and they differ by this (RK4 does
    not conserve energy exactly; with the torque held, int T xd is exact)."""
    kinetic = 0.5 * machine.inertia(x) * xd * xd
    return float(np.max(np.abs(kinetic - kinetic[0] - supplied - motor_work)))


@pytest.mark.parametrize("name", list(SAFETY))
@pytest.mark.parametrize(
    ("fault", "seen"), FAULTS, ids=lambda v: v["kind"] + "-" + v["signal"] if isinstance(v, dict) else str(v)
)
def test_fault_matrix(name, fault, seen):
    """Each built-in controller against each fault, with the passivity layer on: a fault that can be seen is
    detected within one control period of becoming observable and the safe state is held to the end (no
    reset); the others raise no alarm; the torque limit holds at every sample; and eq. 7 holds to the tank's
    tolerance."""
    f = dict(fault, start=START)
    r = smartgym.simulate(scenario(name, [f]))
    s = r.summary["safety"]
    df = r.timeseries
    t = df["t"].to_numpy()
    state = df["safety_state"].to_numpy()
    if seen is None:
        assert s["events"] == [], s["events"]
        assert np.all(state == 0.0)
    else:
        observable = START + (WATCHDOG if seen == "watchdog" else 0.0)
        first = s["events"][0]["time"]
        assert observable - 1e-9 <= first <= observable + DT * (1 + 1e-9), (first, observable)
        assert s["faults"][0]["within_one_period"]
        # the safe state from the detection to the end: no reset was asked for
        assert np.all(state[t >= first - 1e-12] == 1.0) and np.all(state[t < first - 1e-12] == 0.0)
        torque = df["motor_torque"].to_numpy()
        assert np.all(torque[t > first + 1e-12] == 0.0)  # zero_torque, from the next period on
    limit = SAFETY[name]["torque_limit"]
    assert np.all(np.abs(df["motor_torque"].to_numpy()) <= limit * (1 + 1e-12))
    tol = tank_tolerance(df["motor_torque"].to_numpy(), ENCODER if f["kind"] == "quantization" else 0.0)
    assert s["tank_min"] >= -tol, (s["tank_min"], tol)
    if name != "elbow-icl":  # the elbow's "supplied energy" is the muscle's work: eq. 7 is about the user's port
        machine = smartgym.build.build(r.scenario).loop.machine
        cols = [df[c].to_numpy() for c in ("x", "xdot", "supplied_energy", "motor_work")]
        assert r.summary["passivity"]["margin"] >= -tol - integration_error(machine, *cols)


def test_reset_goes_to_ready_and_only_a_start_restarts():
    """A fault (a NaN at 2 s), a reset at 2.5 s, a start at 3 s: safe (zero torque) until the reset, ready
    with zero torque after it (a reset never restarts motion), run after the start; each step logged."""
    fault = dict(kind="nan", signal="velocity", start=START, duration=0.005)
    r = smartgym.simulate(scenario("crank-part1", [fault], reset_times=[2.5], start_times=[3.0]))
    s = r.summary["safety"]
    assert [(e["time"], e["cause"]) for e in s["events"]] == [
        (2.0, "non-finite measurement"),
        (2.5, "reset"),
        (3.0, "start"),
    ]
    df = r.timeseries
    t, state, torque = df["t"].to_numpy(), df["safety_state"].to_numpy(), df["motor_torque"].to_numpy()
    assert np.all(state[(t >= 2.0) & (t < 2.5)] == 1.0) and np.all(state[(t >= 2.5) & (t < 3.0)] == 2.0)
    assert np.all(torque[(t > 2.0) & (t < 3.0)] == 0.0)
    assert np.all(state[t >= 3.0] == 0.0) and np.any(torque[t > 3.0] != 0.0)


def test_torque_noise_is_read_by_the_supervisor_where_the_law_reads_none():
    """PVFC and dynamic damping read no force (families/velocity_field: measures_force False), so on crank-part1 a
    torque noise would change nothing and is refused; behind crank-safety's supervisor the noisy measurement is
    checked against force_range = 60 N m: a noise of sigma = 1000 N m puts the first sample outside it with
    probability P(|20 + N(0, 1000)| > 60) = 0.95, and over the 0.05 s (50 samples) the supervisor faults on it
    (cause "user torque outside the sensor's range"); without the noise, a user of at most 26 N m never does."""
    with pytest.raises(ScenarioError, match=r"^simulation.torque_noise: nothing reads the measured user torque"):
        smartgym.build.build(load_scenario(builtin_path("crank-part1"), ["simulation.mode='sampled'",
                                                                         "simulation.torque_noise=0.1"]))  # fmt: skip
    short = ["simulation.duration=0.05"]
    quiet = smartgym.simulate(load_scenario(builtin_path("crank-safety"), short))
    assert quiet.summary["safety"]["events"] == []
    noisy = smartgym.simulate(load_scenario(builtin_path("crank-safety"), [*short, "simulation.torque_noise=1000"]))
    causes = [e["cause"] for e in noisy.summary["safety"]["events"]]
    assert causes[:1] == ["user torque outside the sensor's range"], causes


def test_a_start_without_a_reset_does_nothing():
    """The safe state is left only through a reset: a start alone is ignored (and not logged)."""
    fault = dict(kind="nan", signal="velocity", start=START, duration=0.005)
    r = smartgym.simulate(scenario("crank-part1", [fault], start_times=[3.0]))
    assert [e["cause"] for e in r.summary["safety"]["events"]] == ["non-finite measurement"]
    assert r.summary["safety"]["final_state"] == "safe"


def test_brake_safe_state_only_dissipates():
    """safe_state = "brake": after the fault the torque is -brake_gain qd on the last plausible velocity, so the
    motor's power T qd is never positive (up to the velocity's change over a period)."""
    fault = dict(kind="stale", signal="all", start=START, duration=0.05)
    r = smartgym.simulate(scenario("crank-part1", [fault], safe_state="brake", brake_gain=2.0))
    df = r.timeseries
    after = df["t"].to_numpy() > START + WATCHDOG + DT
    power = (df["motor_torque"] * df["xdot"]).to_numpy()[after]
    assert np.any(power < 0.0) and np.all(power <= 1e-6)


def pvfc_loop(gamma: float, user):
    """Part I's PVFC with a stiff flywheel coupling gamma (the scenario loader would refuse the rate for it:
    build.MAX_RATE_STEP), built directly: the case where sampling breaks the continuous guarantee."""
    h = hill_user()
    c = VelocityFieldController.design("pvfc", crank(), ModifiedPower(1.0).optimal_field(h), h, 1.0, None, gamma)
    return ClosedLoop(crank(), user, c)


LAYER = dict(torque_limit=50.0, velocity_limit=1e3, force_range=100.0, passivity="tank")


def layer(rate: float, **kw) -> dict:
    """The supervisor of the passivity tests: wide limits (only the passivity layer acts) and the plausibility
    bound the build would derive for this crank."""
    m_min, c_max = 0.41, 0.5 * (0.08 + 0.03)  # conftest.crank: M = 0.5 + 0.08 cos x + 0.03 sin x
    accel = 2.0 * (LAYER["torque_limit"] + LAYER["force_range"] + c_max * 30.0**2) / m_min
    bound = dict(inertia_min=m_min, force_bound=LAYER["force_range"] + c_max * 30.0**2)  # as build._safety
    return LAYER | dict(accel_max=accel, position_tolerance=math.inf) | bound | kw


def test_the_passivity_layer_matters():
    """Sampled at 200 Hz with gamma = 20 (4 gamma Ebar dt = 1.1) against a random user, PVFC gives the user more
    than it held: int F xd falls below -E(0). With the energy tank it does not, beyond the tolerance."""
    user = RandomUser(10.0, 10.0, 1)
    off = run(pvfc_loop(20.0, user), 20.0, mode="sampled", control_rate=200.0)
    on = run(pvfc_loop(20.0, user), 20.0, mode="sampled", control_rate=200.0, safety=layer(200.0))
    p_off = passivity(off.column("t"), off.column("supplied_energy"), off.column("stored_energy"))
    p_on = passivity(on.column("t"), on.column("supplied_energy"), on.column("stored_energy"))
    assert p_off["margin"] < -0.1
    cols = [on.column(c) for c in ("x", "xdot", "supplied_energy", "motor_work")]
    assert p_on["margin"] >= -tank_tolerance(on.column("motor_torque")) - integration_error(crank(), *cols)


@pytest.mark.parametrize("rate", [2000.0, 500.0, 200.0, 100.0, 50.0])
def test_the_layer_costs_nothing_on_a_hill_user(rate):
    """Dynamic damping with its Hill user, sampled from 2 kHz to 50 Hz: the controller absorbs the user's power,
    so the tank fills, and the layer, whose worst case counts the motor's own share of the acceleration exactly,
    changes no torque: the same run behind the same supervisor with and without it. (Without any supervisor the
    first sample differs: a supervisor sends no torque before two consecutive samples agree.)"""
    from conftest import dd_loop

    off = run(dd_loop(), 10.0, mode="sampled", control_rate=rate, safety=layer(rate, passivity="off"))
    on = run(dd_loop(), 10.0, mode="sampled", control_rate=rate, safety=layer(rate))
    np.testing.assert_array_equal(on.column("motor_torque"), off.column("motor_torque"))
    bare = run(dd_loop(), 10.0, mode="sampled", control_rate=rate).column("motor_torque")
    assert on.column("motor_torque")[0] == 0.0 != bare[0]


STATS = Path(os.environ.get("SMARTGYM_RELIABILITY_STATS", "/tmp/smartgym-reliability.json"))
_seen = {"cases": 0, "smallest_margin": math.inf, "worst": None}


@settings(deadline=None)
@given(
    kind=st.sampled_from(["pvfc", "dynamic_damping"]),
    gamma=st.floats(0.5, 40.0),
    rate=st.sampled_from([2000.0, 500.0, 200.0, 100.0, 50.0]),
    user=st.one_of(
        st.builds(RandomUser, st.floats(0.5, 40.0), st.floats(0.1, 30.0), st.integers(0, 10**6)),
        st.builds(DamperUser, st.floats(0.0, 20.0)),
    ),
    m0=st.floats(0.2, 2.0),
)
def test_adversarial_users_never_break_eq7_with_the_layer(kind, gamma, rate, user, m0):
    """Hypothesis, steered (target) towards the smallest passivity margin: any machine inertia, flywheel
    coupling and control rate, and bounded users who push, brake or oscillate up to 30 Hz. With the tank, int F
    xd >= -E(0) - tolerance in every case."""
    h = hill_user()
    machine = crank(m=(m0, 0.3 * m0), ms=(0.1 * m0,))
    c = VelocityFieldController.design(kind, machine, ModifiedPower(1.0).optimal_field(h), h, 1.0, None, gamma)
    loop = ClosedLoop(machine, user, c)
    m_min = 0.6 * m0
    accel = 2.0 * (50.0 + 100.0 + 0.5 * 0.4 * m0 * 30.0**2) / m_min
    bound = dict(inertia_min=m_min, force_bound=100.0 + 0.5 * 0.4 * m0 * 30.0**2)  # as build._safety
    safety = LAYER | dict(accel_max=accel, position_tolerance=math.inf) | bound
    # the plant is integrated at 0.5 ms or finer: its own energy error (the tolerance) stays small
    tr = run(loop, 5.0, mode="sampled", control_rate=rate, substeps=int(math.ceil(2000.0 / rate)), safety=safety)
    p = passivity(tr.column("t"), tr.column("supplied_energy"), tr.column("stored_energy"))
    cols = [tr.column(c) for c in ("x", "xdot", "supplied_energy", "motor_work")]
    tol = tank_tolerance(tr.column("motor_torque")) + integration_error(machine, *cols)
    margin = p["margin"] if math.isfinite(p["margin"]) else -math.inf
    target(-margin, label="passivity margin (negated)")
    _seen["cases"] += 1
    if margin < _seen["smallest_margin"]:
        _seen["smallest_margin"] = margin
        _seen["worst"] = dict(kind=kind, gamma=gamma, rate=rate, user=repr(user), m0=m0, margin=margin, tolerance=tol)
    STATS.write_text(json.dumps(_seen, indent=1))
    assert margin >= -tol, (margin, tol)


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        # the continuous mode takes the torque limit and the passivity layer only: the first key that needs
        # samples, in the table's order, is named
        (lambda d: d["simulation"].update(mode="continuous"), "safety.velocity_limit"),
        (
            lambda d: (
                d["simulation"].update(mode="continuous"),
                d.update(safety=dict(torque_limit=30.0, passivity="tank", watchdog_timeout=0.005)),
            ),
            "safety.watchdog_timeout",
        ),  # fmt: skip
        (lambda d: d["safety"].update(tank_threshold=0.1), "safety.tank_threshold"),  # the continuous layer's
        (lambda d: d["safety"].pop("velocity_limit"), "safety.velocity_limit"),
        (lambda d: d["safety"].update(torque_limit=-1.0), "safety.torque_limit"),
        (lambda d: d["safety"].update(safe_state="coast"), "safety.safe_state"),
        (lambda d: d["safety"].pop("force_range"), "safety.force_range"),
        (lambda d: d.update(faults=[{"kind": "nan", "start": 1.0, "signal": "torque"}]), "faults[0].signal"),
        (lambda d: d.update(faults=[{"kind": "melt", "start": 1.0}]), "faults[0].kind"),
        (lambda d: d.update(faults=[{"kind": "delay", "start": 1.0, "size": -0.1}]), "faults[0].size"),
    ],
)
def test_bad_safety_tables_are_refused_with_their_key(edit, key):
    """The supervisor needs samples (the continuous mode refuses every key but the torque limit and the passivity
    layer), positive limits, a known safe state, the speed limit and the sensor range; the sampled layer has no
    threshold; a fault names a known kind and a signal that has it."""
    d = copy.deepcopy(scenario("crank-part1").data)
    edit(d)
    with pytest.raises(ScenarioError) as err:
        smartgym.build.build(parse_scenario(d))
    assert err.value.key == key, str(err.value)


def test_output_contract_with_safety(tmp_path):
    """shared/tools/check_output.py: with [safety] or [[faults]] the time series has safety_state and the summary
    a safety section."""
    from output_contract import check_output

    fault = dict(kind="nan", signal="velocity", start=START, duration=0.005)
    folder = smartgym.simulate(scenario("crank-part2", [fault])).save(tmp_path / "safe")
    check_output(folder)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["safety"]["events"][0]["cause"] == "non-finite measurement"


# -- drawn machines, users and gains, for every controller (issue 6 item 4; tests/strategies.py) -----------------
#: cases per drawn test: the profile's (ci 60, deep 2000), and at least 150 (a case is a few tens of ms)
DRAWN = max(150, settings.default.max_examples)
DRAWN_STATS = STATS.with_name(STATS.stem + "-drawn.json")
_drawn: dict = {}


def _tally(label: str) -> dict:
    return _drawn.setdefault(label, {"tried": 0, "refused": 0, "refused_by": {}, "cases": 0, "faulted_by": {},
                                     "smallest_margin": math.inf, "worst": None})  # fmt: skip


def _write_drawn() -> None:
    DRAWN_STATS.write_text(json.dumps(_drawn, indent=1, default=str))


def drawn_run(label: str, d: dict):
    """Load and simulate a drawn scenario. One the loader refuses (a ScenarioError naming its key) is counted
    and rejected; tests/strategies.py draws inside the accepted region, so these stay rare."""
    s = _tally(label)
    s["tried"] += 1
    try:
        r = smartgym.simulate(parse_scenario(d))
    except ScenarioError as err:
        s["refused"] += 1
        s["refused_by"][err.key] = s["refused_by"].get(err.key, 0) + 1
        _write_drawn()
        assume(False)
    s["cases"] += 1
    events = r.summary["safety"]["events"]
    if events:  # the supervisor declared a fault: from then on the safe state's zero torque
        s["faulted_by"][events[0]["cause"]] = s["faulted_by"].get(events[0]["cause"], 0) + 1
    return r


def eq7(r) -> tuple[float, float]:
    """(eq. 7's margin, its tolerance: the tank's and the plant integrator's, as test_fault_matrix)."""
    df = r.timeseries
    machine = smartgym.build.build_machine(r.scenario.data["machine"])
    cols = [df[c].to_numpy() for c in ("x", "xdot", "supplied_energy", "motor_work")]
    tol = tank_tolerance(df["motor_torque"].to_numpy()) + integration_error(machine, *cols)
    margin = r.summary["passivity"]["margin"]
    return (margin if math.isfinite(margin) else -math.inf), tol


def motor_net_work(r) -> tuple[float, float]:
    """(-max int T qd, its tolerance) for the elbow: the tank starts at E_ctrl(0) = 0 (the ICL controller stores
    no energy), so with the layer the motor's net work never exceeds 0. The record's int T qd and the tank's
    sum T dx agree to rounding (T is held over each RK4 step, so the two integrals are the same linear invariant),
    which the tolerance allows beyond the tank's own."""
    work = r.timeseries["motor_work"].to_numpy()
    tol = tank_tolerance(r.timeseries["motor_torque"].to_numpy()) + 1e-12 * float(np.sum(np.abs(np.diff(work))))
    worst = float(np.max(work))
    return (-worst if math.isfinite(worst) else -math.inf), tol


def _check_drawn(label: str, d: dict, measure=eq7) -> None:
    r = drawn_run(label, d)
    margin, tol = measure(r)
    target(-margin, label="passivity margin (negated)")
    s = _tally(label)
    if margin < s["smallest_margin"]:
        s.update(smallest_margin=margin, worst=dict(margin=margin, tolerance=tol, scenario=d))
    _write_drawn()
    assert margin >= -tol, (margin, tol, d)


@settings(deadline=None, max_examples=DRAWN)
@example(S.builtin("crank-part1", 200.0, 4.0, {"kind": "random", "amplitude": 40.0, "bandwidth": 30.0, "seed": 1}))
@given(S.part1())
def test_drawn_part1_never_breaks_eq7_with_the_layer(d):
    """Hypothesis, steered (target) towards the smallest margin: Part I through the loader, with drawn machines,
    Hill surfaces, users (pushing, pulling, braking, oscillating up to 30 Hz) and gains (PVFC or dynamic damping,
    M2, Ebar, gamma up to the rate's bound, rho), sampled from 2 kHz to 200 Hz with the layer: int F xd >=
    -E(0) - tolerance in every case (Part I eq. 7)."""
    _check_drawn("part1", d)


@settings(deadline=None, max_examples=DRAWN)
@example(S.builtin("crank-part2", 1000.0, 4.0, {"kind": "random", "amplitude": 40.0, "bandwidth": 10.0, "seed": 1}))
@given(S.part2())
def test_drawn_part2_never_breaks_eq7_with_the_layer(d):
    """The same for Part II's self-optimizing controller: drawn machines, Hill surfaces (and the projection's
    bounds around them), adversaries and every gain of the controller (flywheel, energy, gamma, bounds, observer
    and adaptation, training inside Theorem 1's band, supervisor, a small basis); eq. 7 to the tolerance."""
    _check_drawn("part2", d)


@settings(deadline=None, max_examples=DRAWN)
@example(S.builtin("kapadia-sec6", 1000.0, 4.0, {"kind": "damper", "c": 2.0}))
@given(S.rise())
def test_drawn_rise_never_breaks_eq7_with_the_layer(d):
    """The same for the RISE controller, whose own Theorem 2 covers only a user with tau >= 0 (docs/rise.md):
    drawn inertias, exponential Hill users or adversaries, ks and beta (above eq. 21's bound, or reported only),
    the extremum search's parameters or a constant set-point; eq. 7 to the tolerance."""
    _check_drawn("rise", d)


@settings(deadline=None, max_examples=DRAWN)
@example(S.builtin("elbow-icl", 1000.0, 20.0))
@given(S.icl())
def test_drawn_elbows_motor_never_gives_energy_with_the_layer(d):
    """The ICL elbow assists by design; with the layer its motor's net work never exceeds the tank it started
    with, 0, whatever the drawn arm, muscle (strength, fatigue, stimulator), curl and gains (k1-k4, k_m, alpha,
    Gamma_e, Gamma_m, initial estimates, stacks, window)."""
    _check_drawn("icl", d, motor_net_work)


DRAWN_CONTINUOUS = max(60, settings.default.max_examples // 4)


@pytest.mark.parametrize(
    ("label", "strategy", "measure"),
    [
        ("part1-continuous", S.part1(mode="continuous"), eq7),
        ("part2-continuous", S.part2(mode="continuous"), eq7),
        ("rise-continuous", S.rise(mode="continuous"), eq7),
        ("icl-continuous", S.icl(mode="continuous"), motor_net_work),
    ],
)
def test_drawn_scenarios_never_break_eq7_with_the_continuous_layer(label, strategy, measure):
    """The drawn scenarios of the four tests above (machines, Hill surfaces, adversaries, every gain) in the
    continuous mode with its passivity layer (engine.safety.tank_torque): eq. 7 to the integrator's tolerance
    (the ICL elbow: its motor's net work never exceeds 0), steered by target() towards the smallest margin."""

    @settings(deadline=None, max_examples=DRAWN_CONTINUOUS)
    @given(strategy)
    def check(d):
        _check_drawn(label, d, measure)

    check()


@pytest.mark.parametrize(
    ("label", "strategy", "measure"),
    [("rise", S.rise(passivity="off"), eq7), ("icl", S.icl(passivity="off"), motor_net_work)],
)
def test_without_the_layer_drawn_cases_break_eq7(label, strategy, measure):
    """The layer is what holds eq. 7 above: searching the drawn scenarios without it (target() towards the most
    negative margin) finds cases the loader accepts that break it beyond the tolerance (RISE's Theorem 2 covers
    no user who pulls or brakes, docs/rise.md; the elbow's motor assists, docs/icl.md); the worst of them, with
    the layer, keeps eq. 7."""
    found = {"margin": math.inf}

    @settings(deadline=None, max_examples=60, database=None)
    @given(strategy)
    def search(d):
        margin, tol = measure(drawn_run(label + " without the layer", d))
        target(-margin, label="passivity margin (negated)")
        if margin < found["margin"]:
            found.update(margin=margin, tolerance=tol, scenario=d)

    search()
    s = _tally(label + " without the layer")
    s.update(smallest_margin=found["margin"], worst=dict(found))
    _write_drawn()
    assert found["margin"] < -found["tolerance"], found
    d = copy.deepcopy(found["scenario"])
    d["safety"]["passivity"] = "tank"
    margin, tol = measure(smartgym.simulate(parse_scenario(d)))
    assert margin >= -tol, (margin, tol)


def braking_pvfc(**safety) -> dict:
    """A Part I case the strategy drew (strategies.part1, rounded): PVFC at 2 kHz with gamma = 10.5, half the
    rate's bound (4 gamma Ebar / rate = 0.25, build.MAX_RATE_STEP), the flywheel started at the crank's speed,
    far below its desired one, and a user who brakes (c = 4.3 N m s/rad)."""
    d = S.builtin("crank-part1", 2000.0, 4.0, {"kind": "damper", "c": 4.3}, passivity="off")
    d["machine"].update(inertia=1.5, x0=1.5, xdot0=2.5)
    d["objective"] = {"rho": 1.7}
    hill = {"kind": "hill", "a": {"cos": [12.6, -0.6, 2.8]}, "b": {"cos": [4.0, -0.4]}}
    d["controller"] = {"kind": "pvfc", "flywheel_inertia": 0.3, "energy": 12.1, "flywheel_v0": 2.5, "gamma": 10.5,
                       "hill": hill}  # fmt: skip
    d["safety"].update(safety)
    return d


def test_a_drawn_pvfc_breaks_eq7_sampled_or_clipped_without_the_layer():
    """The PVFC of braking_pvfc, which the loader accepts, is passive in continuous time (Part I Theorem 1: margin
    > 0) but not sampled: without the layer it gives the braking user more than it held, by 0.098 J with a torque
    limit of 1 kN m and 0.012 J with the drawn one (30 N m). Its anti-windup knows [safety]'s limit, so the law never
    asks beyond it and nothing is clipped (before, it clipped at the machine's limit only, and the 30 N m run broke
    eq. 7 by 9.7 J: the flywheel kept the energy of the torque it asked for). Until the flywheel booked the torque
    applied (its family's ``applied`` kernel), the margins were 0.35 J and 0.05 J: the supervisor sends zero torque on
    the run's first, untrusted sample, and the flywheel had booked the -218 N m the law asked for there at 2.5 rad/s,
    0.27 J over the first 0.5 ms, as energy received. With the layer eq. 7 holds in both, to the tolerance."""
    d = braking_pvfc()
    c = copy.deepcopy(d)
    c["simulation"]["mode"] = "continuous"
    del c["safety"]
    assert eq7(smartgym.simulate(parse_scenario(c)))[0] > 0.0
    for limit, broken in ((1e3, -0.05), (30.0, -0.01)):
        r = smartgym.simulate(parse_scenario(braking_pvfc(torque_limit=limit)))
        assert r.summary["safety"]["torque_clipped_samples"] == 0
        assert eq7(r)[0] < broken
        margin, tol = eq7(smartgym.simulate(parse_scenario(braking_pvfc(torque_limit=limit, passivity="tank"))))
        assert margin >= -tol, (limit, margin, tol)


def pushing_pvfc(rate: float, **safety) -> dict:
    """Another Part I case the strategy drew (strategies.part1 with gamma = 0, rounded): PVFC with no convergence
    gain, so only the skew-symmetric coupling G exchanges energy between the crank and its flywheel (Part I eqs.
    19-21) and the loader's rate check (4 gamma Ebar = 0) has nothing to refuse, against a user who pushes and
    pulls with 26 N m, slowly (a sinusoid below 1 Hz)."""
    user = {"kind": "random", "amplitude": 26.0, "bandwidth": 0.76, "components": 1, "seed": 2}
    d = S.builtin("crank-part1", rate, 2.5, user, passivity="off")
    d["machine"].update(inertia={"cos": [0.56, -0.07], "sin": [0.0, -0.12]}, x0=4.6, xdot0=0.0)
    hill = {"kind": "hill", "a": {"cos": [13.8, -0.3, -0.8], "sin": [-0.7]}, "b": {"cos": [6.0]}}
    d["controller"] = {"kind": "pvfc", "flywheel_inertia": 0.22, "energy_margin": 0.05, "flywheel_v0": -1.0,
                       "gamma": 0.0, "hill": hill}  # fmt: skip
    d["safety"].update(safety)
    return d


@pytest.mark.parametrize("rate", [2000.0, 500.0])
def test_pvfc_without_a_gain_breaks_eq7_sampled_without_the_layer(rate):
    """The PVFC of pushing_pvfc, passive in continuous time (margin > 0), is not passive sampled, even at 2 kHz
    and with a torque limit it never reaches: without the layer the user gets 4.4 J (2 kHz) and 21 J (500 Hz)
    more than the machine held, because each period the coupling's torque is held while the strong user changes
    the crank's speed. With the layer eq. 7 holds."""
    c = pushing_pvfc(rate)
    c["simulation"]["mode"] = "continuous"
    del c["safety"]
    assert eq7(smartgym.simulate(parse_scenario(c)))[0] > 0.0
    r = smartgym.simulate(parse_scenario(pushing_pvfc(rate, torque_limit=1e4)))
    assert r.summary["safety"]["torque_clipped_samples"] == 0 and r.summary["safety"]["events"] == []
    assert eq7(r)[0] < -1.0
    margin, tol = eq7(smartgym.simulate(parse_scenario(pushing_pvfc(rate, torque_limit=1e4, passivity="tank"))))
    assert margin >= -tol, (margin, tol)


@given(amplitude=st.floats(0.5, 40.0), frequency=st.floats(0.1, 30.0), seed=st.integers(0, 10**6))
def test_the_drawn_sine_user_oscillates_at_the_drawn_frequency(amplitude, frequency, seed):
    """strategies.sine_user, a random user of one component: amplitude sin(2 pi f t + phi), so periodic with
    period 1/f and bounded by the amplitude."""
    user = smartgym.build.build_user(S.sine_user(amplitude, frequency, seed), 0, Path("."))
    t = np.linspace(0.0, 2.0, 97)
    now = np.array([user.force(ti, 0.0, 0.0) for ti in t])
    later = np.array([user.force(ti + 1.0 / frequency, 0.0, 0.0) for ti in t])
    np.testing.assert_allclose(later, now, atol=1e-6 * amplitude)
    quarter = np.array([user.force(ti + 0.25 / frequency, 0.0, 0.0) for ti in t])
    np.testing.assert_allclose(np.hypot(now, quarter), amplitude, rtol=1e-6)  # sin^2 + cos^2 = 1


@pytest.mark.parametrize("label", list(S.CONTROLLERS))
def test_the_strategies_draw_what_the_loader_accepts(label):
    """tests/strategies.py draws inside the region the loader accepts (its conditions computed from the drawn
    machine and user): at least 80% of the draws load, so the property tests above are not mostly rejections."""
    seen = {"tried": 0, "refused": []}

    @settings(deadline=None, max_examples=100, database=None)
    @given(S.CONTROLLERS[label]())
    def load(d):
        seen["tried"] += 1
        try:
            smartgym.build.build(parse_scenario(d))
        except ScenarioError as err:
            seen["refused"].append(str(err))

    load()
    assert len(seen["refused"]) <= 0.2 * seen["tried"], seen["refused"][:3]


def test_the_anti_windup_keeps_eq7_when_the_actuator_clips():
    """The PVFC of braking_pvfc in continuous time, its actuator limited to 30 N m (machine.torque_limit), which
    clips it. Part I eq. 7 needs the flywheel to gain only what the machine gave up: driven by the torque asked
    for, it booked the clipped difference as energy it never received and gave the braking user 9.5 J more than
    the machine held (measured before the anti-windup). Driven by the applied torque (velocity_field_kernels.
    dynamic_damping), eq. 7 holds to the integrator's tolerance, with no passivity layer."""
    d = braking_pvfc()
    d["simulation"]["mode"] = "continuous"
    del d["safety"]
    d["machine"]["torque_limit"] = 30.0
    r = smartgym.simulate(parse_scenario(d))
    torque = r.timeseries["motor_torque"].to_numpy()
    assert np.mean(np.abs(torque) >= 30.0 * (1 - 1e-12)) > 0.005  # the limit binds (on 1.4% of the samples)
    margin, tol = eq7(r)
    assert margin >= -tol, (margin, tol)


def _stronger_than_the_limit(family: str, mode: str) -> dict:
    """A random user of amplitude 42 N m against a 30 N m [safety] torque limit (the machine's own unlimited), gamma
    20, 2 s: for Part II the case test_drawn_part2_never_breaks_eq7_with_the_layer drew (it diverged to NaN at
    t = 1.899 s), for Part I dynamic damping on crank-part1's machine with the same user and limit."""
    if family == "part2":
        d = {
            "name": "crank-part2",
            "machine": {"kind": "rotary", "inertia": {"cos": [0.5], "sin": []}, "x0": 0.0, "xdot0": 0.0},
            "objective": {"rho": 1.0},
            "reference": {"kind": "optimal"},
            "controller": {
                "kind": "self_optimizing",
                "flywheel_inertia": 1.0,
                "basis": {"kind": "fourier", "size": 1},
                "bounds": {"a_min": 7.0, "b_min": 0.75, "b_max": 1.6875},
                "adaptation": {"observer_rate": math.e, "forgetting": 1.0, "gain": 1.0},
                "training": {
                    "v_high": 1.9703703703703705,
                    "v_low": 0.9851851851851853,
                    "turns": 1.0,
                    "filter_rate": 1.0,
                },  # fmt: skip
                "supervisor": {
                    "rule": "stochastic",
                    "threshold": 1.0,
                    "gamma1": 1.0,
                    "seed": 0,
                    "spline_time": 0.0,
                    "dwell_turns": 1.0,
                },  # fmt: skip
                "energy_margin": 1.0,
                "gamma": 20.0,
            },
        }
    else:
        d = copy.deepcopy(load_scenario(builtin_path("crank-part1")).data)
        d["machine"]["xdot0"] = 0.0
        d["controller"]["gamma"] = 20.0
        d["controller"]["hill"] = {"a": {"cos": [20.0, 4.0], "sin": [2.0]}, "b": {"cos": [4.0, 0.5]}}
    d["simulation"] = {"duration": 2.0, "mode": mode, "control_rate": 2000.0, "substeps": 1, "seed": 3}
    d["user"] = {"kind": "random", "amplitude": 42.0, "bandwidth": 1.0, "components": 5, "seed": 0}
    d["faults"] = []
    d["safety"] = {"torque_limit": 30.0, "passivity": "tank"}
    if mode == "sampled":
        d["safety"].update(velocity_limit=30.0, force_range=60.0, watchdog_timeout=0.005)
    return d


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
@pytest.mark.parametrize("family", ["part1", "part2"])
def test_the_flywheel_never_holds_more_than_it_was_given_when_safety_clips(family, mode):
    """The controller's own ledger, Part I eq. 24 with the damping of eq. 34: d/dt kappa_a = F xd - v_a^T B v_a
    <= F xd (B's dissipation F_d V (M xd^2 + M2 v2^2) / (2 Ebar) >= 0), so the augmented kinetic energy it holds,
    stored_energy, never exceeds kappa_a(0) + int F xd. The anti-windup keeps eq. 24 with the torque applied only
    if it knows the limit that cuts the command; [safety]'s was not given to it (only the machine's, here none),
    so its flywheel booked -T xd of the uncut command, which grows with v2 (T ~ gamma R12 v2, eq. 21): v2 grew as
    exp(gamma M V_d |xd| t) while the user held the crank backwards past the limit, to stored energies of 1e25 J
    (Part I) or NaN (Part II, both modes), the machine itself fine. 1e-6 J of slack for round-off: with B's
    dissipation the measured excess is 0 to the last digit."""
    r = smartgym.simulate(parse_scenario(_stronger_than_the_limit(family, mode)))
    ts = r.timeseries
    torque = ts["motor_torque"].to_numpy()
    assert np.mean(np.abs(torque) >= 30.0 * (1 - 1e-12)) > 0.05  # the limit binds
    excess = ts["stored_energy"] - ts["stored_energy"].iloc[0] - ts["supplied_energy"]
    assert float(excess.max()) <= 1e-6, float(excess.max())


#: cuts between the law and the plant that the law is not told of (only [safety]'s torque limit is): (the [safety]
#: keys added, the faults), each first binding about 0.5-1 s into _stronger_than_the_limit's 2 s
UNKNOWN_CUTS = {
    # 0.1 N m per period at 2 kHz: the law's command jumps by more
    "rate_limit": ({"torque_rate_limit": 200.0}, []),
    # a NaN velocity at t = 1 s: the supervisor trips to its safe state (zero torque) for the rest of the run
    "trip_to_zero_torque": ({}, [dict(kind="nan", signal="velocity", start=1.0, duration=0.001)]),
    # the actuator delivers at most 10 N m from 0.5 to 1.5 s
    "torque_saturation": ({}, [dict(kind="torque_saturation", signal="torque", start=0.5, duration=1.0, size=10.0)]),
}


def _binds(cut: str, ts) -> bool:
    """The cut did act: torque steps of exactly the rate limit, the safe state, or torques held at the fault's cap."""
    torque = ts["motor_torque"].to_numpy()
    if cut == "rate_limit":
        return np.mean(np.isclose(np.abs(np.diff(torque)), 0.1, rtol=1e-9, atol=0.0)) > 0.05
    if cut == "trip_to_zero_torque":
        after = ts["t"].to_numpy() > 1.0
        return bool(np.all(ts["safety_state"].to_numpy()[after] == 1.0) and np.all(torque[after] == 0.0))
    window = (ts["t"].to_numpy() > 0.5) & (ts["t"].to_numpy() < 1.5)
    return np.mean(np.abs(torque[window]) == 10.0) > 0.1


@pytest.mark.parametrize("cut", list(UNKNOWN_CUTS))
@pytest.mark.parametrize("family", ["part1", "part2"])
def test_the_flywheel_never_holds_more_than_it_was_given_under_cuts_it_does_not_know(family, cut):
    """test_the_flywheel_never_holds_more_than_it_was_given_when_safety_clips's bound (Part I eq. 24 with the damping
    of eq. 34: stored_energy <= kappa_a(0) + int F xd) under a cut the law is not told of, sampled. Eq. 35's balance
    ``T xd + M2 v2 v2dot = -v_a^T B v_a`` holds with the torque applied only if the flywheel is driven by it: the
    family's per-period ``applied`` kernel books the period's balance with the applied torque
    (velocity_field.kernels.flywheel_applied), so the machine and the flywheel together gain at most what the user
    gave, less B's dissipation. Driven by the command it computed, the flywheel booked -T xd of torques never
    applied (measured before: up to 1.8 J (Part I) and 32 J (Part II) above the bound under the rate limit, 1.2 kJ
    and 0.29 kJ after the trip, 1.3 kJ and 51 J under the saturation). 1e-6 J of slack for round-off, as there."""
    safety, faults = UNKNOWN_CUTS[cut]
    d = _stronger_than_the_limit(family, "sampled")
    d["safety"].update(safety)
    d["faults"] = copy.deepcopy(faults)
    ts = smartgym.simulate(parse_scenario(d)).timeseries
    assert _binds(cut, ts)
    excess = ts["stored_energy"] - ts["stored_energy"].iloc[0] - ts["supplied_energy"]
    assert float(excess.max()) <= 1e-6, float(excess.max())


@settings(max_examples=int(os.environ.get("SMARTGYM_WINDUP_EXAMPLES", "25")), deadline=None)
@given(
    amplitude=st.floats(35.0, 80.0),
    seed=st.integers(0, 2**16),
    rate=st.floats(20.0, 5000.0),
    gamma=st.floats(1.0, 20.0),
)
@example(amplitude=42.0, seed=0, rate=200.0, gamma=20.0)
def test_drawn_users_and_rate_limits_never_wind_the_flywheel_up(amplitude, seed, rate, gamma):
    """The bound of the test above for Part I's dynamic damping (crank-part1's machine and assumed user), sampled,
    against random users stronger than [safety]'s 30 N m limit and rate limits (N m/s) the law is not told of: the
    flywheel never holds more than it was given. The example is the case above, which broke it by 1.8 J before the
    applied torque was booked."""
    d = _stronger_than_the_limit("part1", "sampled")
    d["controller"]["gamma"] = gamma
    d["user"].update(amplitude=amplitude, seed=seed)
    d["safety"]["torque_rate_limit"] = rate
    ts = smartgym.simulate(parse_scenario(d)).timeseries
    excess = ts["stored_energy"] - ts["stored_energy"].iloc[0] - ts["supplied_energy"]
    target(float(excess.max()))
    assert float(excess.max()) <= 1e-6, float(excess.max())


def test_a_non_finite_stored_energy_trips_the_supervisor(tmp_path):
    """A law whose stored energy is no longer finite is broken, whatever torque it still asks for (the wind-up of a
    virtual store ends that way: v2^2 overflows long before the torque ~ gamma R12 v2 does). The supervisor trips to
    its safe state on it (cause "non-finite controller output", as for a non-finite torque), and the actuator gets
    zero torque from that period on; before, the finite command went on to the plant. Stepped through the Runtime
    (a run's record of an infinite stored energy stops simulate() with a DivergenceError: no NaN is saved)."""
    from smartgym.engine.safety import events
    from smartgym.runtime import Runtime, VirtualMachine

    law = tmp_path / "broken_store.py"
    law.write_text(
        "import math\nfrom smartgym.plugins import CompiledController, kernel\n\n\n@kernel\n"
        "def law(p, t, x, xd, force, y, o, dy, out):\n"
        "    out[0] = -1.0\n    out[1] = 0.0\n    out[2] = xd\n    out[3] = math.inf if t >= 0.05 else 0.0\n\n\n"
        "class BrokenStore(CompiledController):\n    law = law\n"
    )
    d = {
        "name": "broken-store",
        "simulation": {"duration": 0.1, "control_rate": 1000.0, "mode": "sampled"},
        "machine": {"kind": "constant_inertia", "inertia": 1.0, "xdot0": 1.0},
        "user": {"kind": "hill", "a": 5.0, "b": 2.0},
        "controller": {"kind": "plugin", "file": str(law), "class": "BrokenStore"},
        "safety": {"torque_limit": 40.0, "velocity_limit": 100.0, "force_range": 50.0},
    }
    scenario = parse_scenario(d)
    rt, vm = Runtime.from_scenario(scenario), VirtualMachine.from_scenario(scenario)
    t, x, xd, f = vm.reset()
    torques = {}
    for _ in range(100):
        torques[round(t, 9)] = tau = rt.step(t, x, xd, f)
        t, x, xd, f = vm.advance(tau)
    assert torques[0.049] == -1.0  # running, the law's command
    assert all(v == 0.0 for k, v in torques.items() if k >= 0.05)
    assert rt.safety_state == 1.0
    assert [e["cause"] for e in events(rt.io)] == ["non-finite controller output"]
    assert events(rt.io)[0]["time"] == pytest.approx(0.05, abs=1e-12)


def test_part2s_observer_sees_the_torque_applied_under_a_cut_it_does_not_know():
    """Part II eq. 11: the force observer's output is F_f = lambda/(s + lambda) F, the user's force filtered (eq. 12,
    with the NOTES.md erratum, models the machine F = d/dt(M xd) - C xd^2 - T with T the motor's torque). Reference,
    as test_self_optimizing.test_observer_output_is_the_filtered_user_force: the same filter on the simulated true
    force, by an adaptive solver. Under a torque_saturation fault the law is not told of (10 N m for 1 s against a
    42 N m user), an observer fed the law's command is off by the filtered cut (measured before: 16 N m); fed the
    applied torque (the family's ``applied`` kernel) it keeps to the sampled observer's own error, which holds xd
    over each period (measured: 0.06 N m with no cut). Tolerance 1% of the force's peak."""
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicSpline

    d = _stronger_than_the_limit("part2", "sampled")
    d["faults"] = copy.deepcopy(UNKNOWN_CUTS["torque_saturation"][1])
    ts = smartgym.simulate(parse_scenario(d)).timeseries
    assert _binds("torque_saturation", ts)
    t, F, Ff = ts["t"].to_numpy(), ts["user_force"].to_numpy(), ts["observed_force"].to_numpy()
    lam = d["controller"]["adaptation"]["observer_rate"]
    force = CubicSpline(t, F)
    ref = solve_ivp(lambda s, f: lam * (force(s) - f), (0, t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-10).y[0]
    assert np.max(np.abs(Ff - ref)) < 1e-2 * np.max(np.abs(F)), np.max(np.abs(Ff - ref))
