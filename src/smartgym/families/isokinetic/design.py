"""The isokinetic design: a set speed, a PI velocity loop that only resists, and the machine's torque limit
(:mod:`smartgym.families.isokinetic.kernels`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.controllers.base import Controller, LoopRecipe
from smartgym.families.isokinetic import kernels as k


@dataclass(frozen=True)
class IsokineticController(Controller):
    """Parameters (units): velocity V_c (rad/s), kp K_p (N m s/rad), ki K_i (N m/rad), torque_max T_max (N m:
    the most it resists with; the actuator's own limit still applies after it)."""

    velocity: float
    kp: float
    ki: float
    torque_max: float

    kind = "isokinetic"
    output_columns = k.OWN_COLUMNS
    rhs = staticmethod(k.isokinetic_rhs)
    law = staticmethod(k.isokinetic_control)
    update = staticmethod(k.isokinetic_update)
    loop_recipe = LoopRecipe(k.__name__, "isokinetic_control", "isokinetic_update")
    continuous_loop = staticmethod(k.isokinetic_continuous)
    sampled_loop = staticmethod(k.isokinetic_sampled)
    period = staticmethod(k.isokinetic_period)

    def pack(self) -> np.ndarray:
        cp = np.zeros(k.HEADER)
        cp[[k.KIND, k.VC, k.KP, k.KI, k.TMAX]] = [k.ISOKINETIC, self.velocity, self.kp, self.ki, self.torque_max]
        return cp

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        return np.zeros(k.N_STATE)

    def state_names(self) -> tuple[str, ...]:
        return ("velocity_error_integral",)
