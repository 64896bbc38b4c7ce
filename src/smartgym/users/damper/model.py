"""The damper user: a passive load (a test of Part I eq. 7, which must hold for any user force)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.users.base import User, head
from smartgym.users.damper.kernels import DAMPER


@dataclass(frozen=True)
class DamperUser(User):
    """A braking user, ``F = -c xd`` (c >= 0, N m s/rad): only ever takes energy out of the machine."""

    c: float

    def pack(self) -> np.ndarray:
        return np.array(head(DAMPER, None) + [self.c])
