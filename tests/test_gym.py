"""smartgym.gym: the Gymnasium environments (issue 13 item 4).

References: Gymnasium's own checker (``gymnasium.utils.env_checker.check_env``: spaces, reset/step API, seeding
determinism); Li & Horowitz Part I eq. 7, passivity of the machine towards the user, ``int_0^t F xd >= -(E_kin(0) +
E_ctrl(0))`` for every t, which the passivity tank (smartgym.engine.safety's docstring) guarantees whatever the
command; and the batch engine's own closed loop for the residual mode (tests/test_runtime.py's ``close_loop``: the
runtime alone, which reproduces simulate() sampled to the bit).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import smartgym.gym  # noqa: E402, F401  (registers the ids)
from smartgym.runtime import Runtime, VirtualMachine  # noqa: E402
from smartgym.scenarios import ScenarioError  # noqa: E402

CRANK, ELBOW = "smartgym/Crank-v0", "smartgym/Elbow-v0"

#: crank-safety's machine, user, controller and supervisor without its scripted fault and operator's reset: a
#: machine that an agent drives for 12 s (12,000 periods)
PASSIVE = """
name = "gym-passive"
[simulation]
duration = 12.0
mode = "sampled"
control_rate = 1000.0
substeps = 2
[machine]
kind = "rotary"
inertia = { cos = [0.5, 0.08], sin = [0.03] }
x0 = 0.0
xdot0 = 1.0
[user]
kind = "hill"
a = { cos = [20.0, 4.0], sin = [2.0] }
b = { cos = [4.0, 0.5] }
[controller]
kind = "dynamic_damping"
flywheel_inertia = 1.0
gamma = 1.0
[safety]
torque_limit = 30.0
velocity_limit = 30.0
force_range = 60.0
torque_rate_limit = 2000.0
watchdog_timeout = 0.005
safe_state = "brake"
brake_gain = 2.0
passivity = "tank"
"""


@pytest.fixture
def passive(tmp_path: Path) -> Path:
    path = tmp_path / "gym-passive.toml"
    path.write_text(PASSIVE)
    return path


def test_check_env_passes_on_both():
    from gymnasium.utils.env_checker import check_env

    for env_id, scenario in ((CRANK, "crank-safety"), (ELBOW, None)):
        env = gymnasium.make(env_id, **({"scenario": scenario} if scenario else {}))
        check_env(env.unwrapped, skip_render_check=True)


def eq7_margin(env, n_steps: int, seed: int) -> float:
    """min over the steps of ``supplied_energy + E_kin(0) + E_ctrl(0)`` under a policy of random bounded torques:
    each uniform in the action's bounds, held for a random 1 to 500 periods (so that the motor can drive the crank
    backwards against the user, where ``F xd < 0``). An episode that ends (the supervisor's safe state, or the
    duration) starts again; the minimum is over all."""
    rng = np.random.default_rng(seed)
    lo, hi = float(env.action_space.low[0]), float(env.action_space.high[0])
    worst = math.inf
    _obs, info = env.reset(seed=seed)
    initial, first = info["stored_energy"], True
    a, hold = 0.0, 0
    for _ in range(n_steps):
        if hold == 0:
            a, hold = rng.uniform(lo, hi), int(rng.integers(1, 500))
        hold -= 1
        _obs, _r, terminated, truncated, info = env.step(np.array([a]))
        if first:
            # E_kin(0) from the reset's ledger, plus E_ctrl(0) (the flywheel, Part I eq. 11) as the law booked it at t = 0
            initial, first = initial + env.unwrapped.rt.stored_energy, False
        worst = min(worst, info["supplied_energy"] + initial)
        if terminated or truncated:
            _obs, info = env.reset()
            initial, first = info["stored_energy"], True
    return worst


def test_random_torques_keep_eq7_through_the_tank_and_break_it_without(passive):
    env = gymnasium.make(CRANK, scenario=passive)
    assert env.unwrapped.passive
    margin = eq7_margin(env, 10_000, seed=3)
    assert margin >= -1e-9, f"Part I eq. 7 broken through the passivity layer by {-margin:g} J"
    bare = gymnasium.make(CRANK, scenario=passive, overrides=["safety.passivity=off"])
    assert not bare.unwrapped.passive
    assert eq7_margin(bare, 10_000, seed=3) < -1.0, "without the layer the same policy must take energy from the user"


def rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    rows = [obs]
    for a in actions:
        obs, r, _te, _tr, info = env.step(np.array([a]))
        rows.append(np.r_[obs, r, info["torque"], info["supplied_energy"]])
    return rows


def test_reset_with_a_seed_replays_the_episode_and_the_seed_reaches_the_random_parts(tmp_path):
    """A random user (user.kind = "random", its seed defaulting to simulation.seed) is the scenario's random part
    here. The same seed gives the same episode to the bit, another seed another one (so the seed is not ignored)."""
    path = tmp_path / "random-user.toml"
    user = PASSIVE.split("[user]")[1].split("[controller]")[0]
    text = PASSIVE.replace(user, '\nkind = "random"\namplitude = 10.0\nbandwidth = 2.0\ncomponents = 8\n')
    # the controller designs for the Hill surface it is told (the random user follows none)
    hill = "[controller.hill]\na = { cos = [20.0, 4.0], sin = [2.0] }\nb = { cos = [4.0, 0.5] }\n"
    path.write_text(text.replace("[safety]", hill + "[safety]"))
    env = gymnasium.make(CRANK, scenario=path)
    actions = np.random.default_rng(0).uniform(-5.0, 5.0, 300)
    a = rollout(env, actions, seed=7)
    rollout(env, actions[::-1], seed=8)  # anything in between
    b = rollout(env, actions, seed=7)
    c = rollout(env, actions, seed=8)
    assert all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))
    assert not all(np.array_equal(u, v) for u, v in zip(a, c, strict=True))


@pytest.mark.parametrize("env_id, scenario", [(CRANK, "crank-safety"), (ELBOW, None)])
def test_zero_residual_is_the_scenarios_own_controller(env_id, scenario):
    """residual=True with a zero residual: the torques the plant gets are those of the runtime alone, closed as
    tests/test_runtime.py's close_loop (which equals simulate() sampled), to the bit."""
    kwargs = {"scenario": scenario} if scenario else {}
    env = gymnasium.make(env_id, residual=True, **kwargs).unwrapped
    env.reset()
    got = []
    for _ in range(400):
        info = env.step(np.zeros(1))[4]
        got.append((info["torque"], info.get("stimulation", 0.0)))
    rt, vm = Runtime(env.rt.plan), VirtualMachine(env.rt.plan)
    t, x, xd, f = vm.reset()
    want = []
    for _ in range(400):
        tau = rt.step(t, x, xd, f)
        want.append((tau, rt.stimulation))
        t, x, xd, f = vm.advance(tau, stimulation=rt.stimulation) if rt.elbow else vm.advance(tau)
    assert np.array_equal(got, want)
    # the crank's law brakes or drives; the elbow starts in its FES phase (the motor idle, the muscle stimulated)
    assert np.any(np.array(want) != 0.0), "the controller must act within the window"


def test_a_scenario_without_a_torque_bound_is_refused():
    with pytest.raises(ScenarioError, match=r"machine\.torque_limit: .*must be bounded"):
        gymnasium.make(CRANK, scenario="crank-part1")
    with pytest.raises(ScenarioError, match=r"machine\.kind"):
        gymnasium.make(ELBOW, scenario="crank-safety")


def test_vector_form_steps_its_copies_independently():
    """gymnasium.make_vec, sync: each copy is the scenario's environment (the first copy's episode is the single
    environment's, whatever the second does)."""
    vec = gymnasium.make_vec(CRANK, num_envs=2, vectorization_mode="sync", scenario="crank-safety")
    single = gymnasium.make(CRANK, scenario="crank-safety")
    vec.reset(seed=0)
    single.reset(seed=0)
    for k in range(50):
        _o, r, _te, _tr, info = vec.step(np.array([[2.0], [-3.0 * (k % 3)]]))
        _o1, r1, *_ = single.step(np.array([2.0]))
        assert r[0] == r1
    assert info["supplied_energy"].shape == (2,)


def test_readme_example_runs():
    """The README's "Gymnasium" example, as written."""
    import re

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text.split("## Gymnasium", 1)[1], re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
