"""Benchmark: smartgym's Part II self-optimizing loop (built-in ``crank-part2``, 10 basis functions) against peers.

The issue's target: "A 300 s run of this controller with 10 basis functions per parameter at a 1 kHz control
rate: a warm simulate() under 1 s on one core." The scenario is ``crank-part2`` with the override
``controller.basis.size=10`` (2N = 20 parameters: 20 filtered regressors, a 20 x 20 P, d, Theta_hat).

Measures, in one run of this script:

- smartgym, first run: ``import smartgym`` + ``simulate()`` in a fresh interpreter whose numba cache
  (``NUMBA_CACHE_DIR``) is an empty temporary folder, so compilation is included; then again in a fresh
  interpreter on the now filled cache;
- smartgym, warm: best of ``--repeat`` of the engine alone (``smartgym.engine.run`` on the plan of
  ``smartgym.build.build``) and of the whole ``smartgym.simulate()`` (build, run, DataFrame, summary);
- peers, each run once on ``--quick-duration`` simulated seconds, the time scaled linearly to 300 s:
  ``pure_python``, smartgym's own source uncompiled (a subprocess with ``SMARTGYM_PURE_PYTHON=1``, the engine
  alone; default 0.5 s); ``scipy_solve_ivp``, RK45 with ``max_step = 1 ms`` on the family's compiled
  closed-loop right-hand side ``controller.rhs`` (as ``smartgym.engine.oracle``; default 2 s, inside the first
  training phase, where the supervisor has no event); ``plain_numpy``, the independent numpy transcription of
  the papers in ``peers_part2.py`` (RK4 at 1 ms with the per-period restore step; default 2 s).

Prints a Markdown table and the agreement of each peer with smartgym's warm run (max |xdot_smartgym -
xdot_peer| over the samples the peer ran). Exits 1, unless ``--no-gate``, if the issue's target is missed:
a warm ``simulate()`` under 1.0 s.

    python benchmarks/bench_part2.py            # first run included: about 75 s
    python benchmarks/bench_part2.py --no-gate  # report only, always exit 0
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Row, best_of, load_module  # noqa: E402
from common import fresh_process as _fresh_process  # noqa: E402

HERE = Path(__file__).resolve().parent
SCENARIO = "crank-part2"
OVERRIDES = ["controller.basis.size=10"]
WARM_SIMULATE_TARGET = 1.0  # s, the target
DEFAULT_QUICK = {"pure_python": 0.5, "scipy_solve_ivp": 2.0, "plain_numpy": 2.0}  # simulated s

COLD_CHILD = f"""
import json, time
t0 = time.perf_counter()
import smartgym
from smartgym.scenarios.loader import load_scenario
t1 = time.perf_counter()
scenario = load_scenario(smartgym.builtin_path({SCENARIO!r}), {OVERRIDES!r})
result = smartgym.simulate(scenario)
t2 = time.perf_counter()
print(json.dumps({{"import": t1 - t0, "simulate": t2 - t1, "total": t2 - t0}}))
"""

PURE_CHILD = f"""
import json, sys, time
import numpy as np
import smartgym
from smartgym import _jit
from smartgym.build import build
from smartgym.engine import run
from smartgym.scenarios.loader import load_scenario
duration, path = float(sys.argv[1]), sys.argv[2]
plan = build(load_scenario(smartgym.builtin_path({SCENARIO!r}), {OVERRIDES!r}))
t0 = time.perf_counter()
traj = run(plan.loop, duration, mode=plan.mode, control_rate=plan.control_rate, substeps=plan.substeps,
           x0=plan.x0, xdot0=plan.xdot0)
elapsed = time.perf_counter() - t0
np.save(path, np.column_stack([traj.column("t"), traj.column("xdot")]))
print(json.dumps({{"engine": elapsed, "pure_python": _jit.PURE_PYTHON}}))
"""


def load_peers():
    return load_module("peers_part2")


def fresh_process(cache_dir: str) -> dict:
    return _fresh_process(COLD_CHILD, cache_dir)


def pure_python(duration: float):
    """smartgym's source uncompiled, in a subprocess: (engine seconds, t, xdot)."""
    env = dict(os.environ, SMARTGYM_PURE_PYTHON="1")
    with tempfile.TemporaryDirectory(prefix="smartgym-pure-") as tmp:
        path = str(Path(tmp) / "xdot.npy")
        proc = subprocess.run(
            [sys.executable, "-c", PURE_CHILD, repr(duration), path], env=env, capture_output=True, text=True
        )
        if proc.returncode != 0:
            raise RuntimeError(f"the pure-Python smartgym process failed:\n{proc.stderr}")
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        if not info["pure_python"]:
            raise RuntimeError("SMARTGYM_PURE_PYTHON=1 did not select the pure-Python path")
        data = np.load(path)
    return info["engine"], data[:, 0], data[:, 1]


def scipy_solve_ivp(plan, duration: float):
    """``solve_ivp`` RK45 (``max_step`` 1 ms, default tolerances, ``t_eval`` at 1 kHz) on the family's compiled
    closed-loop right-hand side, called as ``smartgym.engine.oracle`` calls it. It cannot run the engine's
    per-period discrete ``update`` (restoring the projection's bounds after a step, sampling g1) nor the
    supervisor's events, so ``duration`` must end before the first event."""
    from scipy.integrate import solve_ivp

    from smartgym.engine.simulator import initial_state

    loop = plan.loop
    ctrl = loop.controller
    mp, up, cp = loop.machine.pack(), loop.user.pack(), ctrl.pack()
    q = ctrl.initial_discrete_state()
    if not ctrl.next_event(q) > duration:
        raise ValueError(f"the solve_ivp peer cannot cross the supervisor's first event at {ctrl.next_event(q):.4g} s")
    y0 = initial_state(loop, plan.x0, plan.xdot0)
    out = np.zeros(4 + len(ctrl.output_columns) + ctrl.scratch_size)
    rhs = ctrl.rhs

    def f(t, y):
        dy = np.empty_like(y)
        rhs(t, y, dy, mp, up, cp, q, out, False)
        return dy

    n = int(round(duration * plan.control_rate))
    t = np.arange(n + 1) / plan.control_rate
    sol = solve_ivp(f, (0.0, t[-1]), y0, method="RK45", t_eval=t, max_step=1.0 / plan.control_rate)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return t, sol.y[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick-duration",
        type=float,
        default=None,
        help="simulated s of every peer, scaled to 300 s (default: 0.5 s pure Python, 2 s solve_ivp and numpy)",
    )
    ap.add_argument("--repeat", type=int, default=3, help="best of N for the warm smartgym runs (3)")
    ap.add_argument("--no-first-run", action="store_true", help="skip the fresh-process measurements")
    ap.add_argument("--no-gate", action="store_true", help="always exit 0")
    ap.add_argument("--skip", default="", help="comma-separated peers to skip: pure_python,scipy_solve_ivp,plain_numpy")
    args = ap.parse_args(argv)

    import smartgym
    from smartgym.build import build
    from smartgym.engine import run
    from smartgym.scenarios.loader import load_scenario

    peers = load_peers()
    full = peers.DURATION
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    unknown = skip - set(DEFAULT_QUICK)
    if unknown:
        raise SystemExit(f"--skip: unknown peers {sorted(unknown)}; choose from {sorted(DEFAULT_QUICK)}")
    quick = {k: (args.quick_duration if args.quick_duration is not None else v) for k, v in DEFAULT_QUICK.items()}
    for key, d in quick.items():
        limit = full if key == "pure_python" else peers.T_MAX  # the peers model the first training phase only
        if key not in skip and not 0.0 < d <= limit:
            raise SystemExit(f"--quick-duration {d:g} s: {key} runs 0 < d <= {limit:.4g} s (or --skip {key})")
    load0 = os.getloadavg()
    rows: list[Row] = []

    # -- smartgym: first run, compilation included -------------------------------------------------
    first = warm_cache = None
    if not args.no_first_run:
        with tempfile.TemporaryDirectory(prefix="smartgym-numba-cache-") as cache:
            first = fresh_process(cache)
            warm_cache = fresh_process(cache)
        print(
            f"first run (empty numba cache): import {first['import']:.2f} s + simulate {first['simulate']:.2f} s"
            f" = {first['total']:.2f} s in process, {first['wall']:.2f} s with interpreter start; cache filled:"
            f" {warm_cache['total']:.2f} s",
            flush=True,
        )

    # -- smartgym: warm ------------------------------------------------------------------------------
    scenario = load_scenario(smartgym.builtin_path(SCENARIO), OVERRIDES)
    plan = build(scenario)
    ctrl = plan.loop.controller
    if plan.duration != full or ctrl.basis.size != peers.N or plan.control_rate != peers.RATE:
        raise SystemExit(f"{SCENARIO}: {plan.duration} s, N = {ctrl.basis.size}; the peers assume {full} s, N = 10")

    def engine():
        return run(
            plan.loop,
            plan.duration,
            mode=plan.mode,
            control_rate=plan.control_rate,
            substeps=plan.substeps,
            x0=plan.x0,
            xdot0=plan.xdot0,
        )

    engine()  # loads (or compiles) the kernels
    smartgym.simulate(scenario)
    t_engine, traj = best_of(engine, args.repeat)
    t_simulate, _ = best_of(lambda: smartgym.simulate(scenario), args.repeat)
    sg_t = traj.column("t")
    sg_xdot = traj.column("xdot")
    print(f"smartgym warm: engine {t_engine:.3f} s, simulate() {t_simulate:.3f} s", flush=True)

    rows.append(Row(f"smartgym `engine.run` (warm, best of {args.repeat})", full, t_engine))
    rows.append(Row(f"smartgym `simulate()` (warm, best of {args.repeat})", full, t_simulate))
    if first is not None:
        rows.append(
            Row(
                "smartgym first run, fresh process, empty numba cache",
                full,
                first["total"],
                "import + simulate(), compilation included",
            )
        )
        rows.append(Row("smartgym fresh process, numba cache filled", full, warm_cache["total"], "import + simulate()"))

    # -- peers ---------------------------------------------------------------------------------------
    def agreement(t, xdot, upto=None):
        n = len(t)
        if not np.allclose(t, sg_t[:n], rtol=0.0, atol=1e-9):
            raise RuntimeError("peer samples are not smartgym's")
        err = np.abs(sg_xdot[:n] - xdot)
        if upto is not None:
            err = err[t <= upto + 1e-12]
        return float(np.max(err)) if err.size else math.nan

    def scaled(duration):
        scale = full / duration
        return scale, f"{duration:g} s simulated, time x{scale:g}"

    # the numpy peer runs first (its row is printed last): it tells when the projection first acts
    numpy_row = projection_start = None
    if "plain_numpy" not in skip:
        d = quick["plain_numpy"]
        peers.plain_numpy_rk4(0.01)
        seconds, res = best_of(lambda: peers.plain_numpy_rk4(d), 1)
        scale, note = scaled(d)
        start = projection_start = res.projection_start
        if start is None:
            extra = "; the projection did not act in this window"
        else:
            extra = (
                f"; projection first active at t = {start:.3f} s, agreement before it "
                f"{agreement(res.t, res.xdot, upto=start):.1e}"
            )
        numpy_row = Row(
            "peer: plain Python/numpy RK4 loop (`peers_part2.py`, full 2N x 2N P, scipy NNLS projection)",
            d,
            seconds * scale,
            note + extra,
            agreement(res.t, res.xdot),
        )
        print(f"plain_numpy: {seconds:.2f} s for {d:g} s simulated{extra}", flush=True)

    if "pure_python" not in skip:
        d = quick["pure_python"]
        seconds, t, xdot = pure_python(d)
        scale, note = scaled(d)
        note += "; the same source, uncompiled"
        if projection_start is not None and d <= projection_start:
            note += (
                f"; the projection (first active at t = {projection_start:.3f} s) does not act in this window,"
                " so the scaled time is a lower bound"
            )
        rows.append(
            Row(
                "peer: smartgym pure-Python path (`SMARTGYM_PURE_PYTHON=1`, engine only)",
                d,
                seconds * scale,
                note,
                agreement(t, xdot),
            )
        )
        print(f"pure_python: {seconds:.2f} s for {d:g} s simulated", flush=True)

    if "scipy_solve_ivp" not in skip:
        d = quick["scipy_solve_ivp"]
        scipy_solve_ivp(plan, 0.01)  # imports scipy outside the timing
        seconds, (t, xdot) = best_of(lambda: scipy_solve_ivp(plan, d), 1)
        scale, note = scaled(d)
        note += (
            "; cannot run the engine's per-period `update` (restore_bounds, g1 sampling), so its agreement is"
            " limited once the projection is active"
        )
        if projection_start is not None:
            note += (
                f"; before the projection's first activation (t = {projection_start:.3f} s):"
                f" {agreement(t, xdot, upto=projection_start):.1e}"
            )
        rows.append(
            Row(
                "peer: scipy `solve_ivp` RK45, max_step 1 ms, on smartgym's compiled `controller.rhs`",
                d,
                seconds * scale,
                note,
                agreement(t, xdot),
            )
        )
        print(f"scipy_solve_ivp: {seconds:.2f} s for {d:g} s simulated", flush=True)

    if numpy_row is not None:
        rows.append(numpy_row)

    # -- report --------------------------------------------------------------------------------------
    load1 = os.getloadavg()
    print()
    print(
        f"{SCENARIO} with {OVERRIDES[0]}, {full:g} s simulated, RK4 at 1 ms, controller at 1 kHz. Python "
        f"{platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores; load average "
        f"{load0[0]:.2f} -> {load1[0]:.2f}."
    )
    print()
    print(
        "| implementation | wall time for 300 s simulated (s) | x smartgym warm engine "
        "| max abs(xdot - xdot_smartgym) (rad/s) | note |"
    )
    print("|---|---:|---:|---:|---|")
    for r in rows:
        err = "" if r.xdot_error is None else f"{r.xdot_error:.1e}"
        print(f"| {r.name} | {r.seconds:.4g} | {r.seconds / t_engine:.3g} | {err} | {r.note} |")
    print()

    ok = t_simulate < WARM_SIMULATE_TARGET
    print(
        f"target: warm simulate() {t_simulate:.3f} s (< {WARM_SIMULATE_TARGET:g} s): {'PASS' if ok else 'FAIL'}"
        f" (warm engine alone {t_engine:.3f} s)"
    )
    if first is not None:
        print(f"info: first run {first['total']:.1f} s, compilation included (no target for Part II)")
    if not ok:
        print(
            "GATE FAILED: the issue's speed target is missed" + (" [ignored: --no-gate]" if args.no_gate else ""),
            file=sys.stderr,
        )
        if not args.no_gate:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
