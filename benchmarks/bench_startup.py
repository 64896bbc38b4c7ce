"""Benchmark: how fast smartgym starts (issue 13, item 5): ``smartgym --help`` under 0.5 s.

Each command runs in a fresh interpreter (a subprocess, its wall time from start to exit), ``--repeat`` times;
the best and the median are reported, with the peers measured in the same run so that the machine's load
(printed) affects both alike:

- peer ``python -c pass``: the interpreter alone, the floor of any command;
- peer ``python -c "import click"``: the floor of a click command line;
- ``import smartgym``; ``smartgym --help`` (``python -m smartgym --help``, what the ``smartgym`` script runs);
  ``smartgym list``; ``import smartgym`` + loading the built-in ``crank-part2`` (the scenario loader; it
  evaluates the periodic functions with compiled kernels, so it loads numba).

``--baseline SRC`` measures the same commands on another source tree too (e.g. ``/work/main/src``: the code
before), in the same run. Exits 1, unless ``--no-gate``, if ``smartgym --help``'s median is 0.5 s or more.

    python benchmarks/bench_startup.py
    python benchmarks/bench_startup.py --baseline /work/main/src --repeat 9
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import add_tree_arguments, gate, tree_env, trees  # noqa: E402

HELP_TARGET = 0.5  # s, the target

COMMANDS = [
    ("peer: python -c pass", ["-c", "pass"], False),
    ("peer: import click", ["-c", "import click"], False),
    ("import smartgym", ["-c", "import smartgym"], True),
    ("smartgym --help", ["-m", "smartgym", "--help"], True),
    ("smartgym list", ["-m", "smartgym", "list"], True),
    (
        "import smartgym + load crank-part2",
        ["-c", "import smartgym; smartgym.load_scenario(smartgym.builtin_path('crank-part2'))"],
        True,
    ),
]


def wall(args: list[str], src: Path) -> float:
    env = tree_env(src)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    add_tree_arguments(parser)
    args = parser.parse_args()
    measured = trees(args)
    for _, src in measured:  # warm the bytecode and the numba cache of the scenario loader's kernels
        for _, cmd, _ in COMMANDS:
            wall(cmd, src)
    load = os.getloadavg()
    rows = []
    for name, cmd, ours in COMMANDS:
        for tree, src in measured if ours else measured[:1]:
            times = [wall(cmd, src) for _ in range(args.repeat)]
            rows.append((name if not ours or len(measured) == 1 else f"{name} ({tree})", min(times), times))
    print(f"load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; "
          f"{args.repeat} runs each, a fresh interpreter each")  # fmt: skip
    print("\n| command | best (s) | median (s) |\n|---|---|---|")
    for name, best, times in rows:
        print(f"| {name} | {best:.3f} | {statistics.median(times):.3f} |")
    help_median = statistics.median(next(t for n, _, t in rows if n.startswith("smartgym --help")))
    return gate("smartgym --help (median)", help_median, "<", HELP_TARGET, args.no_gate)


if __name__ == "__main__":
    sys.exit(main())
