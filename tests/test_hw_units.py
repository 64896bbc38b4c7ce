"""Drive settings: SI <-> drive units, exactly, both ways, with the sign; and errors naming the field.

Reference values, worked by hand: a 4096-count encoder on a motor geared 10:1 to the crank makes 40960 counts per
crank revolution, so 40960 counts are 2 pi rad and 10240 counts/s are pi/2 rad/s. A motor rated 2000 mN m (6076h)
gives 2 mN m per per-mille at the motor, 20 mN m = 0.02 N m per per-mille at the crank: 10 N m at the crank is 1 N m
at the motor, 500 per-mille. An ideal gearbox passes power unchanged (T_m w_m = T xdot), whichever way the motor is
mounted.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from smartgym.hardware.units import DriveSettings
from smartgym.scenarios import ScenarioError

GEARED = DriveSettings(counts_per_revolution=4096, gear_ratio=10.0, rated_torque=2000.0)
REVERSED = DriveSettings(counts_per_revolution=4096, gear_ratio=10.0, rated_torque=2000.0, torque_sign=-1)


def test_counts_to_radians_exactly():
    assert GEARED.position(40960) == 2 * math.pi
    assert GEARED.velocity(10240) == math.pi / 2
    assert GEARED.counts(2 * math.pi) == 40960
    assert GEARED.counts_per_second(math.pi / 2) == 10240


def test_torque_in_per_mille_of_the_rated_torque():
    assert GEARED.per_mille(10.0) == 500
    assert GEARED.torque(500) == 10.0
    assert GEARED.torque_step == 0.02
    assert GEARED.per_mille(0.01) == 0  # half a step rounds to even
    assert GEARED.per_mille(0.03) == 2  # one and a half steps round to even


def test_the_sign_flips_motion_and_torque_alike():
    assert REVERSED.per_mille(10.0) == -500
    assert REVERSED.torque(-500) == 10.0
    assert REVERSED.position(40960) == -2 * math.pi
    assert REVERSED.to_turns(2 * math.pi) == -10.0
    assert REVERSED.motor_torque(10.0) == -1.0


@pytest.mark.parametrize("settings", [GEARED, REVERSED])
def test_the_gearbox_passes_power_unchanged(settings):
    """T_m w_m = T xdot: the motor's torque (from per-mille) times its speed (counts/s to rad/s at the motor)."""
    torque, xdot = 7.3, 2.5
    motor_torque = settings.per_mille(torque) * settings.rated_torque / 1e6  # N m at the motor
    motor_speed = settings.counts_per_second(xdot) * 2 * math.pi / settings.counts_per_revolution  # rad/s
    assert motor_torque * motor_speed == pytest.approx(torque * xdot, rel=settings.torque_step / torque + 1e-4)
    assert settings.motor_torque(torque) * settings.to_turns(xdot) * 2 * math.pi == pytest.approx(torque * xdot)


def test_the_command_saturates_to_int16_and_a_non_finite_torque_is_no_torque():
    assert GEARED.per_mille(1e9) == 32767
    assert GEARED.per_mille(-1e9) == -32768
    assert GEARED.per_mille(math.nan) == 0
    assert GEARED.per_mille(math.inf) == 0
    assert GEARED.motor_torque(math.nan) == 0.0


@given(pm=st.integers(-32768, 32767), sign=st.sampled_from([1, -1]))
def test_per_mille_round_trips(pm, sign):
    s = DriveSettings(gear_ratio=7.5, rated_torque=1234.0, torque_sign=sign)
    assert s.per_mille(s.torque(pm)) == pm


@given(counts=st.integers(-(2**31), 2**31 - 1), sign=st.sampled_from([1, -1]))
def test_counts_round_trip(counts, sign):
    s = DriveSettings(counts_per_revolution=10000, gear_ratio=3.0, torque_sign=sign)
    assert s.counts(s.position(counts)) == counts
    assert s.counts_per_second(s.velocity(counts)) == counts


@given(torque=st.floats(-100, 100))
def test_a_commanded_torque_is_within_half_a_step(torque):
    assert abs(GEARED.torque(GEARED.per_mille(torque)) - torque) <= GEARED.torque_step / 2 + 1e-12


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ({"protocol": "canopen"}, "drive.protocol", "cia402"),
        ({"node_id": 0}, "drive.node_id", "1-127"),
        ({"protocol": "odrive", "node_id": 64}, "drive.node_id", "0-63"),
        ({"node_id": 2.0}, "drive.node_id", "whole number"),
        ({"counts_per_revolution": 0}, "drive.counts_per_revolution", "whole number"),
        ({"gear_ratio": 0.0}, "drive.gear_ratio", "> 0"),
        ({"gear_ratio": math.nan}, "drive.gear_ratio", "> 0"),
        ({"rated_torque": -1.0}, "drive.rated_torque", "mN m"),
        ({"torque_sign": 0}, "drive.torque_sign", "1 or -1"),
        ({"torque_sign": True}, "drive.torque_sign", "1 or -1"),
        ({"heartbeat_period": 0}, "drive.heartbeat_period", "> 0"),
        ({"gear": 2.0}, "drive.gear", "gear_ratio"),
    ],
)
def test_a_bad_field_is_named(table, key, words):
    with pytest.raises(ScenarioError) as err:
        DriveSettings.from_mapping(table)
    assert err.value.key == key
    message = str(err.value)
    assert message.startswith(f"{key}: ") and words in message and "\n" not in message


DRIVE_SCENARIO = """
name = "drive-table"
[simulation]
duration = 1.0
mode = "sampled"
control_rate = 500.0
[machine]
kind = "rotary"
inertia = 0.5
[user]
kind = "hill"
a = 20.0
b = 4.0
[controller]
kind = "dynamic_damping"
flywheel_inertia = 1.0
[drive]
"""


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ('protocol = "odrive"\nnode_id = 100', "drive.node_id"),  # 7 bits fit the schema, not an ODrive's 6
        ('protocol = "cia402"\nnode_id = 0', "drive.node_id"),
        ('protocol = "cia402"\nnode_id = 1\ntorque_sign = 0', "drive.torque_sign"),
        ('protocol = "cia402"\nnode_id = 1\ngear = 3.0', "drive.gear"),
        ('protocol = "canopen"\nnode_id = 1', "drive.protocol"),
        ('protocol = "cia402"\nnode_id = 1\nsafe_state = "brake"', "drive.safe_state"),
    ],
)
def test_a_bad_drive_table_is_refused_on_loading_with_exit_2(tmp_path, table, key):
    from click.testing import CliRunner

    from smartgym.cli import cli

    path = tmp_path / "drive.toml"
    path.write_text(DRIVE_SCENARIO + table + "\n")
    result = CliRunner().invoke(cli, ["validate", str(path)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), result.stderr
    assert "Traceback" not in result.output


def test_a_drive_table_loads_with_its_defaults(tmp_path):
    import smartgym

    path = tmp_path / "drive.toml"
    path.write_text(DRIVE_SCENARIO + 'protocol = "odrive"\nnode_id = 3\ngear_ratio = 10.0\n')
    s = DriveSettings.from_scenario(smartgym.load_scenario(path))
    assert (s.protocol, s.node_id, s.gear_ratio, s.torque_sign, s.safe_state) == ("odrive", 3, 10.0, 1, "quick_stop")
    assert s.heartbeat_period == 0.1 and s.rated_torque == 1000.0 and s.counts_per_revolution == 4096
