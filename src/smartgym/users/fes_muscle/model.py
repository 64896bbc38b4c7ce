"""The stimulated muscle (Allen, Stubbs & Dixon eqs. 4-5, Property 2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.users.base import User, pack_with_effort
from smartgym.users.effort import Effort, effort_factor
from smartgym.users.fes_muscle.kernels import FES_MUSCLE, muscle_torque


@dataclass(frozen=True)
class FesMuscle(User):
    """A muscle driven by functional electrical stimulation (Allen, Stubbs & Dixon eqs. 4-5): torque
    ``tau_m = b_m u_m`` for a delivered pulse width u_m (us), with the effectiveness ``b_m`` (N m/us, unknown to
    the controller) times the effort factor of ``fatigue`` (an :class:`Effort`, e.g. a decay: the muscle
    tires). The stimulator delivers ``clip(command, 0, pulse_width_max)``: a negative command gives no
    stimulation, a larger one the largest pulse (``smartgym.users.kernels.applied_pulse_width``).

    Its torque depends on the stimulation, not on the motion, so :meth:`force` is not defined: use
    :meth:`torque`."""

    effectiveness: float
    pulse_width_max: float
    fatigue: Effort | None = None

    def pack(self) -> np.ndarray:
        return pack_with_effort(FES_MUSCLE, self.fatigue, np.array([self.effectiveness, self.pulse_width_max]))

    def force(self, t: float, x: float, xd: float) -> float:
        raise TypeError("a stimulated muscle's torque depends on the stimulation: use FesMuscle.torque(t, command)")

    def torque(self, t: float, command: float) -> float:
        """Torque (N m) at time t (s) for a commanded pulse width (us)."""
        return float(muscle_torque(self.pack(), t, command))

    def effectiveness_at(self, t: float) -> float:
        """b_m times the fatigue factor at time t (N m/us)."""
        return float(self.effectiveness * effort_factor(self.pack(), t))

    def least_effectiveness(self, duration: float, samples: int = 2001) -> float:
        """The least b_m over a session of ``duration`` s (N m/us): the c_b of Allen et al. Property 2 and eq.
        43. Sampled on a grid that includes both ends, which is exact for a step or a decay (monotone)."""
        up = self.pack()
        return float(self.effectiveness * min(effort_factor(up, t) for t in np.linspace(0.0, duration, samples)))
