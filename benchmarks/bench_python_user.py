"""Benchmark: a Python plug-in user (smartgym.plugins.PythonUser) against its compiled twin.

examples/hill_user_python.py and examples/hill_user.py are the same person (a torque-angle curve times Hill's
hyperbola) at the two levels; both run examples/hill_user.toml's scenario (the Part I arm crank, an isotonic 6 N m
load) for 30 s at 1 kHz, continuous and sampled, in the same process, through the engine's entry point
``simulate.run_plan`` (warm: compiled and cached first), best of ``--repeat``, the two interleaved. Their records
must agree to round-off (the same model, the same loops). Prints a Markdown table with the ratio, the Python force's
calls per second and the machine's load.

    python benchmarks/bench_python_user.py
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)

    import smartgym
    from smartgym.build import build
    from smartgym.simulate import run_plan

    def plan(file: str, cls: str, mode: str):
        sc = smartgym.load_scenario(ROOT / "examples" / "hill_user.toml",
                                    [f"simulation.mode={mode}", f"simulation.duration={args.duration}"])  # fmt: skip
        data = dict(sc.data) | {"user": dict(sc.data["user"]) | {"file": str(ROOT / "examples" / file), "class": cls}}
        return build(smartgym.parse_scenario(data))

    load0 = os.getloadavg()
    print(
        "| mode | compiled user (s) | Python user (s) | Python / compiled | Python force calls/s | max abs xdot diff |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for mode in ("continuous", "sampled"):
        plans = {"compiled": plan("hill_user.py", "HillUser", mode),
                 "python": plan("hill_user_python.py", "HillUserPython", mode)}  # fmt: skip
        best = {k: np.inf for k in plans}
        traj = {}
        for p in plans.values():
            run_plan(p)  # compile (or load from the cache) first
        for _ in range(args.repeat):
            for k, p in plans.items():
                t0 = time.perf_counter()
                traj[k] = run_plan(p)
                best[k] = min(best[k], time.perf_counter() - t0)
        # the Python force's calls in one run, counted by wrapping the method the table holds for its slot
        user = plans["python"].loop.user
        count = [0]
        inner = user.instance.force

        def counted(t, x, xd, inner=inner, count=count):
            count[0] += 1
            return inner(t, x, xd)

        from smartgym.users.plugin import python_force

        slot = int(user.p[0])
        python_force._USERS[slot] = (counted, user.name)
        run_plan(plans["python"])
        python_force._USERS[slot] = (inner, user.name)
        xc = traj["compiled"].data[:, traj["compiled"].columns.index("xdot")]
        xp = traj["python"].data[:, traj["python"].columns.index("xdot")]
        diff = float(np.max(np.abs(xc - xp)))
        tc, tp = best["compiled"], best["python"]
        print(
            f"| {mode} | {tc:.4f} | {tp:.4f} | {tp / tc:.1f} | {count[0] / tp:,.0f} ({count[0]:,} calls) | {diff:.2g} |"
        )
    load1 = os.getloadavg()
    print(f"\nload average before/after: {load0[0]:.2f} / {load1[0]:.2f} (1 min), {os.cpu_count()} cores; "
          f"{args.duration:g} s at 1 kHz, best of {args.repeat}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
