"""Benchmark: smartgym's RISE + online extremum search loop (built-in ``kapadia-sec6``) against peers.

Measures, in one run: smartgym's warm ``engine.run`` and ``simulate()`` (best of ``--repeat``), and the
independent peers of ``peers_rise.py`` on the same closed loop (the set-point schedule replayed from
smartgym's run): a hand-written numba loop (the compiled limit), a plain numpy RK4 loop and scipy's
``solve_ivp``; the slow ones on ``--quick-duration`` simulated seconds, their time scaled linearly to the
400 s of the scenario. Prints a Markdown table with each peer's agreement with smartgym (max |xdot
difference| over the samples it ran).

    python benchmarks/bench_rise.py
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_of, load_module  # noqa: E402

HERE = Path(__file__).resolve().parent


def load_peers():
    return load_module("peers_rise")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick-duration", type=float, default=20.0, help="simulated s for the slow peers (20)")
    args = ap.parse_args(argv)

    import smartgym
    from smartgym.build import build
    from smartgym.engine import run

    peers = load_peers()
    load0 = os.getloadavg()
    scenario = smartgym.load_scenario(smartgym.builtin_path("kapadia-sec6"))
    plan = build(scenario)
    full = plan.duration

    def engine():
        return run(plan.loop, full, mode=plan.mode, control_rate=plan.control_rate, x0=plan.x0, xdot0=plan.xdot0)

    engine()
    smartgym.simulate(scenario)
    t_engine, traj = best_of(engine, args.repeat)
    t_sim, _ = best_of(lambda: smartgym.simulate(scenario), args.repeat)
    setpoints = np.ascontiguousarray(traj.column("setpoint"))
    xdot = traj.column("xdot")
    n_full = len(xdot) - 1
    rows = [
        (f"smartgym `engine.run` (warm, best of {args.repeat})", t_engine, None, ""),
        (f"smartgym `simulate()` (warm, best of {args.repeat})", t_sim, None, "build, run, DataFrame, summary"),
    ]
    peers.numba_limit(setpoints, 10)
    t_numba, res = best_of(lambda: peers.numba_limit(setpoints, n_full), args.repeat)
    rows.append((f"peer: hand-written numba RK4 (the compiled limit, best of {args.repeat})", t_numba,
                 float(np.max(np.abs(res - xdot))), "compiled beforehand"))  # fmt: skip
    n_quick = int(round(args.quick_duration / peers.DT))
    for key, label in (("plain_numpy_rk4", "peer: plain Python/numpy RK4 loop"),
                       ("scipy_solve_ivp", "peer: scipy `solve_ivp` RK45, max_step 1 ms")):  # fmt: skip
        t, res = best_of(lambda key=key: peers.PEERS[key](setpoints, n_quick), 1)
        scale = n_full / n_quick
        rows.append((label, t * scale, float(np.max(np.abs(res - xdot[: n_quick + 1]))),
                     f"{args.quick_duration:g} s simulated, time x{scale:g}"))  # fmt: skip
    load1 = os.getloadavg()
    print(
        f"\nkapadia-sec6, {full:g} s simulated, RK4 at 1 ms, controller at 1 kHz. Python {platform.python_version()},"
        f" {platform.machine()}, {os.cpu_count()} cores; load average {load0[0]:.2f} -> {load1[0]:.2f}.\n"
    )
    print("| implementation | wall time for 400 s simulated (s) | x smartgym warm engine | x numba limit "
          "| max abs(xdot - xdot_smartgym) (rad/s) | note |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---|")
    for name, t, err, note in rows:
        e = "" if err is None else f"{err:.1e}"
        print(f"| {name} | {t:.4g} | {t / t_engine:.3g} | {t / t_numba:.3g} | {e} | {note} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
