"""What the benchmark scripts share: loading a peers module beside them, best-of timing, the result row,
and the fresh-interpreter measurement of a first run."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent


def load_module(name: str):
    """A module of this folder by file name (the benchmarks are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass
class Row:
    name: str
    simulated: float  # simulated seconds actually run
    seconds: float  # wall time scaled to the full duration
    note: str = ""
    xdot_error: float | None = None  # max |xdot_smartgym - xdot_this|


def best_of(fn, repeat):
    """(least wall time over ``repeat`` calls of fn, the last call's value)."""
    best = float("inf")
    value = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - t0)
    return best, value


def fresh_process(child: str, cache_dir: str) -> dict:
    """Run the Python code ``child`` in a fresh interpreter whose numba cache is ``cache_dir`` (compiled code,
    never the pure-Python path); it prints a JSON object of times as its last line, returned with "wall"."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    env.pop("SMARTGYM_PURE_PYTHON", None)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"the fresh smartgym process failed:\n{proc.stderr}")
    times = json.loads(proc.stdout.strip().splitlines()[-1])
    times["wall"] = wall
    return times


# -- the first-minutes benchmarks (bench_startup.py, bench_first_demo.py): one source tree or two, in fresh
# interpreters, against a target

SRC = HERE.parent / "src"


def tree_env(src: Path, cache_home: str | None = None) -> dict:
    """The environment of a fresh interpreter that runs the smartgym of ``src``, compiled (never the pure-Python
    path); with ``cache_home``, an XDG cache folder of its own, so that its numba cache starts as given (empty: a
    fresh install, :mod:`smartgym._jit`)."""
    env = dict(os.environ, PYTHONPATH=str(src))
    env.pop("SMARTGYM_PURE_PYTHON", None)
    if cache_home is not None:
        env["XDG_CACHE_HOME"] = cache_home
        env.pop("NUMBA_CACHE_DIR", None)
    return env


def add_tree_arguments(parser) -> None:
    """``--baseline SRC`` (another source tree, measured in the same run) and ``--no-gate``."""
    parser.add_argument("--baseline", type=Path, help="another source tree to measure in the same run")
    parser.add_argument("--no-gate", action="store_true", help="exit 0 even if the target is missed")


def trees(args) -> list[tuple[str, Path]]:
    """This tree, then the ``--baseline`` one if given."""
    return [("this tree", SRC)] + ([("baseline", args.baseline)] if args.baseline else [])


def gate(what: str, value: float, relation: str, target: float, no_gate: bool) -> int:
    """Print ``target: WHAT VALUE s RELATION TARGET s: PASS|FAIL``; the exit code, 1 on a failure unless
    ``no_gate``."""
    ok = value < target if relation == "<" else value <= target
    verdict = "PASS" if ok else "FAIL"
    print(f"\ntarget: {what} {value:.3g} s {relation} {target:g} s: {verdict}")
    if not ok and not no_gate:
        print("GATE FAILED")
        return 1
    return 0
