"""The profile store's reliability (issue 15, "Reliability"): two processes writing at once lose nothing, a process
killed in the middle of a write leaves the database consistent, and a file that is corrupt, of a newer schema or
read-only is one line, exit 2, and never overwritten (checked from the command line, byte for byte)."""

from __future__ import annotations

import itertools
import os
import random
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from click.testing import CliRunner

from smartgym.cli import cli
from smartgym.profiles import Store, schema

#: the child processes' code: they use the store's API as the CLI does
WRITER = textwrap.dedent(
    """
    import os, sys, time
    import numpy as np
    from smartgym.profiles import Store
    path, uid, tag, n, go, pause = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5], float(sys.argv[6])
    while go != "-" and not os.path.exists(go):
        time.sleep(0.001)
    with Store(path) as store:
        for k in range(n if n > 0 else 10**9):
            session = {"scenario": f"{tag}-{k}", "scenario_toml": "x" * 2000, "machine": "rotary",
                       "duration_s": float(k), "summary": {"k": k, "pad": "y" * 4000}, "simulated": True}
            sid = store.add_session(uid, session, {"basis_kind": "fourier", "basis_size": 8,
                                                   "theta": np.full(16, float(k)), "p": np.full((16, 16), float(k))})
            print(sid, k, flush=True)
            time.sleep(pause)
    """
)


def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}


def _writer(path, uid, tag, n, go="-", pause=0.0):
    return subprocess.Popen([sys.executable, "-c", WRITER, str(path), uid, tag, str(n), str(go), str(pause)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())  # fmt: skip


def test_two_processes_recording_for_the_same_user_lose_nothing(tmp_path):
    path, n = tmp_path / "p.sqlite", 150
    with Store(path) as store:
        uid = store.add_user("Both")
    go = tmp_path / "go"
    # a short pause between a writer's sessions (no person records two in the same millisecond) lets the other's
    # busy handler in: without it SQLite's backoff lets one writer take the lock for long runs of commits
    procs = [_writer(path, uid, tag, n, go, pause=0.003) for tag in ("a", "b")]
    time.sleep(0.5)  # both interpreters up and waiting: they start writing together
    go.touch()
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    with Store(path) as store:
        sessions = store.sessions(uid)
        assert len(sessions) == 2 * n
        for tag in ("a", "b"):
            assert sorted(int(s["scenario"].split("-")[1]) for s in sessions if s["scenario"][0] == tag) == list(
                range(n)
            )
        order = [s["scenario"][0] for s in sorted(sessions, key=lambda s: s["id"])]
        # the writes interleaved (a's, then b's, then a's again at least): both wrote at the same time, else the
        # test would prove nothing
        assert sum(x != y for x, y in itertools.pairwise(order)) >= 2, "".join(order)
        assert store.conn.execute("SELECT COUNT(*) FROM surfaces").fetchone()[0] == 2 * n


def test_processes_opening_a_new_file_at_once_migrate_it_once(tmp_path):
    """The migration is one immediate transaction that re-reads user_version: the second process finds it done."""
    path = tmp_path / "new.sqlite"
    code = "import sys; from smartgym.profiles import Store; s = Store(sys.argv[1]); print(s.add_user('x')); s.close()"
    procs = [subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=_env()) for _ in range(3)]  # fmt: skip
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    with Store(path) as store:
        assert len(store.users()) == 3
        assert store.conn.execute("PRAGMA user_version").fetchone()[0] == schema.VERSION


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_process_killed_while_writing_leaves_the_database_consistent(tmp_path, seed):
    """SIGKILL at a random moment of a loop of writes: integrity_check is ok, every session the child saw
    committed is there, and every session is whole (its surface with it, its arrays the values written)."""
    path = tmp_path / "p.sqlite"
    with Store(path) as store:
        uid = store.add_user("Killed")
    child = _writer(path, uid, "k", 0)
    first = child.stdout.readline()  # writing has begun
    assert first, child.stderr.read()
    time.sleep(random.Random(seed).uniform(0.05, 0.6))
    child.send_signal(signal.SIGKILL)
    out, _ = child.communicate(timeout=60)
    committed = [int(line.split()[0]) for line in (first + out).splitlines() if line.strip()]
    assert committed
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert conn.execute("PRAGMA foreign_key_check").fetchall() == []
    conn.close()
    with Store(path) as store:
        sessions = {s["id"]: s for s in store.sessions(uid)}
        assert set(committed) <= set(sessions)
        assert len(sessions) <= len(committed) + 1  # at most the one whose commit the child had no time to print
        for sid, s in sessions.items():
            k = s["summary"]["k"]
            surface = store.surface(sid)
            assert surface is not None, sid
            assert np.array_equal(surface["theta"], np.full(16, float(k)))
            assert np.array_equal(surface["p"], np.full((16, 16), float(k)))
            assert s["scenario"] == f"k-{k}" and s["duration_s"] == float(k)


def _refused(args, path, *needles):
    before = path.read_bytes()
    result = CliRunner().invoke(cli, [*args, "--db", str(path)])
    assert result.exit_code == 2, (result.output, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --db: ") and str(path) in lines[0], result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert path.read_bytes() == before
    assert not os.path.exists(f"{path}-wal")


BAD_FILE_COMMANDS = [
    ["user", "list"],
    ["user", "add", "A"],
    ["user", "show", "x"],
    ["run", "crank-part1", "--user", "x"],
]


@pytest.mark.parametrize("args", BAD_FILE_COMMANDS)
def test_a_corrupt_file_is_one_line_and_never_overwritten(tmp_path, args, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "p.sqlite"
    path.write_bytes(np.random.default_rng(7).bytes(10_000))
    _refused(args, path, "not an SQLite database", "backup")
    assert not (tmp_path / "smartgym-runs").exists()


@pytest.mark.parametrize("args", BAD_FILE_COMMANDS)
def test_a_newer_schema_is_one_line_and_never_overwritten(tmp_path, args, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "p.sqlite"
    with Store(path) as store:
        store.add_user("A")
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {schema.VERSION + 1}")
    conn.execute("PRAGMA journal_mode = DELETE")  # no -wal file left beside it
    conn.close()
    _refused(args, path, "newer smartgym", "upgrade smartgym")


@pytest.mark.parametrize("args", BAD_FILE_COMMANDS)
def test_a_read_only_file_is_one_line_and_never_overwritten(tmp_path, args, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "p.sqlite"
    with Store(path) as store:
        store.add_user("A")
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA journal_mode = DELETE")
    conn.close()
    path.chmod(0o444)
    try:
        _refused(args, path, "read-only", "chmod")
    finally:
        path.chmod(0o644)
