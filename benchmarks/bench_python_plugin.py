"""Benchmark: a Python plug-in (smartgym.plugins.PythonController) against its compiled twin.

examples/speed_limit_python.py and examples/speed_limit.py are the same speed limiter, at the two levels; both
run examples/speed_limit.toml's scenario (a constant-inertia crank and a Hill user) in the sampled mode at 1 kHz
for 10 s, in the engine's entry point ``simulate.run_plan`` (warm: compiled and cached first), best of
``--repeat``; a third row is a Python law with two states (four law calls per period, the RK4 stages), the
benchmark's ``Leaky`` below. Their records must be equal (same law, same compiled pieces). Prints a Markdown table
of control periods per second and the ratio, with the machine's load.

    python benchmarks/bench_python_plugin.py
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_of  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

LEAKY = """
from smartgym.plugins import PythonController


class Leaky(PythonController):
    params = {"k": 3.0, "lam": 2.0}
    states = ("s", "w")
    initial = {"w": 0.5}
    outputs = ("s_out",)

    def law(self, t, x, xd, force, z):
        s, w = z
        return -self.k * s, 0.0, self.k * s * xd, 0.5 * w * w, (xd - self.lam * s, -w + 0.1 * t), (s,)
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    import smartgym
    from smartgym.build import build
    from smartgym.simulate import run_plan

    def plan(file: Path, cls: str):
        sc = smartgym.load_scenario(ROOT / "examples" / "speed_limit.toml", ["simulation.mode=sampled"])
        data = dict(sc.data) | {"controller": {"kind": "plugin", "file": str(file), "class": cls}}
        return build(smartgym.parse_scenario(data))

    tmp = Path(tempfile.mkdtemp())
    (tmp / "leaky.py").write_text(LEAKY)
    plans = {
        "compiled (examples/speed_limit.py)": plan(ROOT / "examples" / "speed_limit.py", "SpeedLimit"),
        "Python (examples/speed_limit_python.py)": plan(
            ROOT / "examples" / "speed_limit_python.py", "SpeedLimitPython"
        ),  # fmt: skip
        "Python, 2 states (Leaky, 4 law calls/period)": plan(tmp / "leaky.py", "Leaky"),
    }
    load0 = os.getloadavg()
    rows = {}
    for name, p in plans.items():
        run_plan(p)  # compile (or load from the cache) first
        rows[name] = best_of(lambda p=p: run_plan(p), args.repeat)
    load1 = os.getloadavg()
    (t_c, traj_c), (_t_p, traj_p) = rows[list(plans)[0]], rows[list(plans)[1]]
    assert np.array_equal(traj_c.data, traj_p.data, equal_nan=True), "the two levels' records differ"
    periods = traj_c.data.shape[0] - 1
    print(f"load average before/after: {load0[0]:.2f} / {load1[0]:.2f} (1 min), {os.cpu_count()} cores")
    print(f"{periods} control periods per run (10 s at 1 kHz); the two speed limiters' records are equal")
    print("| controller | run (s) | periods/s | us/period | time / compiled |")
    print("|---|---|---|---|---|")
    for name, (t, _traj) in rows.items():
        print(f"| {name} | {t:.4f} | {periods / t:,.0f} | {1e6 * t / periods:.2f} | {t / t_c:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
