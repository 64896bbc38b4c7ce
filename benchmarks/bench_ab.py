"""Warm ``smartgym.simulate()`` of built-in scenarios, one source tree against another, in the same run.

Usage: ``python benchmarks/bench_ab.py OLD_SRC NEW_SRC [--names a,b] [--repeats 5] [--rounds 3]``, where each
SRC is a ``src`` folder of a smartgym checkout (``git worktree add /tmp/old <commit>`` gives one). Each round
starts one fresh process per tree, alternating, which compiles or loads its numba cache, runs each scenario once
to warm it, then times it ``repeats`` times; the best of all rounds is reported, with the ratio new / old and the
machine's load. Speed is a ratio against a peer measured in the same run: the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, sys, time
import smartgym
from smartgym.scenarios import builtin_path, load_scenario
res = {}
for name in sys.argv[1].split(","):
    sc = load_scenario(builtin_path(name))
    smartgym.simulate(sc)
    best = 1e9
    for _ in range(int(sys.argv[2])):
        t0 = time.perf_counter()
        smartgym.simulate(sc)
        best = min(best, time.perf_counter() - t0)
    res[name] = best
print(json.dumps(res))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--names", default="crank-part1,crank-safety,kapadia-sec6,elbow-icl,crank-part2")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print("load at start", os.getloadavg())
    best: dict[str, dict[str, float]] = {"old": {}, "new": {}}
    for _ in range(args.rounds):
        for tag, src in (("old", args.old), ("new", args.new)):
            env = dict(os.environ, PYTHONPATH=src)
            cmd = [sys.executable, "-c", CHILD, args.names, str(args.repeats)]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            for name, t in json.loads(out.stdout.strip().splitlines()[-1]).items():
                best[tag][name] = min(best[tag].get(name, 1e9), t)
    for name in args.names.split(","):
        o, n = best["old"][name], best["new"][name]
        print(f"{name}: old {o:.4f} s, new {n:.4f} s, ratio {n / o:.3f}")
    print("load at end", os.getloadavg())


if __name__ == "__main__":
    main()
