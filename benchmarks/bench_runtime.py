"""Benchmark: ``smartgym.Runtime.step()`` called from Python, one control period at a time, for every family.

For each family, a loop closed in Python (``tau = rt.step(t, x, xd, f)``, then ``vm.advance(tau)``) over
``--steps`` periods (100,000: 100 s at 1 kHz); each ``step()`` call alone is timed with ``time.perf_counter_ns``,
and its p50, p99 and mean latency (us) are reported. The peer, measured in the same run: the per-period cost of the
batch engine on the same scenario and duration in the sampled mode (warm ``run_plan``, best of ``--repeat``, divided
by the periods; it includes the plant's integration and the record, which ``step()`` leaves to the caller), and the
floor of any call from Python into a compiled kernel, the same kernel entered with nothing to do (phase 0). The
target of issue 13: p50 <= 10 us and p99 <= 20 us for every family (a 1 kHz hardware loop has 1,000 us).

    python benchmarks/bench_runtime.py [--steps 100000] [--repeat 3] [--family crank-part2 ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_of  # noqa: E402

#: (label, built-in, overrides); the duration is set from --steps
FAMILIES = (
    ("PVFC / dynamic damping", "crank-part1", []),
    ("dynamic damping + supervisor + tank", "crank-safety", ["faults=[]"]),
    ("self-optimizing (Part II, N = 5)", "crank-part2", []),
    ("RISE + extremum search", "kapadia-sec6", []),
    ("ICL (elbow)", "elbow-icl", ["simulation.output_rate=1000.0"]),
)


def time_steps(rt, vm, n: int) -> np.ndarray:
    """The latency of each of n ``rt.step`` calls (ns), in a loop closed through ``vm``."""
    ns = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    step, advance = rt.step, vm.advance
    t, x, xd, f = vm.reset()
    elbow = rt.elbow
    for k in range(n):
        t0 = clock()
        tau = step(t, x, xd, f)
        ns[k] = clock() - t0
        t, x, xd, f = advance(tau, stimulation=rt.stimulation) if elbow else advance(tau)
    return ns


def call_floor(rt, n: int) -> np.ndarray:
    """The latency of n calls of the runtime's compiled kernel that do nothing (phase 0): the cost of crossing
    from Python into compiled code with these arguments."""
    ns = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    run, arrays, dt = rt._period, rt._arrays, rt.dt
    for k in range(n):
        t0 = clock()
        run(0, 0.0, dt, 0.0, 0.0, 0.0, True, *arrays)
        ns[k] = clock() - t0
    return ns


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--family",
        action="append",
        choices=[name for _, name, _ in FAMILIES],
        help="only this family's scenario (repeatable; default: every family)",
    )
    args = ap.parse_args(argv)

    from smartgym.runtime import Runtime, VirtualMachine
    from smartgym.simulate import run_plan

    print(f"# smartgym Runtime.step() latency, {args.steps} steps per family")
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores")
    print("load average at start", os.getloadavg())
    rows = []
    for label, name, overrides in FAMILIES:
        if args.family and name not in args.family:
            continue
        ov = [*overrides, f"simulation.duration={args.steps / 1000.0:g}"]
        rt = Runtime.from_scenario(name, ov)
        vm = VirtualMachine.from_scenario(name, ov)
        if rt.plan.control_rate != 1000.0:
            raise SystemExit(f"{name}: the benchmark assumes 1 kHz")
        time_steps(rt, vm, 2000)  # warm: compiled or loaded, caches filled
        rt.reset()
        lat = time_steps(rt, vm, args.steps) / 1000.0
        floor = call_floor(rt, 20_000) / 1000.0
        run_plan(rt.plan)  # warm
        batch, _ = best_of(lambda p=rt.plan: run_plan(p), args.repeat)
        per_period = batch / args.steps * 1e6
        p50, p99 = np.percentile(lat, [50, 99])
        rows.append((label, name, p50, p99, float(lat.mean()), float(lat.max()), np.percentile(floor, 50), per_period))
        print(f"{label}: p50 {p50:.2f} us, p99 {p99:.2f} us; batch {per_period:.2f} us/period", flush=True)
    print("load average at end", os.getloadavg())
    print()
    print("| family | scenario | p50 (us) | p99 (us) | mean (us) | max (us) | call floor p50 (us) | "
          "batch engine per period (us) | p50 / batch |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    ok = True
    for label, name, p50, p99, mean, mx, floor, per in rows:
        print(f"| {label} | `{name}` | {p50:.2f} | {p99:.2f} | {mean:.2f} | {mx:.0f} | {floor:.2f} | {per:.2f} | "
              f"{p50 / per:.2f} |")  # fmt: skip
        ok &= p50 <= 10.0 and p99 <= 20.0
    print()
    which = "the families measured" if args.family else "every family"
    print(f"target p50 <= 10 us and p99 <= 20 us for {which}:", "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
