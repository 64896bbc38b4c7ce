"""Benchmark: smartgym's Part I closed loop (built-in ``crank-part1``) against independent peers.

Measures, in one run of this script:

- smartgym, first run: ``import smartgym`` + ``simulate()`` in a fresh interpreter whose numba cache
  (``NUMBA_CACHE_DIR``) is an empty temporary folder, so compilation is included; then again in a
  fresh interpreter on the now filled cache (what every later process pays);
- smartgym, warm: best of ``--repeat`` of the engine alone (``smartgym.engine.run`` on the plan of
  ``smartgym.build.build``) and of the whole ``smartgym.simulate()`` (build, run, DataFrame, summary);
- the peers of ``peers_part1.py`` (same ODE, same RK4 step, written from the paper): the hand-written
  numba loop ("the compiled limit", best of ``--repeat``, compiled beforehand), the plain numpy RK4
  loop, ``scipy.integrate.solve_ivp`` and python-control (one run each by default; ``--quick`` runs
  them for ``--quick-duration`` simulated seconds and scales the time linearly to 150 s).

Prints a Markdown table and the agreement of each peer with smartgym (max |xdot_smartgym - xdot_peer|
over the samples the peer ran). Exits 1, unless ``--no-gate``, if the issue's targets are missed: a warm
``simulate()`` under 0.06 s (2x the 0.03 s compiled limit the issue measured) and a first run under 20 s.
The ratio of the warm engine to this run's own hand-written numba loop is printed beside them: that loop
is sharper than the issue's (about 0.02 s), so the ratio is the stricter figure.

    python benchmarks/bench_part1.py            # full 150 s for every peer (a few minutes)
    python benchmarks/bench_part1.py --quick    # slow peers on 15 s, scaled to 150 s
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Row, best_of, load_module  # noqa: E402
from common import fresh_process as _fresh_process  # noqa: E402

HERE = Path(__file__).resolve().parent
GATE_FACTOR = 2.0  # the "within 2x of the compiled limit", reported against this run's peer
FIRST_RUN_TARGET = 20.0  # s, compilation included
WARM_SIMULATE_TARGET = 0.06  # s

COLD_CHILD = """
import json, time
t0 = time.perf_counter()
import smartgym
t1 = time.perf_counter()
scenario = smartgym.load_scenario(smartgym.builtin_path("crank-part1"))
result = smartgym.simulate(scenario)
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "simulate": t2 - t1, "total": t2 - t0}))
"""


def load_peers():
    return load_module("peers_part1")


def fresh_process(cache_dir: str) -> dict:
    return _fresh_process(COLD_CHILD, cache_dir)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="run the slow peers on --quick-duration, scaled")
    ap.add_argument("--quick-duration", type=float, default=15.0, help="simulated s for --quick (15)")
    ap.add_argument("--repeat", type=int, default=5, help="best of N for smartgym warm and numba (5)")
    ap.add_argument("--slow-repeat", type=int, default=1, help="best of N for the slow peers (1)")
    ap.add_argument("--no-first-run", action="store_true", help="skip the fresh-process measurements")
    ap.add_argument("--no-gate", action="store_true", help="always exit 0")
    ap.add_argument(
        "--skip", default="", help="comma-separated peers to skip: plain_numpy_rk4,scipy_solve_ivp,python_control"
    )
    args = ap.parse_args(argv)

    import smartgym
    from smartgym.build import build
    from smartgym.engine import run

    peers = load_peers()
    full = peers.DURATION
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
            f" = {first['total']:.2f} s in process, {first['wall']:.2f} s with interpreter start",
            flush=True,
        )

    # -- smartgym: warm ------------------------------------------------------------------------------
    scenario = smartgym.load_scenario(smartgym.builtin_path("crank-part1"))
    plan = build(scenario)
    if plan.duration != full:
        raise SystemExit(f"crank-part1 lasts {plan.duration} s, the peers {full} s")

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
    print(f"smartgym warm: engine {t_engine:.4f} s, simulate() {t_simulate:.4f} s", flush=True)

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
        rows.append(
            Row(
                "smartgym fresh process, numba cache filled",
                full,
                warm_cache["total"],
                "import + simulate()",
            )
        )

    # -- peers ---------------------------------------------------------------------------------------
    def agreement(t, xdot):
        n = len(t)
        if not np.allclose(t, sg_t[:n], rtol=0.0, atol=1e-9):
            raise RuntimeError("peer samples are not smartgym's")
        return float(np.max(np.abs(sg_xdot[:n] - xdot)))

    t0 = time.perf_counter()
    peers.numba_limit(0.01)
    compile_s = time.perf_counter() - t0
    t_numba, res = best_of(lambda: peers.numba_limit(full), args.repeat)
    rows.append(
        Row(
            f"peer: hand-written numba RK4 (the compiled limit, best of {args.repeat})",
            full,
            t_numba,
            f"compiled beforehand ({compile_s:.1f} s)",
            agreement(res[0], res[2]),
        )
    )
    print(f"numba limit: {t_numba:.4f} s", flush=True)

    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    slow = [
        ("plain_numpy_rk4", "peer: plain Python/numpy RK4 loop"),
        ("scipy_solve_ivp", "peer: scipy `solve_ivp` RK45, max_step 1 ms"),
        ("python_control", "peer: python-control `nlsys` + `input_output_response`"),
    ]
    duration = args.quick_duration if args.quick else full
    for key, label in slow:
        if key in skip:
            continue
        fn = peers.PEERS[key]
        try:
            fn(0.01)  # imports (scipy, control) outside the timing
        except ImportError as err:
            print(f"{key}: skipped ({err})", flush=True)
            continue
        t, res = best_of(lambda fn=fn: fn(duration), args.slow_repeat)
        scale = full / duration
        note = f"{duration:g} s simulated, time x{scale:g}" if scale != 1.0 else ""
        rows.append(Row(label, duration, t * scale, note, agreement(res[0], res[2])))
        print(f"{key}: {t:.2f} s for {duration:g} s simulated", flush=True)

    # -- report --------------------------------------------------------------------------------------
    load1 = os.getloadavg()
    print()
    print(
        f"crank-part1, {full:g} s simulated, RK4 at 1 ms, controller at 1 kHz. Python {platform.python_version()},"
        f" {platform.machine()}, {os.cpu_count()} cores; load average {load0[0]:.2f} -> {load1[0]:.2f}."
    )
    print()
    print(
        "| implementation | wall time for 150 s simulated (s) | x numba limit | x smartgym warm engine "
        "| max abs(xdot - xdot_smartgym) (rad/s) | note |"
    )
    print("|---|---:|---:|---:|---:|---|")
    for r in rows:
        err = "" if r.xdot_error is None else f"{r.xdot_error:.1e}"
        print(
            f"| {r.name} | {r.seconds:.4g} | {r.seconds / t_numba:.3g} | {r.seconds / t_engine:.3g} "
            f"| {err} | {r.note} |"
        )
    print()

    ratio = t_engine / t_numba
    print(
        f"ratio: warm engine {t_engine:.4f} s = {ratio:.2f} x this run's hand-written numba loop {t_numba:.4f} s "
        f"({'within' if ratio <= GATE_FACTOR else 'beyond'} {GATE_FACTOR:g} x)"
    )
    ok = t_simulate < WARM_SIMULATE_TARGET
    print(
        f"target: warm simulate() {t_simulate:.4f} s (< {WARM_SIMULATE_TARGET} s): "
        f"{'PASS' if t_simulate < WARM_SIMULATE_TARGET else 'FAIL'}"
    )
    if first is not None:
        ok &= first["total"] < FIRST_RUN_TARGET
        print(
            f"target: first run {first['total']:.2f} s, compilation included (< {FIRST_RUN_TARGET:g} s): "
            f"{'PASS' if first['total'] < FIRST_RUN_TARGET else 'FAIL'}"
        )
    if not ok:
        print(
            "GATE FAILED: a speed target of the issue is missed" + (" [ignored: --no-gate]" if args.no_gate else ""),
            file=sys.stderr,
        )
        if not args.no_gate:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
