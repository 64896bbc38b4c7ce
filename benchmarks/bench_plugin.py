"""Benchmark: a compiled plug-in against the built-in family of the same work (issue 13: within 1.5x).

The plug-in is benchmarks/plugin_isotonic.py, the built-in isotonic law written again from its docstring; both
run the same scenario (a 60 s session on the Part I crank with its Hill user, continuous and sampled at 1 kHz) in
the engine (``simulate.run_plan``, warm: compiled and cached first), best of ``--repeat``. Their trajectories
must agree to round-off (same law, same loops). Prints a Markdown table with the ratio and the machine's load.

    python benchmarks/bench_plugin.py
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_of  # noqa: E402

HERE = Path(__file__).resolve().parent


def scenario(controller: dict, mode: str):
    import smartgym

    base = smartgym.load_scenario(smartgym.builtin_path("crank-part1")).data
    data = {
        "name": "bench-plugin",
        "simulation": {"duration": 60.0, "control_rate": 1000.0, "mode": mode},
        "machine": base["machine"],
        "user": base["user"],
        "controller": controller,
    }
    return smartgym.parse_scenario(data)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    from smartgym.build import build
    from smartgym.simulate import run_plan

    load0 = os.getloadavg()
    rows = []
    for mode in ("continuous", "sampled"):
        builtin = build(scenario({"kind": "isotonic", "torque": 12.0, "v_eps": 0.2}, mode))
        plugin = build(scenario({"kind": "plugin", "file": str(HERE / "plugin_isotonic.py"),
                                 "class": "PluginIsotonic"}, mode))  # fmt: skip
        run_plan(builtin), run_plan(plugin)  # compile (or load from the cache) first
        t_b, traj_b = best_of(lambda p=builtin: run_plan(p), args.repeat)
        t_p, traj_p = best_of(lambda p=plugin: run_plan(p), args.repeat)
        diff = float(np.max(np.abs(traj_b.column("xdot") - traj_p.column("xdot"))))
        rows.append((mode, t_b, t_p, diff))
    load1 = os.getloadavg()
    print(f"load average before/after: {load0[0]:.2f} / {load1[0]:.2f} (1 min), {os.cpu_count()} cores")
    print("| mode | built-in isotonic (s) | plug-in (s) | plug-in / built-in | max abs xdot difference (rad/s) |")
    print("|---|---|---|---|---|")
    for mode, t_b, t_p, diff in rows:
        print(f"| {mode} | {t_b:.3f} | {t_p:.3f} | {t_p / t_b:.2f} | {diff:.2g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
