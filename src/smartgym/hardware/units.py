"""A drive's settings and the conversions between the machine's SI units and the drive's.

The machine's coordinate is the joint (the crank, the elbow): x in rad, xdot in rad/s, torque in N m, as every
scenario states them. The drive sees its motor, on the other side of a gearbox of ratio ``gear_ratio`` (motor
revolutions per joint revolution) and mounted either way round (``torque_sign`` = +1 when a positive motor torque
drives the joint positively, -1 when the motor is mounted the other way). The sign applies to motion and torque
alike, so that the power is the same on both sides of an ideal gearbox: ``T_m w_m = (s T / G)(s G xdot) = T xdot``
(the passivity layer books the joint's power, and a sign on the torque alone would make a dissipating damper look
like a source).

CiA 402 (object numbers of IEC 61800-7-201): position actual 6064h in encoder counts (``counts_per_revolution`` of
the motor), velocity actual 606Ch in counts/s (the profile's default velocity unit when the drive's factor group is
left at 1), target torque 6071h and torque actual 6077h in per-mille of the motor's rated torque 6076h (mN m), both
INTEGER16. So, with s the sign, G the gear ratio, N the counts per revolution and R the rated torque in mN m:

- ``x = s 2 pi counts / (N G)`` and ``xdot = s 2 pi (counts/s) / (N G)``;
- ``per-mille = round(s T / G * 1e6 / R)``, saturated to INTEGER16, and ``T = s G R per-mille / 1e6``.

ODrive: positions in turns and velocities in turns/s of the motor, torques in N m of the motor (float32): ``x = s 2
pi turns / G``, ``T_m = s T / G``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from smartgym.scenarios.schema import ScenarioError

__all__ = ["PROTOCOLS", "DriveSettings"]

PROTOCOLS = ("cia402", "odrive")
SAFE_STATES = ("quick_stop", "disable")
INT16_MIN, INT16_MAX = -32768, 32767
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class DriveSettings:
    """A drive's settings (the ``[drive]`` table of a scenario), validated on construction: a bad field raises a
    one-line :class:`~smartgym.scenarios.ScenarioError` naming ``drive.<field>`` and what would be valid."""

    protocol: str = "cia402"
    node_id: int = 1
    counts_per_revolution: int = 4096  # encoder counts per motor revolution (CiA 402: 6064h, 606Ch)
    gear_ratio: float = 1.0  # motor revolutions per joint revolution
    rated_torque: float = 1000.0  # the motor's rated torque 6076h, mN m (CiA 402)
    torque_sign: int = 1  # +1: a positive motor torque turns the joint positively; -1: the other way round
    heartbeat_period: float = 0.1  # s, the drive's heartbeat (CiA 301 1017h; ODrive heartbeat_rate_ms)
    safe_state: str = "quick_stop"  # a trip brings the drive to a quick stop, or disables it ("disable")
    force_sensor: str = "absent"  # "tpdo": the user's torque arrives in a TPDO of its own (CiA 402: TPDO3, 2000h)
    key: str = "drive"  # where the settings came from, for the errors

    def __post_init__(self):
        k = self.key
        if self.protocol not in PROTOCOLS:
            raise ScenarioError(f"{k}.protocol", f"{self.protocol!r} is no drive protocol", f"give one of {PROTOCOLS}")
        low, high = (1, 127) if self.protocol == "cia402" else (0, 63)
        what = "a CANopen node id" if self.protocol == "cia402" else "an ODrive node id (6 bits)"
        _integer(f"{k}.node_id", self.node_id, low, high, what)
        _integer(f"{k}.counts_per_revolution", self.counts_per_revolution, 1, 2**31 - 1, "encoder counts")
        _positive(f"{k}.gear_ratio", self.gear_ratio, "motor revolutions per joint revolution")
        _positive(f"{k}.rated_torque", self.rated_torque, "the motor's rated torque 6076h in mN m")
        if self.torque_sign not in (1, -1) or isinstance(self.torque_sign, bool):
            raise ScenarioError(f"{k}.torque_sign", f"{self.torque_sign!r} is not a sign", "give 1 or -1")
        _positive(f"{k}.heartbeat_period", self.heartbeat_period, "the drive's heartbeat period in s")
        if self.force_sensor not in ("absent", "tpdo"):
            raise ScenarioError(
                f"{k}.force_sensor", f"{self.force_sensor!r} is no force channel", "give absent or tpdo"
            )
        if self.force_sensor == "tpdo" and self.protocol != "cia402":
            raise ScenarioError(
                f"{k}.force_sensor",
                "the ODrive CAN simple protocol carries no force channel",
                "give absent (then only controllers that need no force measurement run)",
            )
        if self.safe_state not in SAFE_STATES:
            raise ScenarioError(
                f"{k}.safe_state", f"{self.safe_state!r} is no safe state", f"give one of {SAFE_STATES}"
            )

    @classmethod
    def from_mapping(cls, table: dict[str, Any], key: str = "drive") -> DriveSettings:
        """Settings from a TOML table; an unknown key is an error naming it (and the closest known one)."""
        if not isinstance(table, dict):
            raise ScenarioError(key, f"expected a table, got {type(table).__name__}", "give a [drive] table")
        known = [f.name for f in fields(cls) if f.name != "key"]
        for name in table:
            if name not in known:
                import difflib

                close = difflib.get_close_matches(name, known, n=1)
                hint = f"did you mean {close[0]!r}?" if close else f"the keys are {', '.join(known)}"
                raise ScenarioError(f"{key}.{name}", "unknown key", hint)
        return cls(**table, key=key)

    @classmethod
    def from_scenario(cls, scenario) -> DriveSettings:
        """The settings of a loaded scenario's ``[drive]`` table (already validated on loading); a scenario without
        one is an error naming ``drive``."""
        table = scenario.data.get("drive")
        if table is None:
            raise ScenarioError("drive", "the scenario has no [drive] table", "add one (docs/hardware.md)")
        return cls(**table)

    # -- CiA 402 -------------------------------------------------------------------------------------------------
    @property
    def rad_per_count(self) -> float:
        """Joint radians per encoder count (before the sign)."""
        return TWO_PI / (self.counts_per_revolution * self.gear_ratio)

    def position(self, counts: int) -> float:
        """6064h (counts) -> x (rad)."""
        return self.torque_sign * counts * TWO_PI / (self.counts_per_revolution * self.gear_ratio)

    def velocity(self, counts_per_s: int) -> float:
        """606Ch (counts/s) -> xdot (rad/s)."""
        return self.torque_sign * counts_per_s * TWO_PI / (self.counts_per_revolution * self.gear_ratio)

    def counts(self, x: float) -> int:
        """x (rad) -> the nearest whole count (what an encoder reports)."""
        return round(self.torque_sign * x * self.counts_per_revolution * self.gear_ratio / TWO_PI)

    def counts_per_second(self, xdot: float) -> int:
        """xdot (rad/s) -> the nearest whole count per second (606Ch is INTEGER32)."""
        return round(self.torque_sign * xdot * self.counts_per_revolution * self.gear_ratio / TWO_PI)

    def per_mille(self, torque: float) -> int:
        """A joint torque (N m) -> 6071h, per-mille of the rated torque, rounded to the nearest and saturated to
        INTEGER16; 0 for a torque that is not finite (never a command the drive would read as full scale)."""
        if not math.isfinite(torque):
            return 0
        value = round(self.torque_sign * torque / self.gear_ratio * 1e6 / self.rated_torque)
        return min(max(value, INT16_MIN), INT16_MAX)

    def torque(self, per_mille: int) -> float:
        """6077h (per-mille of the rated torque) -> the joint torque (N m)."""
        return self.torque_sign * self.gear_ratio * self.rated_torque * per_mille / 1e6

    @property
    def torque_step(self) -> float:
        """The joint torque of one per-mille (N m): the command's quantization."""
        return self.gear_ratio * self.rated_torque / 1e6

    # -- ODrive --------------------------------------------------------------------------------------------------
    def from_turns(self, turns: float) -> float:
        """Motor turns (or turns/s) -> joint rad (or rad/s)."""
        return self.torque_sign * turns * TWO_PI / self.gear_ratio

    def to_turns(self, x: float) -> float:
        """Joint rad (or rad/s) -> motor turns (or turns/s)."""
        return self.torque_sign * x * self.gear_ratio / TWO_PI

    def motor_torque(self, torque: float) -> float:
        """A joint torque (N m) -> the motor's (N m); 0 for one that is not finite."""
        return self.torque_sign * torque / self.gear_ratio if math.isfinite(torque) else 0.0

    def joint_torque(self, motor_torque: float) -> float:
        """The motor's torque (N m) -> the joint's."""
        return self.torque_sign * motor_torque * self.gear_ratio


def _integer(key: str, value, low: int, high: int, what: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ScenarioError(key, f"{value!r} is not {what} in {low}-{high}", f"give a whole number in {low}-{high}")


def _positive(key: str, value, what: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ScenarioError(key, f"{value!r} is not {what}", "give a finite number > 0")
