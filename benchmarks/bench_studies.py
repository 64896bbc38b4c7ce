"""Studies at scale (issue 17 item 4): 1,000 virtual users x a 300 s crank-part2 session, end to end; the study
layer's overhead against the runs' own time; Dask's efficiency from one worker to two; the memory a study holds.

    python benchmarks/bench_studies.py                 # everything, 1,000 users per population (about 25 min)
    python benchmarks/bench_studies.py --users 100     # the end-to-end runs on 100 users, extrapolated to 1,000
    python benchmarks/bench_studies.py --parts overhead,dask --no-gate

- **end to end** (``--parts e2e``): ``smartgym study STUDY --out DIR --workers 2`` in a fresh process, the real
  command, for each population (``--populations``): its wall time (spawning the workers, loading the compiled loop,
  every case, the Parquet parts, the compaction), the cases' own mean wall time, and the largest resident memory of
  the command and of its workers, for ``--users`` users and for a tenth of them (bounded memory: the same).
- **overhead** (``--parts overhead``): in this process, ``--overhead-cases`` cases run bare (``simulate`` on each
  case's scenario, nothing kept) and as an inline study (``run_study(workers=1)``: validation, the row, the power
  gap, the Parquet parts, the compaction), alternating, ``--rounds`` times; the overhead is the study's time over
  the bare runs', minus 1 (process CPU time and wall time).
- **dask** (``--parts dask``): a ``LocalCluster`` of one single-threaded worker, then of two, each warmed by one case
  (the compiled loop loaded), then ``run_study`` on ``--dask-cases`` cases through the cluster's address; the
  efficiency is ``T1 / (2 T2)``. The clusters' start is reported apart.

The populations: ``inside``, users within the bounds crank-part2 declares (Part II Assumption 1, a(x) >= 28 N m and
3 <= b(x) <= 4.4 N m s/rad everywhere: a0 in U[35, 45] N m, b0 in U[3.3, 4.1] N m s/rad with crank-part2's
harmonics); ``around``, +-15% around crank-part2's user (a0 in U[31, 41], b0 in U[3.4, 4.6]), where about half the
users are weaker or steeper than those bounds somewhere on the circle: their estimates pin on the bounds and the
projection runs at every step (docs/self-optimizing.md), which costs about 3x a session.

The gate (exit 1 unless ``--no-gate``): 1,000 users within 300 s on the ``inside`` population (measured, or
extrapolated from ``--users`` by the cases' rate once the workers are up), overhead below 5%, Dask efficiency at
least 90%.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
sys.path.insert(0, str(SRC))

POPULATIONS = {
    "inside": ("uniform", 35.0, 45.0, "uniform", 3.3, 4.1),
    "around": ("uniform", 31.0, 41.0, "uniform", 3.4, 4.6),
}

TARGET_S = 300.0
TARGET_USERS = 1000
OVERHEAD_MAX = 0.05
EFFICIENCY_MIN = 0.90


def study_text(population: str, users: int, seed: int = 1) -> str:
    da, alo, ahi, db, blo, bhi = POPULATIONS[population]
    return f"""
[study]
name = "bench-{population}"
seed = {seed}

[[controller]]
name = "part2"
scenario = "crank-part2"

[population]
size = {users}
sampler = "lhs"

[population.parameters."user.a.cos.0"]
distribution = "{da}"
low = {alo}
high = {ahi}

[population.parameters."user.b.cos.0"]
distribution = "{db}"
low = {blo}
high = {bhi}
"""


def outside_share(df) -> float:
    """The share of users outside crank-part2's bounds somewhere on the circle: a(x) = a0 + 6 cos x + 3 sin x has
    its least value a0 - sqrt(45), b(x) = b0 + 0.3 cos x spans b0 -+ 0.3 (the scenario's harmonics)."""
    a0, b0 = df["p.user.a.cos.0"].to_numpy(float), df["p.user.b.cos.0"].to_numpy(float)
    return float(((a0 - 45.0**0.5 < 28.0) | (b0 + 0.3 > 4.4) | (b0 - 0.3 < 3.0)).mean())


def load() -> str:
    return "/".join(f"{v:.1f}" for v in os.getloadavg())


def end_to_end(population: str, users: int, workers: int) -> dict:
    """``smartgym study`` in a fresh process: its wall time, the cases', and the largest memory (KiB)."""
    from smartgym.studies import dataset

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "study.toml"
        path.write_text(study_text(population, users))
        out = Path(tmp) / "out"
        load0 = load()
        cmd = [sys.executable, "-m", "smartgym", "study", str(path), "--out", str(out), "--workers", str(workers)]
        env = dict(os.environ, PYTHONPATH=str(SRC))
        env.pop("SMARTGYM_PURE_PYTHON", None)
        # a fresh wrapper per run, so that its children's peak memory is this run's (the command and its workers):
        # this process's own RUSAGE_CHILDREN keeps the largest child it ever had
        wrapper = ("import json, resource, subprocess, sys, time; t0 = time.perf_counter(); "
                   "p = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
                   "r = resource.getrusage(resource.RUSAGE_CHILDREN); sys.stderr.write(p.stderr); "
                   "print(json.dumps({'rc': p.returncode, 'wall': time.perf_counter() - t0, 'rss_kib': r.ru_maxrss, "
                   "'cpu': r.ru_utime + r.ru_stime}))")  # fmt: skip
        proc = subprocess.run([sys.executable, "-c", wrapper, *cmd], env=env, capture_output=True, text=True)
        measured = json.loads(proc.stdout.strip().splitlines()[-1]) if proc.stdout.strip() else {"rc": -1}
        if proc.returncode != 0 or measured["rc"] != 0:
            raise RuntimeError(f"smartgym study failed:\n{proc.stderr[-3000:]}")
        wall = measured["wall"]
        df = dataset.load(out)
        ok = df[df.status == "ok"]
        case_s = float(ok.wall_s.mean())
        first = df.sort_values("wall_s").wall_s.to_numpy(float)
        return {
            "population": population,
            "users": users,
            "workers": workers,
            "wall_s": wall,
            "ok": int(len(ok)),
            "failed": int((df.status == "failed").sum()),
            "case_mean_s": case_s,
            "case_median_s": float(ok.wall_s.median()),
            "case_max_s": float(first[-1]),
            "outside_bounds_share": outside_share(ok),
            "max_rss_MiB": measured["rss_kib"] / 1024.0,
            "cpu_s": measured["cpu"],
            "load": f"{load0} -> {load()}",
        }


def overhead(cases_n: int, rounds: int) -> dict:
    """Bare runs against the inline study of the same cases, alternating, in this process."""
    from smartgym.simulate import simulate
    from smartgym.studies.cases import cases
    from smartgym.studies.run import run_study
    from smartgym.studies.schema import parse_study

    study = parse_study(study_text("inside", cases_n))
    simulate(next(cases(study)).scenario)  # the compiled loop loaded
    bare, inline = [], []
    for r in range(rounds):
        for which in ("bare", "study") if r % 2 == 0 else ("study", "bare"):
            c0, t0 = time.process_time(), time.perf_counter()
            if which == "bare":
                for case in cases(parse_study(study_text("inside", cases_n))):
                    simulate(case.scenario)
                bare.append((time.process_time() - c0, time.perf_counter() - t0))
            else:
                with tempfile.TemporaryDirectory() as tmp:
                    run_study(parse_study(study_text("inside", cases_n)), Path(tmp) / "out")
                inline.append((time.process_time() - c0, time.perf_counter() - t0))
    cpu_b, cpu_s = min(b[0] for b in bare), min(s[0] for s in inline)
    wall_b, wall_s = min(b[1] for b in bare), min(s[1] for s in inline)
    return {
        "cases": cases_n,
        "rounds": rounds,
        "bare_cpu_s": cpu_b,
        "study_cpu_s": cpu_s,
        "overhead_cpu": cpu_s / cpu_b - 1.0,
        "bare_wall_s": wall_b,
        "study_wall_s": wall_s,
        "overhead_wall": wall_s / wall_b - 1.0,
        "per_round_cpu": [s[0] / b[0] - 1.0 for b, s in zip(bare, inline, strict=True)],
        "load": load(),
    }


def dask_efficiency(cases_n: int) -> dict:
    """The same cases on a warmed LocalCluster of one worker, then of two."""
    from distributed import Client, LocalCluster

    from smartgym.studies.cases import cases
    from smartgym.studies.run import run_case, run_study
    from smartgym.studies.schema import parse_study

    study = parse_study(study_text("inside", cases_n))
    warm = next(cases(study))
    out: dict = {"cases": cases_n}
    for n in (1, 2):
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        client.wait_for_workers(n)
        client.run(lambda c=warm: run_case(c))  # every worker loads the compiled loop once
        out[f"start_{n}_s"] = time.perf_counter() - t0
        load0 = load()
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_study(study, Path(tmp) / "out", scheduler=cluster.scheduler_address)
            out[f"T{n}_s"] = time.perf_counter() - t0
        out[f"load_{n}"] = f"{load0} -> {load()}"
        client.close()
        cluster.close()
    out["efficiency"] = out["T1_s"] / (2.0 * out["T2_s"])
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--parts", default="e2e,overhead,dask")
    p.add_argument("--populations", default="inside,around")
    p.add_argument("--users", type=int, default=TARGET_USERS)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--overhead-cases", type=int, default=12)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--dask-cases", type=int, default=24)
    p.add_argument("--no-gate", action="store_true")
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args()
    parts = set(args.parts.split(","))
    results: dict = {"load_at_start": load(), "cpus": os.cpu_count()}
    failed = []
    if "e2e" in parts:
        results["e2e"] = []
        for pop in args.populations.split(","):
            for users in sorted({max(args.workers, args.users // 10), args.users}):
                r = end_to_end(pop, users, args.workers)
                # the rate once the workers are up: the extra users at the rate of the difference of two runs
                results["e2e"].append(r)
                print(json.dumps(r), flush=True)
            small, big = results["e2e"][-2], results["e2e"][-1]
            rate = (big["wall_s"] - small["wall_s"]) / max(1, big["users"] - small["users"])
            est = big["wall_s"] + rate * (TARGET_USERS - big["users"])
            big["estimated_1000_s"] = est
            print(f"{pop}: {big['users']} users in {big['wall_s']:.0f} s; 1,000 users: {est:.0f} s "
                  f"(target {TARGET_S:.0f} s); memory {small['max_rss_MiB']:.0f} MiB at {small['users']} users, "
                  f"{big['max_rss_MiB']:.0f} MiB at {big['users']}", flush=True)  # fmt: skip
            if pop == "inside" and est > TARGET_S:
                failed.append(f"1,000 inside users in {est:.0f} s > {TARGET_S:.0f} s")
    if "overhead" in parts:
        r = results["overhead"] = overhead(args.overhead_cases, args.rounds)
        print(json.dumps(r), flush=True)
        print(f"overhead of the study layer: {100 * r['overhead_cpu']:.1f}% CPU, {100 * r['overhead_wall']:.1f}% wall "
              f"(target < {100 * OVERHEAD_MAX:.0f}%)", flush=True)  # fmt: skip
        if r["overhead_cpu"] >= OVERHEAD_MAX:
            failed.append(f"overhead {100 * r['overhead_cpu']:.1f}%")
    if "dask" in parts:
        r = results["dask"] = dask_efficiency(args.dask_cases)
        print(json.dumps(r), flush=True)
        print(f"Dask: {r['T1_s']:.1f} s on one worker, {r['T2_s']:.1f} s on two: efficiency "
              f"{100 * r['efficiency']:.0f}% (target >= {100 * EFFICIENCY_MIN:.0f}%)", flush=True)  # fmt: skip
        if r["efficiency"] < EFFICIENCY_MIN:
            failed.append(f"Dask efficiency {100 * r['efficiency']:.0f}%")
    results["load_at_end"] = load()
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    if failed:
        print("GATE FAILED: " + "; ".join(failed))
        return 0 if args.no_gate else 1
    print("gate passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
