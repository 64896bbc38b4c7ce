"""Benchmark: the first ``smartgym demo`` on a fresh install (issue 13, item 5): at most 60 s, compilation included.

A fresh install is an empty numba cache: ``XDG_CACHE_HOME`` is an empty temporary folder (smartgym's cache is
``$XDG_CACHE_HOME/smartgym/numba/<hash of the sources>``, :mod:`smartgym._jit`), so every kernel compiles, as in
a new virtual environment (whose pip has byte-compiled the dependencies; smartgym's own ``.pyc`` are the
tree's). Then the same command again on the cache the first run filled. Each run is ``python -m smartgym demo
--out DIR`` in a subprocess, its stderr not a terminal, so it prints the compile notice and a progress line
every 10%; each line is timestamped here, which shows how long the run is silent and what the compilation
took ("compiled in N s"). The load average is printed before and after: on a shared machine the wall time
scales with it; the CPU time (user + system, of the demo's process and of the background process that compiles
part of its kernels, :mod:`smartgym._ahead`, which the demo reaps) much less, so it is the column to compare
between trees.

``--baseline SRC`` runs the first demo of another source tree too (e.g. ``/work/main/src``), in the same run.
Exits 1, unless ``--no-gate``, if the first demo takes more than 60 s.

    python benchmarks/bench_first_demo.py                 # about a minute and a half
    python benchmarks/bench_first_demo.py --baseline /work/main/src
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import add_tree_arguments, gate, tree_env, trees  # noqa: E402

TARGET = 60.0  # s, the target


def demo(src: Path, cache: str, out: str) -> dict:
    """One ``smartgym demo``: wall time, the timestamped lines of stdout and stderr, and what they say."""
    env = tree_env(src, cache_home=cache)
    lines: list[tuple[float, str, str]] = []
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "smartgym", "demo", "--out", out],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )

    def read(stream, name):
        for line in stream:
            lines.append((time.perf_counter() - t0, name, line.rstrip("\n")))

    readers = [threading.Thread(target=read, args=(s, n)) for s, n in ((proc.stdout, "out"), (proc.stderr, "err"))]
    for r in readers:
        r.start()
    code = proc.wait()
    for r in readers:
        r.join()
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    if code != 0:
        raise RuntimeError(f"smartgym demo failed ({code}):\n" + "\n".join(ln for _, _, ln in lines))
    lines.sort()
    compiled = [float(m.group(1)) for _, _, ln in lines if (m := re.match(r"compiled in ([0-9.]+) s", ln))]
    return {
        "wall": wall,
        "cpu": cpu,
        "lines": lines,
        "first_line": lines[0][0] if lines else wall,
        "compile": sum(compiled) if compiled else None,
        "wrote": next((t for t, _, ln in lines if ln.startswith("wrote ")), None),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_tree_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="do not print the runs' timestamped lines")
    args = parser.parse_args()
    load0 = os.getloadavg()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (tree, src) in enumerate(trees(args)):
            cache = str(Path(tmp) / f"cache-{i}")
            first = demo(src, cache, str(Path(tmp) / f"out-{i}"))
            runs.append((f"{tree}: first demo, empty cache", first))
            if not args.quiet:
                print(f"-- {tree}, first demo:")
                for t, name, line in first["lines"]:
                    print(f"  {t:6.1f} s  {name}  {line}")
            if i == 0:
                runs.append((f"{tree}: again, cache filled", demo(src, cache, str(Path(tmp) / f"out-{i}"))))
    load1 = os.getloadavg()
    print(f"\nload average before: {load0[0]:.2f}, after: {load1[0]:.2f} on {os.cpu_count()} cores")
    print("\n| run | wall (s) | CPU (s) | first line at (s) | compiling the loop (s) | 'wrote' at (s) |")
    print("|---|---|---|---|---|---|")
    for name, r in runs:
        comp = f"{r['compile']:.1f}" if r["compile"] is not None else "-"
        wrote = f"{r['wrote']:.1f}" if r["wrote"] is not None else "-"
        print(f"| {name} | {r['wall']:.1f} | {r['cpu']:.1f} | {r['first_line']:.1f} | {comp} | {wrote} |")
    return gate("first demo", runs[0][1]["wall"], "<=", TARGET, args.no_gate)


if __name__ == "__main__":
    sys.exit(main())
