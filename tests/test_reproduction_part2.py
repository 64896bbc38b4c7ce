"""The pieces of the Part II reproduction that its full run (tests/test_outputs.py) does not isolate."""

from __future__ import annotations

import math

import numpy as np

from smartgym.build import build
from smartgym.engine.plant import N_PLANT
from smartgym.families.self_optimizing import kernels as k
from smartgym.families.self_optimizing import reproduction as rep
from smartgym.users.kernels import effort_factor


def _decisions(c, n: int = 32) -> list[float]:
    """The supervisor's choices at T_1 .. T_n (on_event, eq. 36) for one fixed optimality error: a control phase
    ends with g2 = 0 and g1 such that w(e_opt) = 1/2, so each choice is a fair coin drawn from the seed."""
    y = np.zeros(N_PLANT + int(k.state_size(c.n_params)))
    out = []
    for i in range(n):
        q = c.initial_discrete_state()
        q[k.Q_MODE] = q[k.Q_PREV] = k.CONTROL
        q[k.Q_HEADER : k.Q_HEADER + c.n_params] = c.theta0
        q[k.Q_GAIN] = c.rho / (c.rho + 1.0)
        q[k.Q_G2] = 0.0
        q[k.Q_G1_RUN] = c.supervisor.threshold * math.log(2.0) / c.supervisor.gamma1
        q[k.Q_K] = i
        th = N_PLANT + k.state_offsets(c.n_params)[3]
        y[th : th + c.n_params] = c.theta0
        c.on_event(10.0, y, q, (float(y[0]), float(y[1])))
        out.append(float(q[k.Q_MODE]))
    return out


def test_ensemble_seeds_reach_the_user_and_the_supervisor():
    """A scenario holds every seed resolved at loading, so changing [simulation] seed alone would leave the
    fluctuation and the supervisor's draws as they were. Checked on what the seeds do, not on the keys: the built
    user's effort multiplier e(t) and the supervisor's coin flips (eq. 36 at w = 1/2) differ between two ensemble
    seeds and from the main run, and are the same for two loads of one seed."""
    plans = {s: build(rep.ensemble_scenario(s)) for s in (11, 12)}
    again = build(rep.ensemble_scenario(11))
    main = build(rep.scenarios()[0])
    times = np.linspace(0.0, 300.0, 61)

    def effort(plan):
        up = plan.loop.user.pack()
        return np.array([effort_factor(up, t) for t in times])

    e11, e12 = effort(plans[11]), effort(plans[12])
    assert np.max(np.abs(e11 - e12)) > 1e-3 and np.max(np.abs(e11 - effort(main))) > 1e-3
    np.testing.assert_array_equal(e11, effort(again))
    d11, d12 = _decisions(plans[11].loop.controller), _decisions(plans[12].loop.controller)
    assert d11 != d12 and d11 != _decisions(main.loop.controller)
    assert d11 == _decisions(again.loop.controller)
    assert 0 < sum(d11) < len(d11)  # both outcomes occur: the draws, not a rule, decided
