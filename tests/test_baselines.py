"""The isokinetic and isotonic families (issue 13): the baselines commercial machines run, each a folder of its own
and one line of the registry. Their reference values are the analytic steady states derived in the families'
kernel docstrings, for a constant inertia J and a user ``F = a - b v`` with constant a, b:

- isokinetic (PI loop that resists): ``J v' = a - b v + T`` with ``T = -(K_p e + K_i int e)`` while resisting; at
  rest ``v = V_c`` (the integral drives e to zero) and ``T = -(a - b V_c)``, provided ``0 < a - b V_c <=
  T_max``; with ``a - b V_c > T_max`` the torque saturates and ``a - b v = T_max``, so ``v = (a - T_max)/b``;
- isotonic (``T = -T_0`` above v_eps): ``J v' = a - b v - T_0``, so ``v -> (a - T_0)/b``, from rest no slower
  than the exponential of time constant J/b once out of the linear zone.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smartgym
from smartgym.families import family_of
from smartgym.families.registry import BUILTIN
from smartgym.scenarios import ScenarioError, parse_scenario

A, B, J = 20.0, 2.0, 1.0  # N m, N m s/rad, kg m^2


def scenario(controller: dict, reference: dict | None = None, duration: float = 8.0, **sim) -> smartgym.Scenario:
    data = {
        "name": "baseline",
        "simulation": {"duration": duration, "control_rate": 1000.0, **sim},
        "machine": {"kind": "constant_inertia", "inertia": J, "xdot0": 0.0},
        "user": {"kind": "hill", "a": A, "b": B},
        "controller": controller,
    }
    if reference is not None:
        data["reference"] = reference
    return parse_scenario(data)


def final(result, column: str) -> float:
    return float(result.timeseries[column].iloc[-1])


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_isokinetic_holds_the_set_speed_with_the_users_torque(mode):
    """V_c = 4 rad/s: the user's torque there is a - b V_c = 12 N m, within the (absent) limit, so the error goes
    to zero and the machine resists with exactly 12 N m."""
    r = smartgym.simulate(scenario({"kind": "isokinetic"}, {"kind": "constant", "value": 4.0}, mode=mode))
    assert final(r, "xdot") == pytest.approx(4.0, abs=1e-6)
    assert final(r, "motor_torque") == pytest.approx(-(A - B * 4.0), abs=1e-5)
    assert abs(r.summary["isokinetic"]["velocity_error_final_mean"]) < 1e-6
    assert r.summary["passivity"]["margin"] >= 0.0


def test_isokinetic_at_its_torque_limit_lets_the_user_settle_on_the_hill_surface():
    """T_max = 8 N m < 12: the machine cannot hold V_c = 4; the user settles where a - b v = T_max, v = 6 rad/s."""
    r = smartgym.simulate(scenario({"kind": "isokinetic", "torque_max": 8.0}, {"kind": "constant", "value": 4.0}))
    assert final(r, "xdot") == pytest.approx((A - 8.0) / B, abs=1e-6)
    assert final(r, "motor_torque") == pytest.approx(-8.0, abs=1e-9)


def test_isokinetic_lets_a_user_slower_than_the_set_speed_move_freely():
    """V_c = 12 rad/s > a/b = 10, the user's top speed: the loop never resists (T = 0 at every sample) and the
    user reaches the unloaded v = a/b, from rest as 10 (1 - exp(-b t/J))."""
    r = smartgym.simulate(scenario({"kind": "isokinetic"}, {"kind": "constant", "value": 12.0}))
    assert np.all(r.timeseries["motor_torque"].to_numpy() == 0.0)
    t = r.timeseries["t"].to_numpy()
    expected = A / B * (1.0 - np.exp(-B * t / J))
    assert np.max(np.abs(r.timeseries["xdot"].to_numpy() - expected)) < 1e-9


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_isotonic_user_settles_on_the_hill_surface_at_the_load(mode):
    """T_0 = 12 N m: v -> (a - T_0)/b = 4 rad/s, within 4 exp(-b (t - 1)/J) of it after the first second (the
    linear zone is crossed well within it); at t = 10 s that is 2e-7."""
    r = smartgym.simulate(scenario({"kind": "isotonic", "torque": 12.0}, duration=10.0, mode=mode))
    assert final(r, "xdot") == pytest.approx((A - 12.0) / B, abs=4.0 * math.exp(-B * 9.0 / J))
    assert final(r, "motor_torque") == pytest.approx(-12.0)
    assert r.summary["isotonic"]["velocity_final_mean"] == pytest.approx(4.0, abs=0.05)


@settings(max_examples=15, deadline=None)
@given(
    kind=st.sampled_from(["isokinetic", "isotonic"]),
    amplitude=st.floats(1.0, 60.0),
    seed=st.integers(0, 10**6),
    xdot0=st.floats(-5.0, 5.0),
)
def test_baselines_never_give_energy_whatever_the_user_does(kind, amplitude, seed, xdot0):
    """Both loads satisfy T xd <= 0 at every state (kernel docstrings), so for any user force (a random one,
    pushing and pulling) the motor's work never grows and Part I eq. 7 holds with margin >= 0."""
    controller = {"kind": "isokinetic"} if kind == "isokinetic" else {"kind": "isotonic", "torque": 5.0}
    reference = {"kind": "constant", "value": 3.0} if kind == "isokinetic" else None
    s = scenario(controller, reference, duration=2.0)
    data = dict(s.data)
    data["user"] = {"kind": "random", "amplitude": amplitude, "bandwidth": 3.0, "seed": seed}
    data["machine"] = {**data["machine"], "xdot0": xdot0}
    r = smartgym.simulate(parse_scenario(data))
    ts = r.timeseries
    assert np.all(ts["motor_torque"].to_numpy() * ts["xdot"].to_numpy() <= 0.0)
    assert np.all(np.diff(ts["motor_work"].to_numpy()) <= 1e-12)
    assert r.summary["passivity"]["margin"] >= -1e-9


@pytest.mark.parametrize(
    ("controller", "reference", "key"),
    [
        ({"kind": "isokinetic"}, None, "reference.kind"),
        ({"kind": "isokinetic"}, {"kind": "constant", "value": -1.0}, "reference.value"),
        # the gain set too large is named (its remedy offers the substeps too: test_a_huge_kp_is_refused_...)
        ({"kind": "isokinetic", "kp": 1e4}, {"kind": "constant", "value": 4.0}, "controller.kp"),
        ({"kind": "isotonic"}, None, "controller.torque"),
        ({"kind": "isotonic", "torque": 12.0, "v_eps": 1e-4}, None, "controller.v_eps"),
        # a rate no step resolves (T_0 / v_eps overflows): the gain is named, not a ZeroDivisionError
        ({"kind": "isotonic", "torque": 12.0, "v_eps": 5e-324}, None, "controller.v_eps"),
        ({"kind": "isotonic", "torque": 12.0}, {"kind": "constant", "value": 4.0}, "reference.kind"),
    ],
)
def test_bad_baseline_scenarios_name_the_key(controller, reference, key):
    with pytest.raises(ScenarioError) as err:
        smartgym.simulate(scenario(controller, reference))
    assert err.value.key == key, str(err.value)


@pytest.mark.parametrize(
    ("kp", "mode", "remedy"),
    [
        (1e6, "continuous", "give kp <= 500 N m s/rad, or a higher simulation.control_rate"),
        (1e6, "sampled", "give kp <= 500 N m s/rad, or a higher simulation.control_rate"),
        (1e4, "continuous", "give kp <= 500 N m s/rad, or simulation.substeps >= 20, or a higher"),
    ],
)
def test_a_huge_kp_is_refused_in_one_line_with_the_limit_and_a_kp_that_is_accepted(tmp_path, kp, mode, remedy):
    """``smartgym run`` on an isokinetic loop whose K_p/M_min exceeds what the 1 ms step resolves: exit 2, one line
    naming controller.kp, its rate in 1/s and the limit MAX_RATE_STEP / step = 0.5 / 1e-3 = 500 1/s, and a kp the
    rule accepts, K_p <= 500 1/s x M_min = 500 N m s/rad on J = 1 kg m^2 (for kp = 1e4 in the continuous mode, also
    the substeps that would resolve it: ceil(1e4 / 500) = 20). That kp, given, is accepted (exit 0)."""
    from click.testing import CliRunner

    from smartgym.cli import cli

    def run(kp):
        path = tmp_path / f"iso-{kp:g}.toml"
        path.write_text(
            f"name = 'iso'\n[simulation]\nduration = 0.01\nmode = '{mode}'\n[machine]\nkind = 'constant_inertia'\n"
            f"inertia = {J}\n[user]\nkind = 'hill'\na = {A}\nb = {B}\n[reference]\nkind = 'constant'\n"
            f"value = 2.0\n[controller]\nkind = 'isokinetic'\nkp = {kp:g}\nki = 100.0\n"
        )
        return CliRunner().invoke(cli, ["validate", str(path)])

    result = run(kp)
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert lines[0].startswith(f"error: controller.kp: {kp:.4g} N m s/rad makes the velocity loop's rate K_p/M_min = "
                               f"{kp:.4g} 1/s (M_min = 1 kg m^2), above the 500 1/s limit of the 0.001 s step"), lines[0]  # fmt: skip
    assert remedy in lines[0], lines[0]
    assert run(500.0).exit_code == 0


@pytest.mark.parametrize("name", ["isokinetic", "isotonic"])
def test_a_baseline_lives_in_its_folder_and_one_registry_line(name):
    """Adding a family touches its folder and the line of BUILTIN that names it: nothing else in the package
    names its kind."""
    root = Path(smartgym.__file__).parent
    assert f"smartgym.families.{name}" in BUILTIN
    assert family_of(name).name == name
    outside = [
        p.relative_to(root).as_posix()
        for p in root.rglob("*.py")
        if f'"{name}"' in p.read_text() and root / "families" / name not in p.parents
    ]
    assert outside == []


def test_no_module_outside_a_family_chooses_by_its_kind():
    """No comparison with a family's kind (``kind == "rise"``, ``kind in ("pvfc", ...)``) in any module outside
    that family's folder: the registry is the only place a kind leads to its family (issue 13, item 2)."""
    from kind_scan import kind_comparisons
    from smartgym.families import families

    root = Path(smartgym.__file__).parent
    assert kind_comparisons(root, [(root / "families" / f.name, f.kinds) for f in families()]) == []
