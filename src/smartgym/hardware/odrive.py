"""The ODrive CAN "simple" protocol (CANSimple), as a codec of frames: no bus, no threads.

Every frame is a standard 11-bit one whose arbitration id is ``node_id << 5 | cmd_id`` (node ids 0-63 in the upper 6
bits, command ids 0-31 in the lower 5), its payload little endian (ODrive's documentation, "CAN Protocol",
docs.odriverobotics.com/v/latest/can-protocol.html, and its CANSimple DBC for firmware 0.6). The commands
a torque-controlled axis needs, with their payloads:

======  ======================  ==========================================================================
cmd id  name                    payload (byte offset: type)
======  ======================  ==========================================================================
0x001   Heartbeat (drive)       0: Axis_Error uint32, 4: Axis_State uint8, 5: Procedure_Result uint8,
                                6: Trajectory_Done_Flag uint8
0x002   Estop (host)            none: the axis disarms with ESTOP_REQUESTED
0x007   Set_Axis_State (host)   0: Axis_Requested_State uint32 (1 idle, 8 closed loop control)
0x009   Get_Encoder_Estimates   0: Pos_Estimate float32 (turns), 4: Vel_Estimate float32 (turns/s)
0x00B   Set_Controller_Mode     0: Control_Mode uint32 (1 torque), 4: Input_Mode uint32 (1 passthrough)
0x00D   Set_Input_Vel           0: Vel float32 (turns/s), 4: Torque_FF float32 (N m)
0x00E   Set_Input_Torque        0: Input_Torque float32 (N m, at the motor)
0x018   Clear_Errors            0: Identify uint8 (optional)
======  ======================  ==========================================================================

The drive sends the heartbeat every ``heartbeat_rate_ms`` (100 ms by default) and the encoder estimates every
``encoder_msg_rate_ms`` (10 ms by default); the host may ask for either with a remote frame of the same id.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "AxisState",
    "Cmd",
    "ControlMode",
    "Frame",
    "Heartbeat",
    "InputMode",
    "arbitration_id",
    "decode",
    "split_id",
]


class Cmd(IntEnum):
    """The command ids (the low 5 bits of the arbitration id)."""

    HEARTBEAT = 0x001
    ESTOP = 0x002
    SET_AXIS_STATE = 0x007
    GET_ENCODER_ESTIMATES = 0x009
    SET_CONTROLLER_MODE = 0x00B
    SET_INPUT_VEL = 0x00D
    SET_INPUT_TORQUE = 0x00E
    CLEAR_ERRORS = 0x018


class AxisState(IntEnum):
    """The axis states (Set_Axis_State, the heartbeat)."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8


class ControlMode(IntEnum):
    """Set_Controller_Mode's control modes."""

    VOLTAGE = 0
    TORQUE = 1
    VELOCITY = 2
    POSITION = 3


class InputMode(IntEnum):
    """Set_Controller_Mode's input modes."""

    INACTIVE = 0
    PASSTHROUGH = 1


#: axis errors the emulator raises (firmware 0.6's ODriveError bits, as its CANSimple DBC lists them)
ERROR_WATCHDOG_TIMER_EXPIRED = 0x01000000
ERROR_ESTOP_REQUESTED = 0x02000000

MAX_NODE_ID = 0x3F  # "from 0 to 63 (0x3F) inclusive" (ODrive's CAN Protocol page)


@dataclass(frozen=True)
class Frame:
    """A CAN frame as this codec builds one: its arbitration id and payload (8 data bytes or fewer)."""

    arbitration_id: int
    data: bytes = b""
    remote: bool = False


@dataclass(frozen=True)
class Heartbeat:
    """The fields of a heartbeat frame."""

    axis_error: int
    axis_state: int
    procedure_result: int = 0
    trajectory_done: int = 0


def arbitration_id(node_id: int, cmd: int) -> int:
    """``node_id << 5 | cmd_id``; ValueError for a node id outside 0-63 or a command id outside 0-31."""
    if not 0 <= int(node_id) <= MAX_NODE_ID:
        raise ValueError(f"ODrive node id {node_id!r} is outside 0-{MAX_NODE_ID} (6 bits of the 11-bit id)")
    if not 0 <= int(cmd) <= 0x1F:
        raise ValueError(f"ODrive command id {cmd!r} is outside 0-31 (5 bits of the 11-bit id)")
    return int(node_id) << 5 | int(cmd)


def split_id(arbitration_id: int) -> tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit arbitration id."""
    return arbitration_id >> 5 & MAX_NODE_ID, arbitration_id & 0x1F


# -- host -> drive ---------------------------------------------------------------------------------------------
def estop(node_id: int) -> Frame:
    """Estop: the axis disarms at once (ESTOP_REQUESTED) until Clear_Errors."""
    return Frame(arbitration_id(node_id, Cmd.ESTOP))


def set_axis_state(node_id: int, state: int) -> Frame:
    """Set_Axis_State: the requested axis state (1 idle, 8 closed loop control), uint32."""
    return Frame(arbitration_id(node_id, Cmd.SET_AXIS_STATE), struct.pack("<I", int(state)))


def set_controller_mode(node_id: int, control: int = ControlMode.TORQUE, inp: int = InputMode.PASSTHROUGH) -> Frame:
    """Set_Controller_Mode: control mode and input mode, uint32 each (torque control with passthrough input)."""
    return Frame(arbitration_id(node_id, Cmd.SET_CONTROLLER_MODE), struct.pack("<II", int(control), int(inp)))


def set_input_torque(node_id: int, torque: float) -> Frame:
    """Set_Input_Torque: the motor's torque (N m), float32."""
    return Frame(arbitration_id(node_id, Cmd.SET_INPUT_TORQUE), struct.pack("<f", torque))


def set_input_vel(node_id: int, velocity: float, torque_ff: float = 0.0) -> Frame:
    """Set_Input_Vel: velocity (turns/s) and torque feed-forward (N m), float32 each."""
    return Frame(arbitration_id(node_id, Cmd.SET_INPUT_VEL), struct.pack("<ff", velocity, torque_ff))


def clear_errors(node_id: int) -> Frame:
    """Clear_Errors: the axis's errors cleared (the identify byte 0)."""
    return Frame(arbitration_id(node_id, Cmd.CLEAR_ERRORS), b"\x00")


def request(node_id: int, cmd: int) -> Frame:
    """A remote frame asking the drive for ``cmd`` (the heartbeat, the encoder estimates)."""
    return Frame(arbitration_id(node_id, cmd), b"", remote=True)


# -- drive -> host ---------------------------------------------------------------------------------------------
def heartbeat(node_id: int, hb: Heartbeat) -> Frame:
    """The drive's heartbeat: axis error uint32, axis state, procedure result and trajectory-done flag uint8."""
    data = struct.pack("<IBBBx", hb.axis_error, hb.axis_state, hb.procedure_result, hb.trajectory_done)
    return Frame(arbitration_id(node_id, Cmd.HEARTBEAT), data)


def encoder_estimates(node_id: int, position: float, velocity: float) -> Frame:
    """Get_Encoder_Estimates: position (turns) and velocity (turns/s) of the motor, float32 each."""
    return Frame(arbitration_id(node_id, Cmd.GET_ENCODER_ESTIMATES), struct.pack("<ff", position, velocity))


def decode(arbitration_id: int, data: bytes):
    """(node_id, cmd, value) of a data frame: value is a :class:`Heartbeat`, (pos, vel), a float, (control, input),
    an int (requested state) or None (Estop, Clear_Errors). ValueError for a payload too short for its command; a
    command this codec does not know gives ``(node, cmd_id, bytes)``."""
    node, cmd = split_id(arbitration_id)
    data = bytes(data)
    try:
        if cmd == Cmd.HEARTBEAT:
            error, state, result, done = struct.unpack_from("<IBBB", data)
            return node, Cmd.HEARTBEAT, Heartbeat(error, state, result, done)
        if cmd == Cmd.GET_ENCODER_ESTIMATES:
            return node, Cmd.GET_ENCODER_ESTIMATES, struct.unpack_from("<ff", data)
        if cmd == Cmd.SET_INPUT_TORQUE:
            return node, Cmd.SET_INPUT_TORQUE, struct.unpack_from("<f", data)[0]
        if cmd == Cmd.SET_INPUT_VEL:
            return node, Cmd.SET_INPUT_VEL, struct.unpack_from("<ff", data)
        if cmd == Cmd.SET_AXIS_STATE:
            return node, Cmd.SET_AXIS_STATE, struct.unpack_from("<I", data)[0]
        if cmd == Cmd.SET_CONTROLLER_MODE:
            return node, Cmd.SET_CONTROLLER_MODE, struct.unpack_from("<II", data)
    except struct.error as e:
        raise ValueError(
            f"ODrive frame 0x{arbitration_id:03X} ({Cmd(cmd).name}): payload {data.hex()} too short"
        ) from e
    if cmd in (Cmd.ESTOP, Cmd.CLEAR_ERRORS):
        return node, Cmd(cmd), None
    return node, cmd, data
