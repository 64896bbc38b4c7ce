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
from hypothesis import given, settings, target
from hypothesis import strategies as st

import smartgym
from conftest import crank, hill_user
from smartgym.controllers import VelocityFieldController
from smartgym.engine import ClosedLoop, run
from smartgym.objectives import ModifiedPower
from smartgym.results.summary import passivity
from smartgym.scenarios import ScenarioError, builtin_path, load_scenario, parse_scenario
from smartgym.users import DamperUser, RandomUser

#: a supervisor for each built-in controller: limits above what its scenario needs, a 5 ms watchdog
SAFETY = {
    "crank-part1": dict(torque_limit=30.0, velocity_limit=30.0, force_range=60.0),
    "crank-part2": dict(torque_limit=30.0, velocity_limit=30.0, force_range=60.0),
    "kapadia-sec6": dict(torque_limit=60.0, velocity_limit=60.0, force_range=40.0),
    "elbow-icl": dict(torque_limit=10.0, velocity_limit=6.0, force_range=20.0),
}
WATCHDOG = 0.005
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
    changes no torque: the same run with and without it."""
    from conftest import dd_loop

    off = run(dd_loop(), 10.0, mode="sampled", control_rate=rate)
    on = run(dd_loop(), 10.0, mode="sampled", control_rate=rate, safety=layer(rate))
    np.testing.assert_array_equal(on.column("motor_torque"), off.column("motor_torque"))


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
            lambda d: (d["simulation"].update(mode="continuous"),
                       d.update(safety=dict(torque_limit=30.0, passivity="tank", watchdog_timeout=0.005))),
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
    from test_outputs import check_output

    fault = dict(kind="nan", signal="velocity", start=START, duration=0.005)
    folder = smartgym.simulate(scenario("crank-part2", [fault])).save(tmp_path / "safe")
    check_output(folder)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["safety"]["events"][0]["cause"] == "non-finite measurement"


_seen_all = {"cases": 0, "smallest_margin": math.inf, "worst": None}


@settings(deadline=None, max_examples=25)
@given(
    name=st.sampled_from(["crank-part2", "kapadia-sec6"]),
    rate=st.sampled_from([2000.0, 1000.0, 500.0, 200.0]),
    user=st.one_of(
        st.fixed_dictionaries(
            {
                "kind": st.just("random"),
                "amplitude": st.floats(0.5, 40.0),
                "bandwidth": st.floats(0.1, 30.0),
                "seed": st.integers(0, 10**6),
            }
        ),
        st.fixed_dictionaries({"kind": st.just("damper"), "c": st.floats(0.0, 20.0)}),
    ),
)
def test_part2_and_rise_never_break_eq7_with_the_layer(name, rate, user):
    """The adversarial users of the test above against Part II's self-optimizing controller and the RISE
    controller (whose own theorem covers no user that pulls or brakes), sampled, with the layer: eq. 7 holds
    to the integrator's error in every case."""
    d = copy.deepcopy(scenario(name, duration=5.0).data)
    d["user"] = user
    d["simulation"]["control_rate"] = rate
    d["simulation"]["substeps"] = int(math.ceil(2000.0 / rate))
    r = smartgym.simulate(parse_scenario(d))
    df = r.timeseries
    machine = smartgym.build.build(r.scenario).loop.machine
    cols = [df[c].to_numpy() for c in ("x", "xdot", "supplied_energy", "motor_work")]
    tol = tank_tolerance(df["motor_torque"].to_numpy()) + integration_error(machine, *cols)
    margin = r.summary["passivity"]["margin"]
    target(-margin, label="passivity margin (negated)")
    _seen_all["cases"] += 1
    if margin < _seen_all["smallest_margin"]:
        _seen_all["smallest_margin"] = margin
        _seen_all["worst"] = dict(name=name, rate=rate, user=user, margin=margin, tolerance=tol)
    STATS.with_name(STATS.stem + "-builtins.json").write_text(json.dumps(_seen_all, indent=1))
    assert margin >= -tol, (margin, tol)


@settings(deadline=None, max_examples=10)
@given(
    rate=st.sampled_from([2000.0, 1000.0, 500.0]),
    effectiveness=st.floats(0.02, 0.08),
    fatigue=st.floats(0.5, 1.0),
)
def test_the_layer_keeps_the_elbows_motor_from_giving_energy(rate, effectiveness, fatigue):
    """The ICL elbow's motor assists by design; with the layer its net work never exceeds the tank it started
    with, E_ctrl(0) = 0: int T qd <= 0, whatever the muscle (its strength and fatigue drawn)."""
    d = copy.deepcopy(scenario("elbow-icl", duration=20.0).data)
    d["simulation"]["control_rate"] = rate
    d["simulation"]["substeps"] = int(math.ceil(2000.0 / rate))
    d["controller"]["stack_interval"] = max(0.01, 1.0 / rate)
    d["user"] = {"kind": "fes_muscle", "effectiveness": effectiveness, "pulse_width_max": 300.0,
                 "fatigue": {"kind": "decay", "rate": 0.05, "floor": fatigue, "start": 5.0}}  # fmt: skip
    d["controller"]["gain_condition"] = "report"
    r = smartgym.simulate(parse_scenario(d))
    work = r.timeseries["motor_work"].to_numpy()
    assert r.summary["safety"]["tank_min"] >= -1e-9
    assert np.max(work) <= 1e-6 * max(1.0, float(np.max(np.abs(work))))
