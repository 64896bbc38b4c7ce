"""The isotonic design: a constant resisting torque with a small linear zone at rest
(:mod:`smartgym.families.isotonic.kernels`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.controllers.base import Controller, LoopRecipe
from smartgym.families.isotonic import kernels as k


@dataclass(frozen=True)
class IsotonicController(Controller):
    """Parameters (units): torque T_0 (N m, the resisting torque), v_eps (rad/s, the linear zone's half-width)."""

    torque: float
    v_eps: float

    kind = "isotonic"
    output_columns = k.OWN_COLUMNS
    rhs = staticmethod(k.isotonic_rhs)
    law = staticmethod(k.isotonic_control)
    update = staticmethod(k.isotonic_update)
    loop_recipe = LoopRecipe(k.__name__, "isotonic_control", "isotonic_update")
    continuous_loop = staticmethod(k.isotonic_continuous)
    sampled_loop = staticmethod(k.isotonic_sampled)
    period = staticmethod(k.isotonic_period)

    def pack(self) -> np.ndarray:
        cp = np.zeros(k.HEADER)
        cp[[k.KIND, k.T0, k.VEPS]] = [k.ISOTONIC, self.torque, self.v_eps]
        return cp

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        return np.zeros(k.N_STATE)
