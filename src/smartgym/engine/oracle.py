"""A tight-tolerance adaptive integration of the same continuous closed loop, for tests.

scipy's DOP853 with ``rtol = atol = 1e-11`` integrates the controller family's ``rhs``, the very right-hand side
the fixed-step engine uses, so a comparison measures the fixed-step integrator and nothing else.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from smartgym.engine.simulator import ClosedLoop, initial_state


def oracle(loop: ClosedLoop, t_eval: np.ndarray, x0: float, xdot0: float, rtol: float = 1e-11) -> np.ndarray:
    """State ``y = [x, xd, W_user, W_motor, E_diss, z...]`` at the times ``t_eval`` (rows)."""
    mp, up, cp = loop.machine.pack(), loop.user.pack(), loop.controller.pack()
    y0 = initial_state(loop, x0, xdot0)
    out = np.zeros(4 + len(loop.controller.output_columns) + loop.controller.scratch_size)
    q = loop.controller.initial_discrete_state()
    rhs = (loop.controller if loop.loops is None else loop.loops).rhs

    def f(t, y):
        dy = np.empty_like(y)
        rhs(t, y, dy, mp, up, cp, q, out, False)
        return dy

    sol = solve_ivp(f, (t_eval[0], t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=rtol)
    if not sol.success:
        raise RuntimeError(f"the oracle failed: {sol.message}")
    return sol.y.T
