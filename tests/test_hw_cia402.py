"""The CiA 402 state machine: statusword decoding, controlword commands, the host's path between states.

The reference is CiA 402's own tables (IEC 61800-7-201, the "device control" section), copied here as the standard
prints them, bit strings with x for a bit that does not matter, and matched character by character: an independent
reading of the same table the module encodes as masks.
"""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from smartgym.hardware import cia402
from smartgym.hardware.cia402 import Command, State

#: CiA 402's statusword table: bits 6, 5, 4, 3, 2, 1, 0 (bit 4, voltage enabled, is x in every row)
STANDARD_STATUS = {
    State.NOT_READY: "0xx0000",
    State.SWITCH_ON_DISABLED: "1xx0000",
    State.READY: "01x0001",
    State.SWITCHED_ON: "01x0011",
    State.ENABLED: "01x0111",
    State.QUICK_STOP: "00x0111",
    State.FAULT_REACTION: "0xx1111",
    State.FAULT: "0xx1000",
}

#: CiA 402's controlword command table: bits 7, 3, 2, 1, 0 (fault reset is bit 7's rising edge)
STANDARD_COMMANDS = {
    Command.SHUTDOWN: "0x110",
    Command.SWITCH_ON: "00111",
    Command.ENABLE_OPERATION: "01111",
    Command.DISABLE_VOLTAGE: "0xx0x",
    Command.QUICK_STOP: "0x01x",
}


def _matches(pattern: str, bits: str) -> bool:
    return all(p in ("x", b) for p, b in zip(pattern, bits, strict=True))


def _standard_state(word: int) -> State | None:
    bits = "".join(str(word >> b & 1) for b in (6, 5, 4, 3, 2, 1, 0))
    found = [s for s, pattern in STANDARD_STATUS.items() if _matches(pattern, bits)]
    assert len(found) <= 1, f"the standard's rows overlap at {bits}"
    return found[0] if found else None


@pytest.mark.parametrize("low", range(128))
def test_every_pattern_of_the_state_bits_decodes_as_the_standard_table_says(low):
    """All 128 combinations of bits 0-6: the standard's row that matches, or no state at all."""
    expected = _standard_state(low)
    if expected is None:
        with pytest.raises(cia402.UndefinedStatus, match=f"0x{low:04X}"):
            cia402.decode(low)
    else:
        assert cia402.decode(low) is expected


def test_the_eight_states_are_all_reachable_by_some_statusword():
    assert {_standard_state(w) for w in range(128)} - {None} == set(State)


@given(
    state=st.sampled_from(list(State)),
    voltage=st.booleans(),
    warning=st.booleans(),
    high=st.integers(0, 0xFF),
)
def test_voltage_warning_and_manufacturer_bits_do_not_change_the_state(state, voltage, warning, high):
    """Bit 4 (voltage enabled), bit 7 (warning) and bits 8-15 (remote, target reached, internal limit, mode and
    manufacturer bits) are x in every row of the standard's table."""
    for pattern_fill in itertools.product("01", repeat=STANDARD_STATUS[state].count("x")):
        fill = iter(pattern_fill)
        bits = "".join(next(fill) if c == "x" else c for c in STANDARD_STATUS[state])
        word = int(bits, 2) & ~0x10  # bits 6..0 as printed; bit 4 from `voltage`
        word |= (0x10 if voltage else 0) | (0x80 if warning else 0) | high << 8
        assert cia402.decode(word) is state


def test_a_word_wider_than_16_bits_is_no_statusword():
    with pytest.raises(cia402.UndefinedStatus, match="16-bit"):
        cia402.decode(0x10027)


@pytest.mark.parametrize("state", list(State))
def test_the_emulators_statusword_reports_its_state_whatever_the_other_bits(state):
    for voltage, warning, extra in itertools.product((False, True), (False, True), (0, 0x1200, 0xFF00)):
        assert cia402.decode(cia402.statusword(state, voltage, warning, extra)) is state


@pytest.mark.parametrize("low", range(256))
def test_controlword_commands_follow_the_standards_table(low):
    """Each controlword (bits 0-7, from a previous word with bit 7 low) gives the command of the standard's row
    that matches bits 7, 3, 2, 1, 0; disable voltage wins over quick stop (its row is bit 1 = 0, whatever bit 2), a
    rising bit 7 is the fault reset."""
    bits = "".join(str(low >> b & 1) for b in (7, 3, 2, 1, 0))
    got = cia402.command(low, previous=0)
    if low & 0x80:
        assert got is Command.FAULT_RESET
        assert cia402.command(low, previous=0x80) is Command.NONE  # held high: no new edge
        return
    rows = [c for c, pattern in STANDARD_COMMANDS.items() if _matches(pattern, bits)]
    if Command.DISABLE_VOLTAGE in rows:
        rows = [Command.DISABLE_VOLTAGE]
    assert rows == [got]


def test_the_documented_controlwords():
    """drives.md: 0x06 shutdown, 0x07 switch on, 0x0F enable operation, 0x02 quick stop, 0x00 disable voltage, 0x80
    fault reset."""
    assert cia402.command(0x06) is Command.SHUTDOWN
    assert cia402.command(0x07) is Command.SWITCH_ON
    assert cia402.command(0x0F) is Command.ENABLE_OPERATION
    assert cia402.command(0x02) is Command.QUICK_STOP
    assert cia402.command(0x00) is Command.DISABLE_VOLTAGE
    assert cia402.command(0x80, previous=0x00) is Command.FAULT_RESET


def _drive(start: State, steps):
    """Plays a path's controlwords into the drive's transitions (cia402.next_state on the decoded command)."""
    state, previous, visited = start, 0x00, []
    for expected, word in steps:
        state = cia402.next_state(state, cia402.command(word, previous))
        previous = word
        assert state is expected
        visited.append(state)
    return state, visited


COMMANDABLE = [s for s in State if s not in (State.NOT_READY, State.FAULT_REACTION)]


@pytest.mark.parametrize(("start", "target"), itertools.product(COMMANDABLE, list(State)))
def test_a_path_reaches_its_target_and_enables_only_when_asked(start, target):
    try:
        steps = cia402.path(start, target)
    except ValueError as e:
        # unreachable by the host: the drive's own states, and quick stop from a drive not enabled
        assert target in (State.NOT_READY, State.FAULT_REACTION, State.FAULT) or (
            target is State.QUICK_STOP and start is not State.ENABLED
        ), e
        return
    end, visited = _drive(start, steps)
    assert end is target
    assert State.ENABLED not in visited[:-1]
    if target is not State.ENABLED:
        assert State.ENABLED not in visited


def test_from_a_fault_to_operation_takes_the_reset_and_the_three_steps_up():
    assert cia402.path(State.FAULT, State.ENABLED) == [
        (State.SWITCH_ON_DISABLED, 0x80),
        (State.READY, 0x06),
        (State.SWITCHED_ON, 0x07),
        (State.ENABLED, 0x0F),
    ]
    assert cia402.path(State.ENABLED, State.QUICK_STOP) == [(State.QUICK_STOP, 0x02)]


def test_transitions_the_drive_makes_by_itself_are_not_commands():
    """Fault reaction active and not ready to switch on are left by the drive alone (transitions 1 and 14); no
    controlword moves them."""
    for word in range(256):
        for state in (State.NOT_READY, State.FAULT_REACTION):
            assert cia402.next_state(state, cia402.command(word)) is state
