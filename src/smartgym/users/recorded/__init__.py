"""A recorded user: a force replayed from a CSV record of (t, F) rows. The one reader of that file (for the
loader's check and for the run alike) is :mod:`smartgym.users.recorded.reader`, whose names are exported here."""

from smartgym.users.recorded.reader import MAX_FILE_BYTES, RecordingError, read_recording
from smartgym.users.registry import CRANK, UserModel

__all__ = ["MAX_FILE_BYTES", "USER_MODEL", "RecordingError", "read_recording"]

USER_MODEL = UserModel(
    "recorded",
    ("recorded",),
    schema="smartgym.users.recorded.scenario:SCHEMA",
    build="smartgym.users.recorded.scenario:build",
    check="smartgym.users.recorded.scenario:check",
    acts_on=CRANK,
    doc="A recorded torque F(t), replayed.",
)
