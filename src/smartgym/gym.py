"""Gymnasium environments on a scenario: ``smartgym/Crank-v0`` and ``smartgym/Elbow-v0``.

Importing this module registers both ids (it needs the optional extra ``pip install -e ".[gym]"``; the rest of
smartgym never imports gymnasium)::

    import gymnasium
    import smartgym.gym  # noqa: F401  (registers the ids)

    env = gymnasium.make("smartgym/Crank-v0", scenario="crank-safety")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

An environment is a :class:`~smartgym.runtime.Runtime` and a :class:`~smartgym.runtime.VirtualMachine` of the
scenario, closed in Python as the batch engine closes them (one step is one control period, 1 / control_rate):

**Action** (Box of shape (1,), float64, N m): the motor torque, within ``[-L, L]`` where L is the smaller of
``machine.torque_limit`` and ``safety.torque_limit``; a scenario with neither is refused (ScenarioError naming
``machine.torque_limit``: an unbounded action space has no meaning for an agent). With ``residual=True``, a
residual added to the torque the scenario's own controller asks for, in the same bounds. The elbow's action is the
motor's torque only: the stimulation stays the scenario's controller's (the ICL law of Allen, Stubbs & Dixon runs on
every sample either way).

**Between the action and the plant** stand the scenario's own compiled safety supervisor, passivity tank, actuator
faults and saturation: the agent's torque enters the same compiled period as the law's command
(:data:`smartgym.engine.period.GIVEN`, :meth:`Runtime.give <smartgym.runtime.Runtime.give>`), in place of it. So
with ``[safety] passivity = "tank"`` no policy can make the machine non-passive: the user's supplied energy stays
above minus the initial stored energy (Li & Horowitz Part I eq. 7), which ``tests/test_gym.py`` checks over 10,000
steps of random torques. A scenario without [safety] has no supervisor and no tank: the actuator's saturation only.

**Observation** (Box, float64), crank: ``cos x, sin x, xdot, F, v_desired, tank``; elbow: ``q, qd, q_desired,
v_desired, tank``. x (rad) the crank's angle, on the circle as (cos, sin); q the elbow's angle (rad, on the line);
velocities in rad/s; F the user's torque (N m) that the runtime measures next; ``v_desired`` (rad/s) and the elbow's
``q_desired`` (rad) the scenario's controller's reference at the last sample (one period behind; 0 before the first
step): for an optimal reference, the velocity that maximizes the objective (Part I eq. 6), so the residual mode
knows what its base tracks; ``tank`` the passivity tank's energy (J; 0 without the layer), the budget left.

**Reward** (W): the user's objective over the period, the modified power ``J_rho = F xd^rho`` of Part I eq. 5 with
the scenario's ``objective.rho`` (:class:`smartgym.objectives.modified_power.ModifiedPower`, ``F |xd|^rho
sign(xd)``), as the trapezoid of its values at the period's two ends; minus ``cut_penalty`` (W per N m, default
1) times ``|command - applied|``, the torque the supervisor, the tank or the saturation had to cut. On the elbow F is
the muscle's torque. Over an episode the reward summed times dt is the objective's integral (for rho = 1 the user's
work, within the trapezoid's error).

**Episode**: ``terminated`` when the supervisor enters its safe state (a fault: the machine stops);
``truncated`` at the scenario's ``simulation.duration``. ``reset(seed=s)`` rebuilds the scenario with
``simulation.seed = s`` (what is random: the torque noise, a random user, every seed key that defaults to
``simulation.seed``; a seed key the scenario sets itself stays, and so do all for a scenario given as a
:class:`Scenario`, whose defaults are already filled: give a name or a path); ``reset()`` without a seed keeps
the last one; the same seed gives the same episode, bit for bit.

**info**: ``t`` (s), ``supplied_energy`` (J, the user's work ``int F xd dt``), ``stored_energy`` (J, the machine's
plus a crank's controller's own, the time series' column), ``motor_work`` (J), ``torque`` (applied, N m),
``command`` (N m, what the supervisor got), ``safety_state`` ("run", "safe", "ready"), ``tank_energy`` (J; 0
without the layer, :attr:`SmartGymEnv.passive` says whether it is on) and the elbow's ``stimulation`` (us).

**Vector form**: ``gymnasium.make_vec(id, num_envs=n, vectorization_mode="sync", scenario=...)`` (a
:class:`gymnasium.vector.SyncVectorEnv`; "async" works too, one process each).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:  # the optional extra: the rest of smartgym never needs it
    raise ImportError('smartgym.gym needs gymnasium, the [gym] extra: pip install -e ".[gym]"') from exc

from smartgym.engine.safety import O_STATE, S_MODE, S_TANK, SAFE
from smartgym.runtime import SAFETY_STATES, Runtime, VirtualMachine, resolve_scenario, sampled_plan
from smartgym.scenarios import Scenario, ScenarioError

__all__ = ["SmartGymEnv", "CRANK_ID", "ELBOW_ID"]

CRANK_ID, ELBOW_ID = "smartgym/Crank-v0", "smartgym/Elbow-v0"

#: the ids' default scenarios, which give no torque limit of their own: the crank gets crank-safety's supervisor
#: limit (30 N m), the elbow 20 N m (7 times its arm's gravity torque mgl = 2.82 N m)
DEFAULTS = {
    "crank": ("crank-part1", ("machine.torque_limit=30.0",)),
    "elbow": ("elbow-icl", ("machine.torque_limit=20.0",)),
}

CRANK_OBS = ("cos_x", "sin_x", "xdot", "user_force", "v_desired", "tank_energy")
ELBOW_OBS = ("q", "qdot", "q_desired", "v_desired", "tank_energy")


def torque_bound(plan) -> float:
    """The action's bound (N m): the smaller of the machine's and the supervisor's torque limits."""
    lim = min(float(plan.loop.machine.torque_limit), float((plan.safety or {}).get("torque_limit", math.inf)))
    if not math.isfinite(lim):
        raise ScenarioError(
            "machine.torque_limit",
            "the scenario gives no torque limit: an environment's action space must be bounded",
            "set machine.torque_limit or safety.torque_limit (N m)",
        )
    return lim


class SmartGymEnv(gymnasium.Env):
    """A scenario as a Gymnasium environment (module docstring). ``machine`` is "crank" or "elbow" (the id's);
    ``scenario`` a built-in's name, a TOML path or a :class:`Scenario` (None: the id's default), ``overrides``
    ``"dotted.key=value"`` strings as ``--set``; ``residual`` the residual action; ``cut_penalty`` the reward's
    weight of the supervisor's cut (W per N m)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        machine: str = "crank",
        scenario: Scenario | str | Path | None = None,
        overrides=(),
        residual: bool = False,
        cut_penalty: float = 1.0,
    ):
        if scenario is None:
            scenario, default = DEFAULTS[machine]
            overrides = (*default, *overrides)
        self._given = (scenario, list(overrides))
        self._scenario = resolve_scenario(scenario, list(overrides))
        self.residual = bool(residual)
        self.cut_penalty = float(cut_penalty)
        if not (math.isfinite(self.cut_penalty) and self.cut_penalty >= 0.0):
            raise ValueError(f"cut_penalty: {cut_penalty!r} must be a finite number >= 0 (W per N m)")
        self._build(None)
        if self.rt.elbow != (machine == "elbow"):
            want = "an elbow" if machine == "elbow" else "a crank"
            raise ScenarioError("machine.kind", f"{self._scenario.get('machine.kind')!r} is not {want}",
                                f"use {ELBOW_ID if self.rt.elbow else CRANK_ID} for this scenario")  # fmt: skip
        lim = torque_bound(self.rt.plan)
        self.action_space = spaces.Box(-lim, lim, shape=(1,), dtype=np.float64)
        self.obs_names = ELBOW_OBS if self.rt.elbow else CRANK_OBS
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(self.obs_names),), dtype=np.float64)
        self._state = None

    def _build(self, seed: int | None) -> None:
        sc = self._scenario
        if seed is not None:
            # from the file again: loading fills every seed key that defaults to simulation.seed with its value
            scenario, overrides = self._given
            base = scenario if isinstance(scenario, (str, Path)) else sc
            sc = resolve_scenario(base, [*overrides, f"simulation.seed={int(seed)}"])
        plan, sc = sampled_plan(sc)
        self.rt, self.vm = Runtime(plan, sc), VirtualMachine(plan, sc)
        self.rt.give(0.0, residual=self.residual)
        self.dt = self.rt.dt
        self.n_steps = int(round(plan.duration * plan.control_rate))
        self.rho = float(plan.objective.rho)
        self._seed = seed
        self._io = self.rt.io  # a read-only view of the supervisor's state (the runtime keeps the array)
        st = int(self._io[O_STATE])
        self._s_mode, self._s_tank = st + S_MODE, st + S_TANK
        #: whether the passivity layer (``safety.passivity = "tank"``) stands between the action and the plant
        self.passive = (plan.safety or {}).get("passivity") == "tank"

    def _j(self, force: float, v: float) -> float:
        # Part I eq. 5 as ModifiedPower.__call__ computes it, F |v|^rho sign(v), on floats
        return force * math.copysign(abs(v) ** self.rho, v) if v != 0.0 else 0.0

    def _obs(self) -> np.ndarray:
        t, x, xd, f = self._state
        rt = self.rt
        tank = self._tank(not rt.steps)
        if rt.elbow:
            q_d = float(rt._out[4]) if rt.steps else 0.0  # the ICL's x_desired column
            return np.array([x, xd, q_d, rt.v_desired if rt.steps else 0.0, tank])
        return np.array([math.cos(x), math.sin(x), xd, f, rt.v_desired if rt.steps else 0.0, tank])

    def _tank(self, reset: bool) -> float:
        # 0 without the layer (or before its first sample): NaN would make equal episodes compare unequal; read
        # from the supervisor's io as Runtime.tank_energy does, without a call into compiled code per read
        if reset or not self.passive:
            return 0.0
        return float(self._io[self._s_tank])

    def _info(self, reset: bool = False) -> dict:
        rt, vm = self.rt, self.vm
        stored = vm.stored_energy + (0.0 if rt.elbow or reset else rt.stored_energy)
        info = {
            "t": self._state[0],
            "supplied_energy": vm.supplied_energy,
            "stored_energy": stored,
            "motor_work": vm.motor_work,
            "torque": rt.torque if not reset else 0.0,
            "command": rt.command if not reset else 0.0,
            "safety_state": SAFETY_STATES[int(self._io[self._s_mode])] if not reset else "run",
            "tank_energy": self._tank(reset),
        }
        if rt.elbow:
            info["stimulation"] = rt.stimulation if not reset else 0.0
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None and seed != self._seed:
            self._build(seed)
        self.rt.reset()
        self._state = self.vm.reset()
        return self._obs(), self._info(reset=True)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("step: call reset() first")
        a = float(np.asarray(action, dtype=float).reshape(-1)[0])
        rt, vm = self.rt, self.vm
        t, x, xd, f = self._state
        rt.give(a, residual=self.residual)
        tau = rt.step(t, x, xd, f)
        j0 = self._j(f, xd)
        if rt.elbow:
            self._state = vm.advance(tau, stimulation=rt.stimulation)
            j0 = self._j(vm.period_force, xd)  # the muscle's response to this period's pulse
        else:
            self._state = vm.advance(tau)
        _, _, xd1, f1 = self._state
        reward = 0.5 * (j0 + self._j(f1, xd1)) - self.cut_penalty * abs(rt.command - tau)
        terminated = self._io[self._s_mode] == SAFE
        truncated = rt.steps >= self.n_steps
        return self._obs(), reward, bool(terminated), bool(truncated), self._info()


def _crank(**kwargs) -> SmartGymEnv:
    return SmartGymEnv("crank", **kwargs)


def _elbow(**kwargs) -> SmartGymEnv:
    return SmartGymEnv("elbow", **kwargs)


for _id, _entry in ((CRANK_ID, _crank), (ELBOW_ID, _elbow)):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, disable_env_checker=False)
