"""Running a study (issue 17 item 3): the rows, the backends agreeing, a failure recorded, kill and resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from smartgym.scenarios import ScenarioError
from smartgym.studies import dataset
from smartgym.studies.run import run_study
from smartgym.studies.schema import parse_study

SRC = Path(__file__).resolve().parents[1] / "src"

STUDY = """
[study]
name = "small"
seed = 11

[[controller]]
name = "damping"
scenario = "crank-part1"
set = {{ "simulation.duration" = {duration} }}

[[controller]]
name = "raises"
scenario = "raises.toml"

[population]
size = {size}

[population.parameters."user.a.cos.0"]
distribution = "uniform"
low = 15.0
high = 25.0
controllers = ["damping"]
"""

#: a Python plug-in law that raises midway (tests/test_python_plugins.py's)
LAW = """\
from smartgym.plugins import PythonController

class Law(PythonController):
    def law(self, t, x, xd, force, z):
        if t >= 0.05:
            raise ZeroDivisionError("model undefined")
        return -xd, 0.0, xd * xd, 0.0, (), ()
"""


def make(tmp_path: Path, size: int = 4, duration: float = 0.5) -> tuple[str, Path]:
    (tmp_path / "law.py").write_text(LAW)
    (tmp_path / "raises.toml").write_text(
        textwrap.dedent(f"""\
        name = "raises"
        [simulation]
        duration = 0.2
        mode = "sampled"
        [machine]
        kind = "constant_inertia"
        inertia = 1.0
        xdot0 = 1.0
        [user]
        kind = "hill"
        a = 20.0
        b = 2.0
        [controller]
        kind = "plugin"
        file = "{tmp_path / "law.py"}"
        class = "Law"
        """)
    )
    text = STUDY.format(duration=duration, size=size)
    (tmp_path / "study.toml").write_text(text)
    return text, tmp_path / "study.toml"


def comparable(df: pd.DataFrame) -> pd.DataFrame:
    """The dataset without what depends on the machine (wall time), in case order."""
    return df.drop(columns=["wall_s"]).sort_values("case_id").reset_index(drop=True)


def test_a_study_runs_every_case_and_records_the_failures(tmp_path):
    """4 users x 2 entries: the damping controller's 4 cases run (status ok, passive, their user's drawn value
    recorded, the exercise and the controller's own figures as columns, no NaN anywhere); the plug-in that raises
    at t = 0.05 s fails its 4 cases, each recorded with the reason, and the study goes on."""
    text, path = make(tmp_path)
    study = parse_study(text, tmp_path)
    final = run_study(study, tmp_path / "out", text=text)
    df = dataset.load(tmp_path / "out")
    assert (final.done, final.failed, final.total) == (8, 4, 8)
    ok, failed = df[df.status == "ok"], df[df.status == "failed"]
    assert set(ok.controller) == {"damping"} and len(ok) == 4 and set(failed.controller) == {"raises"}
    assert failed.reason.str.contains("ZeroDivisionError").all() and failed.reason.str.contains("t = 0.05").all()
    assert ok.passive.all() and (ok.passivity_margin_J > 0).all() and (ok.mean_power_W > 0).all()
    assert ok["p.user.a.cos.0"].between(15.0, 25.0).all() and ok["s.passivity.margin"].notna().all()
    # no NaN in the files (the loaded frame's nullable dtypes would hide one as a missing value): every float
    # column of every part, read by pyarrow itself
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    floats = {}
    for part in (tmp_path / "out" / "results").rglob("*.parquet"):
        table = pq.read_table(part)
        floats[part.parent.name] = [n for n, t in zip(table.column_names, table.schema.types, strict=True)
                                    if pa.types.is_floating(t)]  # fmt: skip
        assert not any(pc.any(pc.is_nan(table[n])).as_py() for n in floats[part.parent.name]), part
    assert len(floats["controller=damping"]) > 10
    assert (tmp_path / "out" / "study.toml").read_text() == text
    # compacted: one part per controller, so that any Parquet reader of the folder sees every row, one schema each
    assert sorted(len(list(p.glob("part-*.parquet"))) for p in (tmp_path / "out" / "results").iterdir()) == [1, 1]
    raw = pd.read_parquet(tmp_path / "out" / "results")
    assert len(raw) == 8 and set(raw.controller.astype(str)) == {"damping", "raises"}


def test_kept_time_series_are_those_smartgym_run_writes(tmp_path):
    """``[study] timeseries = true``: each finished case has its series, the rows and values of the
    timeseries.parquet that ``smartgym run`` writes for the case's scenario (61 s: past the full-rate span, so
    thinned to the auto rate outside events), with its case_id; a failed case has none; a resumed study adds none
    twice."""
    from smartgym.results.save import save_result
    from smartgym.simulate import simulate
    from smartgym.studies.cases import cases

    text, _ = make(tmp_path, size=2, duration=61.0)
    text = text.replace("seed = 11\n", "seed = 11\ntimeseries = true\n")
    study = parse_study(text, tmp_path)
    run_study(study, tmp_path / "out", text=text)
    run_study(study, tmp_path / "out", text=text)  # nothing left to run: nothing written again
    every = dataset.load_series(tmp_path / "out")
    assert set(every.controller) == {"damping"} and every.case_id.nunique() == 2
    for case in cases(study):
        if case.controller.name != "damping":
            with pytest.raises(FileNotFoundError, match="no time series"):
                dataset.load_series(tmp_path / "out", case.id)
            continue
        kept = dataset.load_series(tmp_path / "out", case.id)
        folder = save_result(simulate(case.scenario), tmp_path / case.id.replace("/", "-"))
        alone = pd.read_parquet(folder / "timeseries.parquet")
        assert len(alone) < 61_000 / 5  # thinned
        assert (kept.case_id == case.id).all()
        pd.testing.assert_frame_equal(kept.drop(columns="case_id"), alone)
        pd.testing.assert_frame_equal(every[every.case_id == case.id].drop(columns=["case_id", "controller"])
                                      .reset_index(drop=True), alone)  # fmt: skip


def test_a_study_resumed_with_time_series_on_a_folder_run_without_them_is_refused(tmp_path):
    """Run without time series, then the same study asking for them on the same folder: the finished cases have
    none, and "a case with a row has its series" would not hold; refused naming study.timeseries, nothing run."""
    text, _ = make(tmp_path, size=1)
    run_study(parse_study(text, tmp_path), tmp_path / "out", text=text)
    parts = sorted((tmp_path / "out").rglob("*.parquet"))
    with_series = text.replace("seed = 11\n", "seed = 11\ntimeseries = true\n")
    with pytest.raises(ScenarioError) as e:
        run_study(parse_study(with_series, tmp_path), tmp_path / "out", text=with_series)
    assert e.value.key == "study.timeseries" and sorted((tmp_path / "out").rglob("*.parquet")) == parts


def test_the_process_backend_gives_the_dataset_of_the_inline_one(tmp_path):
    """Two spawned worker processes and this process run the same cases with the same seeds: the same rows, bit
    for bit (the wall time aside)."""
    text, _ = make(tmp_path)
    study = parse_study(text, tmp_path)
    run_study(study, tmp_path / "inline", workers=1, text=text)
    run_study(study, tmp_path / "procs", workers=2, text=text)
    a, b = (comparable(dataset.load(tmp_path / d)) for d in ("inline", "procs"))
    pd.testing.assert_frame_equal(a, b)


def test_a_study_started_again_removes_the_parts_a_kill_left_half_written(tmp_path):
    """A kill during a write leaves the part's (or a series') temporary file, never renamed into place: the study
    started again on the folder removes it before it writes, and the dataset is the finished cases."""
    text, path = make(tmp_path, size=2)
    out = tmp_path / "out"
    study = parse_study(text, tmp_path)
    run_study(study, out, text=text)
    stale = [out / dataset.RESULTS / "controller=damping" / ".part-0123456789ab.parquet.tmp",
             out / dataset.SERIES / "controller=damping" / ".u00000-r00.parquet.tmp"]  # fmt: skip
    for p in stale:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"PAR1 half")
    final = run_study(study, out, text=text)
    assert final.done == final.total and not any(p.exists() for p in stale)
    assert dataset.load(out)["case_id"].is_unique


def test_killed_and_started_again_it_runs_only_the_missing_cases(tmp_path):
    """A study of 12 cases in a process killed (SIGKILL) once some cases are written; started again, it runs only
    the others: every case once, none twice in the parts, and the cases finished before the kill unchanged."""
    text, path = make(tmp_path, size=6, duration=2.0)
    out = tmp_path / "out"
    code = (f"import sys; sys.path.insert(0, {str(SRC)!r}); from pathlib import Path; "
            "from smartgym.studies.schema import load_study; from smartgym.studies.run import run_study; "
            f"run_study(load_study({str(path)!r}), Path({str(out)!r}), text=open({str(path)!r}).read())")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and len(list(out.glob("results/*/part-*.parquet"))) < 3:
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = dataset.load(out)
    assert 0 < len(before) < 12, "the kill came before any case or after the last: nothing to resume"
    study = parse_study(text, tmp_path)
    final = run_study(study, out, text=text)
    after = dataset.load(out)
    raw = [pd.read_parquet(p) for p in out.glob("results/*/part-*.parquet")]
    ids = pd.concat(raw)["case_id"]
    assert final.done == final.total == 12 and len(after) == 12 and ids.is_unique
    kept = after.set_index("case_id").loc[before.case_id]
    pd.testing.assert_frame_equal(kept.reset_index(), before.reset_index(drop=True)[kept.reset_index().columns],
                                  check_like=True)  # fmt: skip
    assert not list(out.glob("results/*/.*.tmp"))


def test_another_study_in_the_same_folder_is_refused(tmp_path):
    """The folder holds the rows of this study; a study whose scenarios changed would mix two studies."""
    text, _ = make(tmp_path, size=2)
    run_study(parse_study(text, tmp_path), tmp_path / "out", text=text)
    changed = text.replace("high = 25.0", "high = 26.0")
    with pytest.raises(ScenarioError) as e:
        run_study(parse_study(changed, tmp_path), tmp_path / "out", text=changed)
    assert e.value.key == "--out" and "another version" in str(e.value)


def test_the_command_line_runs_a_study_and_refuses_a_bad_one(tmp_path):
    """`smartgym study STUDY --out DIR`: exit 0 and its count on stdout; a bad study file: one line naming the key,
    exit 2, no traceback and nothing written."""
    from click.testing import CliRunner

    from smartgym.cli import cli

    text, path = make(tmp_path, size=2)
    ok = CliRunner().invoke(cli, ["study", str(path), "--out", str(tmp_path / "out")])
    assert ok.exit_code == 0, ok.output
    assert "4/4 cases" in ok.stdout and "2 failed" in ok.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("low = 15.0", "low = 30.0"))
    refused = CliRunner().invoke(cli, ["study", str(bad), "--out", str(tmp_path / "other")])
    lines = refused.output.strip().splitlines()
    assert refused.exit_code == 2 and len(lines) == 1 and "Traceback" not in refused.output
    assert lines[0].startswith('error: population.parameters."user.a.cos.0".high: ')
    assert not (tmp_path / "other").exists()


def test_a_dask_cluster_gives_the_dataset_of_the_inline_backend(tmp_path):
    """A two-worker LocalCluster, started and closed by the study: the same rows as this process's, bit for bit
    (the wall time aside)."""
    text, _ = make(tmp_path)
    study = parse_study(text, tmp_path)
    run_study(study, tmp_path / "inline", workers=1, text=text)
    run_study(study, tmp_path / "dask", workers=2, text=text, scheduler="local")
    a, b = (comparable(dataset.load(tmp_path / d)) for d in ("inline", "dask"))
    pd.testing.assert_frame_equal(a, b)


def test_an_unreachable_scheduler_is_refused_and_nothing_is_written(tmp_path):
    text, _ = make(tmp_path, size=2)
    with pytest.raises(ScenarioError) as e:
        run_study(parse_study(text, tmp_path), tmp_path / "out", text=text, scheduler="tcp://127.0.0.1:9")
    assert e.value.key == "--scheduler" and not (tmp_path / "out").exists()


#: a law that kills its process outright at t = 0.05 s (a segfault in a plug-in, the OOM killer)
DIES = """\
import os
from smartgym.plugins import PythonController

class Law(PythonController):
    def law(self, t, x, xd, force, z):
        if t >= 0.05:
            os._exit(3)
        return -xd, 0.0, xd * xd, 0.0, (), ()
"""


@pytest.mark.parametrize("backend", ["processes", "dask"])
def test_a_worker_that_dies_is_retried_once_then_recorded_as_failed(tmp_path, backend):
    """The plug-in's process dies under its case: the case is run once more in a new worker, dies again, and is
    recorded as failed with that reason; the other cases finish, the study goes on."""
    text, _ = make(tmp_path, size=1)
    (tmp_path / "law.py").write_text(DIES)
    study = parse_study(text, tmp_path)
    final = run_study(study, tmp_path / "out", workers=2, text=text, scheduler="local" if backend == "dask" else None)
    df = dataset.load(tmp_path / "out").set_index("controller")
    assert final.done == final.total == 2 and final.failed == 1
    assert df.loc["damping", "status"] == "ok"
    assert df.loc["raises", "status"] == "failed" and "worker process died" in df.loc["raises", "reason"]


def test_on_dask_the_study_keeps_a_bounded_window_of_tasks(tmp_path):
    """On a scheduler of one worker thread, the study never has more than IN_FLIGHT tasks per thread on the
    scheduler (one more while a released one is being forgotten), whatever the study's size: its results, rows or
    thinned series, live until they are written, not until the study ends. All 12 cases still finish."""
    from distributed import Client, LocalCluster

    from smartgym.studies.run import IN_FLIGHT

    text, _ = make(tmp_path, size=6)
    study = parse_study(text, tmp_path)
    seen = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as watcher:

            def count(progress):
                seen.append(watcher.run_on_scheduler(
                    lambda dask_scheduler: sum(str(k).startswith("smartgym-case-") for k in dask_scheduler.tasks)))  # fmt: skip

            final = run_study(study, tmp_path / "out", text=text, scheduler=cluster.scheduler_address, progress=count)
    assert final.done == final.total == 12 and len(seen) == 12
    assert max(seen) <= IN_FLIGHT + 1 and max(seen) >= 1
