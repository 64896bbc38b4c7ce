"""The object dictionary of a CiA 402 drive in cyclic synchronous torque mode: the objects the host and the emulator
both use, built in code (no EDS file to ship and keep in step).

Communication objects (CiA 301): 1000h device type, 1006h communication cycle period (the SYNC interval, us, which
the host writes and the emulator takes as its plant's period), 1016h consumer heartbeat time, 1017h producer
heartbeat time, 1400h/1600h RPDO1 communication and mapping, 1800h-1802h/1A00h-1A02h TPDO1-3. Drive objects
(CiA 402): 603Fh error code, 6040h controlword, 6041h statusword, 605Ah quick stop option code, 6060h/6061h modes
of operation (display), 6064h position actual value, 606Ch velocity actual value, 6071h target torque, 6072h max
torque, 6076h motor rated torque, 6077h torque actual value; 2000h the user's torque (manufacturer-specific).

The PDOs (:data:`RPDO`, :data:`TPDO`): a CAN frame carries 8 bytes, so the host's command (controlword 2 + target
torque 2) fits one RPDO and the drive's report (statusword 2 + position 4 + velocity 4 + torque 2 = 12 bytes) takes
two TPDOs: TPDO1 statusword, position, torque; TPDO2 velocity. The user's torque, when the machine has a force or
torque sensor on the drive's node, is TPDO3 of its own: 2000h, INTEGER32 in mN m at the joint. All synchronous
(transmission type 1): the drive samples and sends on every SYNC, and applies the RPDO received since the last one
at the next.
"""

from __future__ import annotations

import canopen
from canopen.objectdictionary import (
    INTEGER8,
    INTEGER16,
    INTEGER32,
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
    ODArray,
    ODRecord,
    ODVariable,
)

CONTROLWORD, STATUSWORD, ERROR_CODE, QUICK_STOP_OPTION = 0x6040, 0x6041, 0x603F, 0x605A
MODES, MODES_DISPLAY = 0x6060, 0x6061
POSITION, VELOCITY, TARGET_TORQUE, MAX_TORQUE, RATED_TORQUE, TORQUE = 0x6064, 0x606C, 0x6071, 0x6072, 0x6076, 0x6077
PRODUCER_HEARTBEAT, CONSUMER_HEARTBEAT, DEVICE_TYPE = 0x1017, 0x1016, 0x1000
CYCLE_PERIOD = 0x1006  # CiA 301 communication cycle period: the SYNC interval, us
CST = 10  # 6060h: cyclic synchronous torque
#: the user's torque from the machine's force or torque sensor, at the joint, mN m (manufacturer-specific area)
FORCE_SENSOR = 0x2000

#: PDO number -> the objects it maps, in order
RPDO = {1: (CONTROLWORD, TARGET_TORQUE)}
TPDO = {1: (STATUSWORD, POSITION, TORQUE), 2: (VELOCITY,)}
FORCE_TPDO = {3: (FORCE_SENSOR,)}  # mapped only when the [drive] table says the sensor is there

#: the PDOs' default COB-IDs (CiA 301's predefined connection set), relative to the node id
RPDO_COB = {1: 0x200}
TPDO_COB = {1: 0x180, 2: 0x280, 3: 0x380}


def _var(name, index, subindex, data_type, access="rw", default=0, mappable=False):
    v = ODVariable(name, index, subindex)
    v.data_type, v.access_type, v.default, v.pdo_mappable = data_type, access, default, mappable
    return v


def _pdo_records(od, com_index, map_index, name, cob):
    com = ODRecord(f"{name} communication parameter", com_index)
    com.add_member(_var("Highest sub-index supported", com_index, 0, UNSIGNED8, "const", 2))
    com.add_member(_var("COB-ID", com_index, 1, UNSIGNED32, "rw", cob))
    com.add_member(_var("Transmission type", com_index, 2, UNSIGNED8, "rw", 1))
    od.add_object(com)
    mapping = ODRecord(f"{name} mapping parameter", map_index)  # a record: canopen writes a record's entries
    mapping.add_member(_var("Number of mapped objects", map_index, 0, UNSIGNED8, "rw", 0))
    for sub in range(1, 9):
        mapping.add_member(_var(f"Mapped object {sub}", map_index, sub, UNSIGNED32, "rw", 0))
    od.add_object(mapping)


def cia402_dictionary(node_id: int, rated_torque_mnm: int = 1000) -> canopen.ObjectDictionary:
    """The object dictionary of node ``node_id`` (the host's RemoteNode and the emulator's LocalNode use the same)."""
    od = canopen.ObjectDictionary()
    od.node_id = node_id
    od.add_object(_var("Device type", DEVICE_TYPE, 0, UNSIGNED32, "ro", 0x00020192))  # profile 402, servo drive
    consumer = ODArray("Consumer heartbeat time", CONSUMER_HEARTBEAT)
    consumer.add_member(_var("Number of entries", CONSUMER_HEARTBEAT, 0, UNSIGNED8, "ro", 1))
    consumer.add_member(_var("Consumer heartbeat time 1", CONSUMER_HEARTBEAT, 1, UNSIGNED32, "rw", 0))
    od.add_object(consumer)
    od.add_object(_var("Producer heartbeat time", PRODUCER_HEARTBEAT, 0, UNSIGNED16, "rw", 0))
    od.add_object(_var("Communication cycle period", CYCLE_PERIOD, 0, UNSIGNED32, "rw", 0))
    for n, cob in RPDO_COB.items():
        _pdo_records(od, 0x1400 + n - 1, 0x1600 + n - 1, f"RPDO{n}", cob + node_id)
    for n, cob in TPDO_COB.items():
        _pdo_records(od, 0x1800 + n - 1, 0x1A00 + n - 1, f"TPDO{n}", cob + node_id)
    for name, index, dtype, access, default in (
        ("Error code", ERROR_CODE, UNSIGNED16, "ro", 0),
        ("Controlword", CONTROLWORD, UNSIGNED16, "rw", 0),
        ("Statusword", STATUSWORD, UNSIGNED16, "ro", 0),
        ("Quick stop option code", QUICK_STOP_OPTION, INTEGER16, "rw", 2),
        ("Modes of operation", MODES, INTEGER8, "rw", 0),
        ("Modes of operation display", MODES_DISPLAY, INTEGER8, "ro", 0),
        ("Position actual value", POSITION, INTEGER32, "ro", 0),
        ("Velocity actual value", VELOCITY, INTEGER32, "ro", 0),
        ("Target torque", TARGET_TORQUE, INTEGER16, "rw", 0),
        ("Max torque", MAX_TORQUE, UNSIGNED16, "rw", 3000),
        ("Motor rated torque", RATED_TORQUE, UNSIGNED32, "rw", rated_torque_mnm),
        ("Torque actual value", TORQUE, INTEGER16, "ro", 0),
        ("User torque sensor", FORCE_SENSOR, INTEGER32, "ro", 0),
    ):
        od.add_object(_var(name, index, 0, dtype, access, default, mappable=index >= 0x6040 or index == FORCE_SENSOR))
    return od
