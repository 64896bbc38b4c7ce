"""Running a study: every case not yet finished, on local processes (issue 17 item 3).

Each case runs in a worker as ``smartgym run`` would run its scenario; what it gives is a row
(:mod:`smartgym.studies.metrics`), written to the dataset as soon as its task ends (:mod:`smartgym.studies.dataset`).
A case that fails (a refused scenario, a divergence, a plug-in's exception) is a row with ``status = "failed"`` and
its reason, and the study goes on. A worker that dies takes its running cases with it: they are run again once, in
a new worker, and recorded as failed if they kill it again. Killed and started again, a study runs only the cases
with no row (their ids and scenario digests: a study whose file changed is refused, not mixed).

On Dask (the ``[dask]`` extra): each case is a task; a worker that dies is replaced by the cluster and its task run
again once (``distributed.scheduler.allowed-failures = 1``), then recorded as failed. The same seeds give the same
rows on every backend.

With ``[study] timeseries = true`` each case's record, thinned as ``smartgym run`` thins its timeseries.parquet,
is written beside its row (:func:`smartgym.studies.dataset.write_series`); otherwise a case's record is dropped
with its run, and only its row is kept: the memory a study holds does not grow with its size.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from smartgym.scenarios.schema import ScenarioError, fail
from smartgym.studies import dataset
from smartgym.studies.cases import Case, cases
from smartgym.studies.metrics import case_row, failed_row

#: a case is run at most this many times when its worker dies under it
ATTEMPTS = 2


def run_case(case: Case, attempts: int = 1, timeseries: bool = False) -> tuple[dict, object]:
    """Run one case: its row (``status = "ok"``, or ``"failed"`` with the reason: never raises for the case's own
    failure) and, with ``timeseries``, its record thinned as ``smartgym run`` would keep it (None otherwise, or for
    a failed case). Nothing else of the run outlives it: the full-rate record is dropped with the result."""
    t0 = time.perf_counter()
    try:
        from smartgym.build import build
        from smartgym.simulate import simulate

        scenario = case.scenario
        plan = build(scenario)
        result = simulate(scenario, plan=plan)
        row = case_row(case, result, plan.loop.user, time.perf_counter() - t0, attempts)
        if not timeseries:
            return row, None
        series = result.timeseries if result.kept is None else result.timeseries.iloc[result.kept]
        return row, series.copy()
    except ScenarioError as e:
        return failed_row(case, f"refused: {e}", attempts, time.perf_counter() - t0), None
    except Exception as e:  # a divergence, a plug-in's exception: recorded, the study goes on
        return failed_row(case, f"{type(e).__name__}: {e}", attempts, time.perf_counter() - t0), None


def _run_task(task: list[tuple[Case, int]], timeseries: bool = False) -> list[tuple[dict, object]]:
    return [run_case(case, attempts, timeseries) for case, attempts in task]


@dataclass
class Progress:
    """Cases done (with a row), failed (among them), to run in all, and the estimated seconds left."""

    done: int
    failed: int
    total: int
    eta_s: float | None


def prepare(study, out: Path) -> list[Case]:
    """Validate every case, check ``out`` (new, or holding this very study), and return the cases to run. Nothing is
    written: a bad study fails here (a ScenarioError naming its key)."""
    all_cases = list(cases(study))
    for case in all_cases:
        _ = case.scenario
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            fail("--out", f"{out} is a file", "give a folder")
        stored = out / dataset.STUDY_FILE
        if any(out.iterdir()) and not stored.is_file():
            fail("--out", f"{out} is not empty and holds no study", "give a new folder, or this study's folder")
    done = dataset.finished(out) if out.exists() else {}
    for case in all_cases:
        if case.id in done and done[case.id] not in (None, case.digest):
            fail("--out", f"{out} holds case {case.id} of another version of the study (its scenario changed)",
                 "give a new folder, or restore the study file that made it")  # fmt: skip
    if study.timeseries and done:
        stored = dataset.load(out)
        ran = stored.loc[stored["status"] == "ok", "case_id"]  # a failed case has no series, by design
        bare = sorted(i for i in ran if not dataset.series_path(out, i).is_file())
        if bare:
            fail("study.timeseries", f"{out} holds {len(bare)} finished case(s) without a time series, e.g. {bare[0]} "
                 "(run before the study kept them)", "give a new folder, or set timeseries = false")  # fmt: skip
    return [c for c in all_cases if c.id not in done]


def run_study(
    study,
    out: Path,
    workers: int = 1,
    progress: Callable[[Progress], None] | None = None,
    text: str | None = None,
    scheduler: str | None = None,
) -> Progress:
    """Run the study's missing cases into ``out`` with ``workers`` local processes (1: in this process), or on a
    Dask cluster: ``scheduler`` a running scheduler's address, or ``"local"`` for a ``LocalCluster`` of ``workers``
    single-threaded worker processes started (and closed) here."""
    out = Path(out)
    todo = prepare(study, out)
    client, cluster = _dask_client(scheduler, workers) if scheduler is not None else (None, None)
    total = len(list(cases(study)))
    out.mkdir(parents=True, exist_ok=True)
    dataset.sweep(out)  # a killed run's half-written parts
    if text is not None and not (out / dataset.RESOLVED_FILE).is_file():
        from smartgym.studies.schema import resolved_text

        for name, content in ((dataset.STUDY_FILE, text), (dataset.RESOLVED_FILE, resolved_text(text, study))):
            tmp = out / f".{name}.tmp"
            tmp.write_text(content, encoding="utf-8")
            tmp.replace(out / name)
    state = {"done": total - len(todo), "failed": 0, "t0": time.perf_counter(), "ran": 0}

    def record(outcomes: list[tuple[dict, object]]) -> None:
        rows = [row for row, _ in outcomes]
        for row, series in outcomes:  # before the row: a case with a row has its series
            if series is not None:
                dataset.write_series(out, row["case_id"], series)
        by: dict[str, list[dict]] = {}
        for r in rows:
            by.setdefault(r["controller"], []).append(r)
        for controller, part in by.items():
            dataset.write_part(out, controller, part)
        state["done"] += len(rows)
        state["ran"] += len(rows)
        state["failed"] += sum(r["status"] == "failed" for r in rows)
        if progress is not None:
            left = total - state["done"]
            rate = state["ran"] / max(time.perf_counter() - state["t0"], 1e-9)
            progress(Progress(state["done"], state["failed"], total, left / rate if rate > 0 else None))

    try:
        keep = study.timeseries
        if client is not None:
            _on_dask(todo, client, record, keep)
        elif workers <= 1:
            for case in todo:
                record([run_case(case, timeseries=keep)])
        else:
            _on_processes(todo, workers, record, keep)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    dataset.compact(out)
    return Progress(state["done"], state["failed"], total, 0.0)


#: cases in flight per worker (a process, or a Dask worker thread): enough that a worker never waits for this
#: process, few enough that a study of any size holds a bounded number of results
IN_FLIGHT = 2


def _on_processes(todo: Iterable[Case], workers: int, record: Callable[[list], None], keep: bool = False) -> None:
    """Run the cases on pools of ``workers`` processes (spawned: a clean interpreter each, numba's cache shared on
    disk), :data:`IN_FLIGHT` cases per worker in flight, so that a worker that ends a case starts the next at once
    instead of waiting while this process writes the row and sends another (measured: 1,000 crank-part2 cases on two
    workers, 306 s with one in flight, 294 s with two). A pool that breaks (a worker died) took the cases in flight
    with it, and which of them killed it is not known: each is run again alone, in a pool of its own, so that the
    one that dies again is the culprit, recorded as failed; the others finish."""
    from collections import deque

    queue = deque((case, 1) for case in todo)
    alone: deque = deque()
    while queue or alone:
        if queue:
            alone.extend((case, attempts + 1) for case, attempts in _pool_round(queue, workers, record, keep))
        else:
            for case, attempts in _pool_round(deque([alone.popleft()]), 1, record, keep):
                record([(failed_row(case, f"the worker process died while running it, alone too ({attempts} runs)",
                                    attempts), None)])  # fmt: skip


def _pool_round(queue, workers: int, record: Callable[[list], None], keep: bool) -> list[tuple[Case, int]]:
    """Run cases from ``queue`` on one pool until it is empty or the pool breaks; returns the cases that were
    running when it broke (the others stay in ``queue``)."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    lost: list[tuple[Case, int]] = []
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
        running: dict = {}
        broken = False
        while True:
            while queue and not broken and len(running) < workers * IN_FLIGHT:
                item = queue.popleft()
                try:
                    running[pool.submit(_run_task, [item], keep)] = item
                except BrokenProcessPool:
                    queue.appendleft(item)
                    broken = True
            if not running:
                return lost
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in finished:
                item = running.pop(f)
                try:
                    record(f.result())
                except BrokenProcessPool:
                    lost.append(item)
                    broken = True


#: how long to wait for a Dask scheduler before the study is refused (s)
CONNECT_TIMEOUT = 10.0


def _dask_client(scheduler: str, workers: int):
    """``(client, cluster)``: a Dask client of the scheduler at ``scheduler`` (cluster None: not ours to close), or
    of a new ``LocalCluster`` (``"local"``); a refusal naming ``--scheduler`` when Dask is not installed or the
    scheduler does not answer."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        fail("--scheduler", "Dask is not installed", "pip install 'smartgym[dask]', or run on --workers N")
    dask.config.set({"distributed.scheduler.allowed-failures": ATTEMPTS - 1})
    if scheduler == "local":
        cluster = LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                               dashboard_address=None)  # fmt: skip
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT), None
    except (OSError, TimeoutError, ValueError) as e:
        fail("--scheduler", f"no Dask scheduler answers at {scheduler!r} ({type(e).__name__}: {e})",
             "give a running scheduler's address (tcp://host:8786), or 'local'")  # fmt: skip


def _on_dask(todo: Iterable[Case], client, record: Callable[[list], None], keep: bool = False) -> None:
    """Run the cases as Dask tasks, recording each row as its task ends; a task whose worker died twice
    (``KilledWorker``) is recorded as failed. At most :data:`IN_FLIGHT` tasks per worker thread (the cluster's
    threads now, counted again as each task ends) are submitted at a time, and each is released once recorded: the
    scheduler's and the client's memory stay bounded whatever the study's size (a task's result, a row or a thinned
    series, lives until it is written)."""
    from distributed import as_completed

    pending = iter(todo)
    items: dict = {}

    def top_up() -> list:
        # the window follows the cluster: a scheduler whose workers join later (an autoscaling one) gets more
        want = IN_FLIGHT * max(1, sum(client.nthreads().values())) - len(items)
        futures = []
        for case in itertools.islice(pending, max(0, want)):
            f = client.submit(_run_task, [(case, 1)], keep, key=f"smartgym-case-{case.digest}-{case.id}", pure=False)
            items[f] = case
            futures.append(f)
        return futures

    running = as_completed(top_up())
    for f in running:
        case = items.pop(f)
        try:
            record(f.result())
        except Exception as e:  # KilledWorker: the worker died under it, twice
            record([(failed_row(case, f"the worker process died while running it ({type(e).__name__}: {e})",
                                ATTEMPTS), None)])  # fmt: skip
        f.release()
        for g in top_up():
            running.add(g)
