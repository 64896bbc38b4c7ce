"""The CiA 402 drive state machine (IEC 61800-7-201, "CANopen device profile for drives and motion control").

A CiA 402 drive is in one of eight states, which it reports in its statusword (object 6041h) and which the host
changes only by writing the controlword (6040h). The host never knows the state from what it last wrote: a drive
refuses a transition (no DC link voltage, an interlock), faults by itself and leaves operation on a quick stop of its
own. So :func:`decode` is the only source of a drive's state, and :func:`path` plans the controlwords that lead from
the state decoded to the state requested, never through operation enabled unless it was requested (enabling is an
explicit request; CORC's ``Drive::getState()``, which returns the state last commanded, is what this avoids).

**The statusword.** Bits 0-3, 5 and 6 decide the state: bit 0 ready to switch on, 1 switched on, 2 operation
enabled, 3 fault, 5 quick stop (active low: 0 = a quick stop is active), 6 switch on disabled. Bit 4 (voltage
enabled), bit 7 (warning), bits 8-15 (remote, target reached, internal limit active, operation-mode specific and
manufacturer bits) do not. CiA 402's state table, written with the don't-care bits as x (bit 6 down to bit 0):

=========================  ==============  ===============  =====
state                      bits 6 5 . 3210  mask, value      code
=========================  ==============  ===============  =====
not ready to switch on     0 x . 0000       0x4F, 0x00       0
switch on disabled         1 x . 0000       0x4F, 0x40       1
ready to switch on         0 1 . 0001       0x6F, 0x21       2
switched on                0 1 . 0011       0x6F, 0x23       3
operation enabled          0 1 . 0111       0x6F, 0x27       4
quick stop active          0 0 . 0111       0x6F, 0x07       5
fault reaction active      0 x . 1111       0x4F, 0x0F       6
fault                      0 x . 1000       0x4F, 0x08       7
=========================  ==============  ===============  =====

Any other combination of those bits is no state of the standard's (:class:`UndefinedStatus`); a host treats it as
a fault of the drive.

**The controlword.** Bit 0 switch on, 1 enable voltage, 2 quick stop (active low), 3 enable operation, 7 fault reset
(on its rising edge). The commands, bits 7 3 2 1 0: shutdown 0 x 1 1 0 (0x06), switch on 0 0 1 1 1 (0x07), enable
operation 0 1 1 1 1 (0x0F), disable operation 0 0 1 1 1 (0x07, as switch on), disable voltage 0 x x 0 x (0x00),
quick stop 0 x 0 1 x (0x02), fault reset: bit 7 rising (0x80 after a word without it).

**The transitions** (the standard's numbers): 2 switch on disabled -> ready (shutdown); 3 ready -> switched on
(switch on); 4 switched on -> enabled (enable operation); 5 enabled -> switched on (disable operation); 6 switched on
-> ready (shutdown); 7 ready -> switch on disabled (disable voltage or quick stop); 8 enabled -> ready (shutdown);
9 enabled -> switch on disabled (disable voltage); 10 switched on -> switch on disabled (disable voltage or quick
stop); 11 enabled -> quick stop active (quick stop); 12 quick stop active -> switch on disabled (disable voltage, or
by itself when the quick stop option code 605Ah says so); 13 any -> fault reaction active (a fault; by itself); 14
fault reaction active -> fault (by itself, once the reaction is done); 15 fault -> switch on disabled (fault reset);
16 quick stop active -> enabled (enable operation, only for quick stop option codes 5-8: not used here, a drive that
quick-stopped is brought up again from switch on disabled). 0 and 1 (power on -> not ready -> switch on disabled) are
the drive's own.
"""

from __future__ import annotations

from collections import deque
from enum import IntEnum

__all__ = [
    "CONTROLWORD",
    "Command",
    "State",
    "UndefinedStatus",
    "command",
    "decode",
    "next_state",
    "path",
    "statusword",
]


class State(IntEnum):
    """The eight states of CiA 402's drive state machine."""

    NOT_READY = 0  # not ready to switch on
    SWITCH_ON_DISABLED = 1
    READY = 2  # ready to switch on
    SWITCHED_ON = 3
    ENABLED = 4  # operation enabled: the only state in which the drive applies the target torque
    QUICK_STOP = 5  # quick stop active
    FAULT_REACTION = 6  # fault reaction active
    FAULT = 7


class UndefinedStatus(ValueError):
    """A statusword whose state bits match none of the standard's eight states."""


#: (mask, value) of each state's statusword, from the table in the module's docstring
STATUS_BITS: dict[State, tuple[int, int]] = {
    State.NOT_READY: (0x4F, 0x00),
    State.SWITCH_ON_DISABLED: (0x4F, 0x40),
    State.READY: (0x6F, 0x21),
    State.SWITCHED_ON: (0x6F, 0x23),
    State.ENABLED: (0x6F, 0x27),
    State.QUICK_STOP: (0x6F, 0x07),
    State.FAULT_REACTION: (0x4F, 0x0F),
    State.FAULT: (0x4F, 0x08),
}

# controlwords (6040h)
SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_OPERATION = 0x06, 0x07, 0x0F, 0x07
DISABLE_VOLTAGE, QUICK_STOP_WORD, FAULT_RESET = 0x00, 0x02, 0x80


def decode(statusword: int) -> State:
    """The state a statusword reports (the table of the module's docstring); :class:`UndefinedStatus` when its state
    bits are none of the eight."""
    if not 0 <= statusword <= 0xFFFF:
        raise UndefinedStatus(f"statusword {statusword!r} is not a 16-bit word")
    for state, (mask, value) in STATUS_BITS.items():
        if statusword & mask == value:
            return state
    raise UndefinedStatus(
        f"statusword 0x{statusword:04X}: its state bits 0x{statusword & 0x6F:02X} are no CiA 402 state"
    )


def statusword(state: State, voltage: bool = True, warning: bool = False, extra: int = 0) -> int:
    """The statusword a drive in ``state`` reports (what an emulator sends): the state's bits, bit 4 voltage enabled
    (ignored in the not-ready, switch-on-disabled and fault states, where it reports the DC link), bit 7 warning, and
    ``extra`` in bits 8-15."""
    word = STATUS_BITS[State(state)][1] | (0x10 if voltage else 0) | (0x80 if warning else 0)
    return word | (extra & 0xFF00)


class Command(IntEnum):
    """What a controlword asks of a drive (the drive's side of the controlword)."""

    NONE = 0  # fault reset held high, or nothing new
    SHUTDOWN = 1
    SWITCH_ON = 2  # also disable operation
    ENABLE_OPERATION = 3
    DISABLE_VOLTAGE = 4
    QUICK_STOP = 5
    FAULT_RESET = 6


def command(controlword: int, previous: int = 0) -> Command:
    """The command a controlword gives, as a drive decodes it (the module's docstring): the fault reset on bit 7's
    rising edge from ``previous``; while bit 7 stays high nothing else is decoded."""
    if controlword & 0x80:
        return Command.FAULT_RESET if not previous & 0x80 else Command.NONE
    if not controlword & 0x02:
        return Command.DISABLE_VOLTAGE
    if not controlword & 0x04:
        return Command.QUICK_STOP
    if not controlword & 0x01:
        return Command.SHUTDOWN
    return Command.ENABLE_OPERATION if controlword & 0x08 else Command.SWITCH_ON


_S, _C = State, Command
#: the drive's transitions on a command, by the standard's numbers (module docstring); a command not listed for a
#: state leaves it where it is
_ON_COMMAND: dict[tuple[State, Command], State] = {
    (_S.SWITCH_ON_DISABLED, _C.SHUTDOWN): _S.READY,  # 2
    (_S.READY, _C.SWITCH_ON): _S.SWITCHED_ON,  # 3
    (_S.READY, _C.ENABLE_OPERATION): _S.SWITCHED_ON,  # 3: enable in ready switches on first (bit 0 set)
    (_S.SWITCHED_ON, _C.ENABLE_OPERATION): _S.ENABLED,  # 4
    (_S.ENABLED, _C.SWITCH_ON): _S.SWITCHED_ON,  # 5
    (_S.SWITCHED_ON, _C.SHUTDOWN): _S.READY,  # 6
    (_S.READY, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 7
    (_S.READY, _C.QUICK_STOP): _S.SWITCH_ON_DISABLED,  # 7
    (_S.ENABLED, _C.SHUTDOWN): _S.READY,  # 8
    (_S.ENABLED, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 9
    (_S.SWITCHED_ON, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 10
    (_S.SWITCHED_ON, _C.QUICK_STOP): _S.SWITCH_ON_DISABLED,  # 10
    (_S.ENABLED, _C.QUICK_STOP): _S.QUICK_STOP,  # 11
    (_S.QUICK_STOP, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 12
    (_S.FAULT, _C.FAULT_RESET): _S.SWITCH_ON_DISABLED,  # 15
}


def next_state(state: State, cmd: Command) -> State:
    """The state a drive in ``state`` goes to on ``cmd`` (the transitions of the module's docstring); the states it
    leaves by itself (not ready, fault reaction) and the faults are the drive's own business."""
    return _ON_COMMAND.get((State(state), Command(cmd)), State(state))


#: the controlword of each transition the host can command: (from, to) -> 6040h
CONTROLWORD: dict[tuple[State, State], int] = {
    (_S.SWITCH_ON_DISABLED, _S.READY): SHUTDOWN,
    (_S.READY, _S.SWITCHED_ON): SWITCH_ON,
    (_S.SWITCHED_ON, _S.ENABLED): ENABLE_OPERATION,
    (_S.ENABLED, _S.SWITCHED_ON): DISABLE_OPERATION,
    (_S.SWITCHED_ON, _S.READY): SHUTDOWN,
    (_S.READY, _S.SWITCH_ON_DISABLED): DISABLE_VOLTAGE,
    (_S.ENABLED, _S.READY): SHUTDOWN,
    (_S.ENABLED, _S.SWITCH_ON_DISABLED): DISABLE_VOLTAGE,
    (_S.SWITCHED_ON, _S.SWITCH_ON_DISABLED): DISABLE_VOLTAGE,
    (_S.ENABLED, _S.QUICK_STOP): QUICK_STOP_WORD,
    (_S.QUICK_STOP, _S.SWITCH_ON_DISABLED): DISABLE_VOLTAGE,
    (_S.FAULT, _S.SWITCH_ON_DISABLED): FAULT_RESET,
}


def path(current: State, target: State) -> list[tuple[State, int]]:
    """The shortest list of (state reached, controlword) from ``current`` to ``target``, through host-commanded
    transitions only and never through operation enabled unless it is the target: enabling is an explicit request.
    [] when ``current`` is ``target``. ValueError when the target cannot be reached so: not ready and fault reaction
    (the drive leaves them by itself: wait), a fault (the drive's), and quick stop active from a drive not enabled
    (it is not moving under torque: disable voltage is its safe state)."""
    current, target = State(current), State(target)
    if current == target:
        return []
    previous: dict[State, State] = {current: current}
    queue = deque([current])
    while queue:
        s = queue.popleft()
        if s == State.ENABLED and s != current:
            continue  # never pass through operation enabled
        for (a, b), _word in CONTROLWORD.items():
            if a == s and b not in previous:
                previous[b] = s
                queue.append(b)
    if target not in previous:
        raise ValueError(f"CiA 402: no host-commanded path from {current.name} to {target.name}")
    steps = []
    s = target
    while s != current:
        steps.append((s, CONTROLWORD[(previous[s], s)]))
        s = previous[s]
    return steps[::-1]
