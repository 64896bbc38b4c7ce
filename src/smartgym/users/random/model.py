"""The random user (a test of Part I eq. 7, which must hold for any user force)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smartgym.users.base import User, head
from smartgym.users.random.kernels import RANDOM


@dataclass(frozen=True)
class RandomUser(User):
    """A bounded random force: ``amplitude * sum_k w_k sin(2 pi f_k t + phi_k)``, ``sum w_k = 1``.

    Frequencies are uniform on (0, bandwidth] Hz, phases uniform, weights Dirichlet; all drawn from
    ``seed``. The force is smooth (so adaptive and fixed-step integrators agree), independent of the
    step size, and never exceeds ``amplitude`` (N m) in magnitude.
    """

    amplitude: float
    bandwidth: float
    seed: int = 0
    components: int = 16

    def pack(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        n = self.components
        freqs = rng.uniform(0.0, self.bandwidth, n) + self.bandwidth * 1e-3
        phases = rng.uniform(0.0, 2 * math.pi, n)
        weights = rng.dirichlet(np.ones(n))
        return np.concatenate([head(RANDOM, None), [self.amplitude, n], freqs, phases, weights])

    def frequencies(self) -> np.ndarray:
        """Its components' frequencies (Hz)."""
        return self.pack()[7 : 7 + self.components]
