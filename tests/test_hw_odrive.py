"""The ODrive CAN simple codec against the protocol's documented examples.

Sources: ODrive's "CAN Protocol" page (docs.odriverobotics.com/v/latest/can-protocol.html: ``can_id = axis_id << 5 |
cmd_id``, "an Axis ID of 0x01 with a command of 0x0C would result in a message ID 0x2C", node ids 0 to 63); the
CANSimple DBC of firmware 0.6 (heartbeat: Axis_Error bits 0-31, Axis_State bits 32-39, Procedure_Result 40-47,
Trajectory_Done_Flag 48-55); and the documented example of the odrive-can-protocol crate (docs.rs,
``examples/encode_decode.rs``): node 1, Set_Input_Vel(-2.5 turns/s, 0.25 N m) is id 0x02D with bytes
``00 00 20 c0 00 00 80 3e``, and the heartbeat id 0x021 with bytes ``01 00 00 80 08 00 01 00`` carries axis error
0x80000001 and, in the 0.6 layout, axis state 8 (closed loop) and the trajectory-done flag 1. IEEE 754 single
precision: 1.0 is 0x3F800000, -2.5 is 0xC0200000, 0.25 is 0x3E800000 (little endian: low byte first).
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from smartgym.hardware import odrive
from smartgym.hardware.odrive import AxisState, Cmd


def test_the_documented_arbitration_id():
    assert odrive.arbitration_id(0x01, 0x0C) == 0x2C
    assert odrive.split_id(0x2C) == (0x01, 0x0C)


def test_node_ids_are_six_bits():
    assert odrive.arbitration_id(63, Cmd.HEARTBEAT) == 0x7E1  # the largest 11-bit id a node can use
    with pytest.raises(ValueError, match="0-63"):
        odrive.arbitration_id(64, Cmd.HEARTBEAT)
    with pytest.raises(ValueError, match="0-31"):
        odrive.arbitration_id(1, 0x20)


def test_set_input_vel_matches_the_documented_frame():
    f = odrive.set_input_vel(1, -2.5, 0.25)
    assert f.arbitration_id == 0x02D
    assert f.data == bytes([0x00, 0x00, 0x20, 0xC0, 0x00, 0x00, 0x80, 0x3E])


def test_heartbeat_matches_the_documented_frame():
    node, cmd, hb = odrive.decode(0x021, bytes([0x01, 0x00, 0x00, 0x80, 0x08, 0x00, 0x01, 0x00]))
    assert (node, cmd) == (1, Cmd.HEARTBEAT)
    assert hb.axis_error == 0x80000001
    assert hb.axis_state == AxisState.CLOSED_LOOP_CONTROL
    assert (hb.procedure_result, hb.trajectory_done) == (0, 1)
    assert odrive.heartbeat(1, hb).data == bytes([0x01, 0x00, 0x00, 0x80, 0x08, 0x00, 0x01, 0x00])


def test_set_input_torque_is_one_little_endian_float32():
    f = odrive.set_input_torque(3, 1.0)
    assert f.arbitration_id == 3 << 5 | 0x0E == 0x06E
    assert f.data == bytes([0x00, 0x00, 0x80, 0x3F])


def test_set_axis_state_and_controller_mode_are_uint32s():
    assert odrive.set_axis_state(0, AxisState.CLOSED_LOOP_CONTROL) == odrive.Frame(0x007, bytes([8, 0, 0, 0]))
    assert odrive.set_axis_state(0, AxisState.IDLE).data == bytes([1, 0, 0, 0])
    f = odrive.set_controller_mode(2, odrive.ControlMode.TORQUE, odrive.InputMode.PASSTHROUGH)
    assert f == odrive.Frame(0x04B, bytes([1, 0, 0, 0, 1, 0, 0, 0]))


def test_estop_has_no_payload():
    assert odrive.estop(5) == odrive.Frame(5 << 5 | 0x002, b"")
    assert odrive.decode(5 << 5 | 0x002, b"") == (5, Cmd.ESTOP, None)


def test_a_short_payload_names_its_command():
    with pytest.raises(ValueError, match="GET_ENCODER_ESTIMATES"):
        odrive.decode(odrive.arbitration_id(1, Cmd.GET_ENCODER_ESTIMATES), b"\x00\x00\x00")


finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@given(node=st.integers(0, 63), pos=finite32, vel=finite32)
def test_encoder_estimates_round_trip(node, pos, vel):
    f = odrive.encoder_estimates(node, pos, vel)
    assert odrive.decode(f.arbitration_id, f.data) == (node, Cmd.GET_ENCODER_ESTIMATES, (pos, vel))


@given(node=st.integers(0, 63), torque=finite32)
def test_torque_round_trips(node, torque):
    f = odrive.set_input_torque(node, torque)
    assert odrive.decode(f.arbitration_id, f.data) == (node, Cmd.SET_INPUT_TORQUE, torque)


@given(torque=st.floats(-1e3, 1e3))
def test_a_double_is_rounded_to_the_nearest_float32(torque):
    (back,) = struct.unpack("<f", odrive.set_input_torque(1, torque).data)
    assert math.isclose(back, torque, rel_tol=2.0**-24, abs_tol=1e-38)
