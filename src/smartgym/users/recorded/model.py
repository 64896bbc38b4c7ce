"""The recorded user: a force replayed from a record (a test of Part I eq. 7 with a real person's torque)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartgym.users.base import User, head
from smartgym.users.recorded.kernels import AFTER_HOLD, AFTER_REPEAT, RECORDED

#: what a recorded force does after its last row (the loader's default, "refuse", is a refusal of a recording
#: shorter than the run, so that the engine never extends one silently)
AFTER_END = ("hold", "zero", "repeat")


@dataclass(frozen=True)
class RecordedUser(User):
    """A force replayed from a record of (t, F): linear in between, the first value before the first row, and
    after the last row, by ``after_end``: ``"hold"`` the last value; ``"zero"`` a linear ramp to 0 over one more
    interval of the last two rows', then 0; ``"repeat"`` a linear ramp back to the first value over that interval,
    then the record again, with period t_last - t_first + (t_last - t_prev). The ramps keep the force continuous,
    with its kinks at the rows' times (and their repeats), where the integrator's steps can start
    (smartgym.build checks that they do)."""

    t: tuple[float, ...]
    F: tuple[float, ...]
    source: str = ""
    after_end: str = "hold"

    def __post_init__(self):
        if self.after_end not in AFTER_END:
            raise ValueError(f"after_end must be one of {AFTER_END}, not {self.after_end!r}")

    @classmethod
    def from_csv(cls, path: str | Path, after_end: str = "hold") -> RecordedUser:
        """The recording of a CSV file, read by the loader's own reader (:mod:`smartgym.users.recorded`)."""
        from smartgym.users.recorded.reader import read_recording

        t, F = read_recording(path)
        return cls(t, F, str(path), after_end)

    def knots(self) -> tuple[list[float], list[float]]:
        """The rows the force interpolates, with the ramp of ``after_end``."""
        t, F = list(self.t), list(self.F)
        if self.after_end != "hold":
            t.append(t[-1] + (t[-1] - t[-2]))
            F.append(0.0 if self.after_end == "zero" else F[0])
        return t, F

    def pack(self) -> np.ndarray:
        t, F = self.knots()
        mode = AFTER_REPEAT if self.after_end == "repeat" else AFTER_HOLD
        return np.concatenate([head(RECORDED, None), [len(t), mode], t, F])

    def memory_items(self) -> list[tuple[float, str, str, str]]:
        """The recording, 2 values per row."""
        return [(2.0 * len(self.t) * 8.0, "user.file", f"the recording ({len(self.t)} rows)",
                 "give a shorter recording")]  # fmt: skip
