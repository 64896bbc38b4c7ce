"""Benchmark: environment steps per second of ``smartgym.gym`` (crank, elbow, and the vector form).

Each case runs ``--steps`` env steps (one control period each) under a fixed policy (a constant torque of 2 N m, so
the policy costs nothing) on a warm environment, best of ``--repeat``. The peer, in the same run: the same scenario's
loop closed in Python without gymnasium (``tau = rt.step(t, x, xd, f)``, then ``vm.advance(tau)``, the runtime
giving the same torque, :meth:`smartgym.runtime.Runtime.give`), so the ratio is what the environment's API costs
(the action's array, the observation, the reward, the info dict, gymnasium's wrappers). The vector form is
``gymnasium.make_vec(..., num_envs=4, vectorization_mode="sync")``, counted in env steps (4 per call).

    python benchmarks/bench_gym.py [--steps 20000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_of  # noqa: E402

#: (label, id, scenario, overrides); long enough that no episode ends within --steps
CASES = (
    (
        "crank, supervisor + tank",
        "smartgym/Crank-v0",
        "crank-safety",
        [
            "faults=[]",
            "safety.reset_times=[]",
            "safety.start_times=[]",
            "simulation.duration=1000",
        ],
    ),
    ("elbow, ICL's stimulation", "smartgym/Elbow-v0", None, ["simulation.output_rate=1000.0"]),
)
N_VEC = 4


def env_loop(env, n: int) -> None:
    env.reset(seed=0)
    action = np.array([2.0])
    step = env.step
    for _ in range(n):
        step(action)


def vec_loop(vec, n: int) -> None:
    vec.reset(seed=0)
    action = np.full((N_VEC, 1), 2.0)
    for _ in range(n // N_VEC):
        vec.step(action)


def peer_loop(rt, vm, n: int) -> None:
    """The same closed loop in Python without gymnasium: what tests/test_runtime.py's close_loop does."""
    rt.reset()
    rt.give(2.0)
    t, x, xd, f = vm.reset()
    step, advance, elbow = rt.step, vm.advance, rt.elbow
    for _ in range(n):
        tau = step(t, x, xd, f)
        t, x, xd, f = advance(tau, stimulation=rt.stimulation) if elbow else advance(tau)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    import gymnasium

    import smartgym.gym  # noqa: F401
    from smartgym.runtime import Runtime, VirtualMachine

    n = args.steps
    print(f"# smartgym.gym env steps per second, {n} steps per case")
    print(f"python {platform.python_version()}, gymnasium {gymnasium.__version__}, {os.cpu_count()} cores")
    print("load average at start", os.getloadavg())
    rows = []
    for label, env_id, scenario, overrides in CASES:
        kw = {"overrides": overrides} | ({"scenario": scenario} if scenario else {})
        env = gymnasium.make(env_id, **kw)
        env_loop(env, 1000)  # warm
        t_env, _ = best_of(lambda e=env: env_loop(e, n), args.repeat)
        vec = gymnasium.make_vec(env_id, num_envs=N_VEC, vectorization_mode="sync", **kw)
        vec_loop(vec, 1000)
        t_vec, _ = best_of(lambda v=vec: vec_loop(v, n), args.repeat)
        plan = env.unwrapped.rt.plan
        rt, vm = Runtime(plan), VirtualMachine(plan)
        peer_loop(rt, vm, 1000)
        t_peer, _ = best_of(lambda r=rt, m=vm: peer_loop(r, m, n), args.repeat)
        rows.append((label, n / t_env, n / t_vec, n / t_peer))
        print(f"{label}: env {n / t_env:,.0f}/s, vec {n / t_vec:,.0f}/s, peer {n / t_peer:,.0f}/s", flush=True)
    print("load average at end", os.getloadavg())
    print()
    print(f"| case | env steps/s | vector (sync, {N_VEC}) env steps/s | peer: Runtime + VirtualMachine in Python, "
          "steps/s | env / peer |")  # fmt: skip
    print("|---|---:|---:|---:|---:|")
    for label, s_env, s_vec, s_peer in rows:
        print(f"| {label} | {s_env:,.0f} | {s_vec:,.0f} | {s_peer:,.0f} | {s_env / s_peer:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
