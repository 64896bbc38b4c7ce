"""Benchmark: ``smartgym session``'s loop against a drive emulator in another process (issue 14's targets).

For each case, the CiA 402 emulator runs in its own process (``python -m smartgym.hardware.emulator``, with
``--realtime``) on ``udp_multicast`` (the loopback interface), and this process runs
:func:`smartgym.hardware.session.run_session` on it (``realtime=True``: SCHED_FIFO and mlockall when granted).
Reported per case: the record's ``timing`` (period p99, jitter p99 = p99 of |period - 1/rate|, deadline misses),
the periods whose TPDOs came late, what realtime was granted, the load average before and after, and the velocity's
RMS difference (relative to its RMS) from the offline sampled loop of the same scenario at the same rate (a
:class:`smartgym.Runtime` closed on a :class:`smartgym.VirtualMachine` in-process, which reproduces ``simulate()``
in the sampled mode bit for bit), started where the session started (the emulator's plant ran the bring-up's
periods at zero torque first).

The issue's targets: 500 Hz for 60 s with jitter p99 <= 100 us and no deadline miss; 1 kHz reported; the velocity
within 1% RMS of the offline loop for PVFC / dynamic damping (crank-part1) and RISE (kapadia-sec6 through the force
channel, TPDO3).

    python benchmarks/bench_session.py [--cases all|500|1k|agreement] [--duration 60]
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
from pathlib import Path

import numpy as np

import smartgym

SRC = Path(smartgym.__file__).resolve().parent.parent
DRIVE = ('[drive]\nprotocol = "cia402"\nnode_id = 9\ncounts_per_revolution = 4096\ngear_ratio = 10.0\n'
         'rated_torque = 200.0\nheartbeat_period = 0.05\nforce_sensor = "{force}"\n')  # fmt: skip


def emulator(scenario: Path, channel: str, overrides):
    """The emulated drive in its own process (:func:`smartgym.hardware.emulator.launched`), realtime if granted."""
    from smartgym.hardware.emulator import launched

    args = [str(scenario), "--bus", "udp_multicast", "--channel", channel, "--watchdog", "0.5", "--duration", "900",
            "--realtime", *[a for o in overrides for a in ("--set", o)]]  # fmt: skip
    return launched(args, ready_within=300.0, path=[SRC])


def offline_velocity(scenario: Path, overrides, record, rad_per_count: float) -> np.ndarray:
    runtime = smartgym.Runtime.from_scenario(scenario, overrides)
    plant = smartgym.VirtualMachine.from_scenario(scenario, overrides)
    _t, x, xd, f = plant.reset()
    while abs(x - record.x[0]) > 2 * rad_per_count and plant.t < 2.0:
        _t, x, xd, f = plant.advance(0.0)
    v = np.empty(len(record.t))
    for k in range(len(record.t)):
        v[k] = xd
        _t, x, xd, f = plant.advance(runtime.step(k / record.rate, x, xd, f))
    return v


def case(name: str, builtin: str, force: str, rate: float, duration: float, tmp: Path) -> dict:
    from smartgym.hardware.bus import open_bus
    from smartgym.hardware.drive import CiA402Drive
    from smartgym.hardware.session import run_session
    from smartgym.hardware.units import DriveSettings
    from smartgym.scenarios import load_scenario

    path = tmp / f"{builtin}-{force}.toml"
    path.write_text(Path(smartgym.builtin_path(builtin)).read_text() + "\n" + DRIVE.format(force=force))
    overrides = [f"simulation.control_rate={rate}", f"simulation.duration={duration + 10.0}",
                 'simulation.mode="sampled"']  # fmt: skip
    settings = DriveSettings.from_scenario(load_scenario(path))
    channel = f"239.74.163.2:{random.randrange(20000, 60000)}"
    runtime = smartgym.Runtime.from_scenario(path, overrides)
    load_before = os.getloadavg()
    with emulator(path, channel, overrides):
        drive = CiA402Drive(open_bus("udp_multicast", channel), settings, timeout=2.0, silence_limit=50)
        record = run_session(runtime, drive, rate=rate, duration=duration, realtime=True, miss_limit=10**9)
    out = {"case": name, "ended": record.ended, **record.timing, "periods": len(record.t),
           "late_periods": int((~record.fresh).sum()), "realtime": record.realtime,
           "load_before": load_before, "load_after": os.getloadavg()}  # fmt: skip
    v = offline_velocity(path, overrides, record, settings.rad_per_count)
    out["velocity_rms_difference"] = float(np.sqrt(np.mean((record.xdot - v) ** 2)) / np.sqrt(np.mean(v**2)))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default="all", choices=("all", "500", "1k", "agreement"))
    p.add_argument("--duration", type=float, default=60.0, help="s of the 500 Hz and 1 kHz cases")
    args = p.parse_args()
    cases = []
    if args.cases in ("all", "500"):
        cases.append(("500 Hz, dynamic damping", "crank-part1", "absent", 500.0, args.duration))
    if args.cases in ("all", "1k"):
        cases.append(("1 kHz, dynamic damping", "crank-part1", "absent", 1000.0, args.duration))
    if args.cases in ("all", "agreement"):
        cases.append(("250 Hz, PVFC / dynamic damping, 10 s", "crank-part1", "absent", 250.0, 10.0))
        cases.append(("250 Hz, RISE through TPDO3, 10 s", "kapadia-sec6", "tpdo", 250.0, 10.0))
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        for c in cases:
            r = case(*c, Path(tmp))
            print(
                f"{r['case']}: {r['periods']} periods ({r['ended']}), period p99 {r['period_p99_us']:.1f} us, "
                f"jitter p99 {r['jitter_p99_us']:.1f} us, {r['deadline_misses']} deadline misses, "
                f"{r['late_periods']} late periods, velocity vs offline {r['velocity_rms_difference']:.2e} RMS; "
                f"realtime {r['realtime']}; load {r['load_before'][0]:.1f} -> {r['load_after'][0]:.1f}"
            )


if __name__ == "__main__":
    main()
