"""The profile store (issue 15 item 1): its schema, the migrations from every earlier version, the ids, the
default path, erasure, and the files it refuses (corrupt, newer, read-only) left byte for byte as they were."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from smartgym.profiles import Store, StoreError, UnknownUser, default_path, new_user_id, resolve_path, schema
from smartgym.profiles.store import ID_ALPHABET

SESSION = {
    "scenario": "crank-part2",
    "scenario_toml": 'name = "crank-part2"\n',
    "machine": "rotary",
    "controller": "self_optimizing",
    "started": "2026-12-17T14:00:00+00:00",
    "duration_s": 2.0,
    "summary": {"headline": [{"label": "training", "value": 1.5, "unit": "s"}]},
    "folder": "/tmp/run",
    "simulated": True,
}


def _build_at(path, version: int) -> None:
    """A database at ``version``, made by the migrations up to it, with one row in each table it has."""
    conn = sqlite3.connect(path, isolation_level=None)
    schema.migrate(conn, upto=version)
    conn.execute("INSERT INTO users VALUES ('abc', 'Ada', 'n', '2026-01-01T00:00:00+00:00')")
    conn.execute(
        "INSERT INTO sessions (user_id, scenario, scenario_toml, scenario_sha256, machine, controller, started, "
        "duration_s, summary_json, folder, simulated) VALUES ('abc', 's', 't', 'h', 'rotary', NULL, "
        "'2026-01-01T00:00:00+00:00', 1.5, '{}', NULL, 1)"
    )
    conn.execute(
        "INSERT INTO surfaces VALUES (1, 'fourier', 2, ?, '[4]', NULL, NULL, '2026-01-01T00:00:00+00:00', 1.0)",
        (np.arange(4.0).tobytes(),),
    )
    conn.close()


@pytest.mark.parametrize("version", range(1, schema.VERSION))
def test_every_earlier_version_migrates_to_the_latest_with_its_data(tmp_path, version):
    path = tmp_path / "p.sqlite"
    _build_at(path, version)
    with Store(path) as store:
        assert store.conn.execute("PRAGMA user_version").fetchone()[0] == schema.VERSION
        assert store.user("abc")["name"] == "Ada"
        (s,) = store.sessions("abc")
        assert s["duration_s"] == 1.5
        assert store.surface(s["id"])["theta"].tolist() == [0.0, 1.0, 2.0, 3.0]
        assert store.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    fresh = tmp_path / "fresh.sqlite"
    Store(fresh).close()

    def ddl(p):
        c = sqlite3.connect(p)
        try:
            return sorted(c.execute("SELECT type, name, sql FROM sqlite_master").fetchall())
        finally:
            c.close()

    assert ddl(path) == ddl(fresh)  # migrated and new databases have the same schema


def test_there_is_more_than_one_version():
    """The mechanism is exercised: v2 (the index) migrates v1's files."""
    assert schema.VERSION >= 2


def test_the_store_runs_in_wal_with_foreign_keys(tmp_path):
    with Store(tmp_path / "p.sqlite") as store:
        assert store.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert store.conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
        assert store.conn.execute("PRAGMA busy_timeout").fetchone()[0] > 0


def test_ids_are_random_and_not_from_the_name(tmp_path):
    with Store(tmp_path / "p.sqlite") as store:
        ids = [store.add_user("Ada Lovelace") for _ in range(50)]
    assert len(set(ids)) == 50
    for uid in ids:
        assert len(uid) == 10 and set(uid) <= set(ID_ALPHABET)
    assert new_user_id() != new_user_id()


def test_sessions_and_surfaces_round_trip(tmp_path):
    theta = np.linspace(-1, 1, 6)
    p = np.arange(36.0).reshape(6, 6)
    with Store(tmp_path / "p.sqlite") as store:
        uid = store.add_user("Ada")
        sid = store.add_session(uid, SESSION, {"basis_kind": "fourier", "basis_size": 3, "theta": theta, "p": p,
                                               "identified_t_s": 2.0})  # fmt: skip
        got = store.surface(sid)
        assert np.array_equal(got["theta"], theta) and np.array_equal(got["p"], p)
        assert got["p"].dtype == np.float64 and got["p"].shape == (6, 6)
        (row,) = store.users()
        assert row["sessions"] == 1 and row["last_session"] == SESSION["started"]
        exported = store.export(uid)
        assert exported["sessions"][0]["surface"]["p"][1][2] == 8.0
        assert exported["sessions"][0]["summary"] == SESSION["summary"]


def test_a_session_of_an_unknown_user_is_refused_and_writes_nothing(tmp_path):
    with Store(tmp_path / "p.sqlite") as store:
        with pytest.raises(UnknownUser, match="no user"):
            store.add_session("nobody", SESSION)
        assert store.conn.execute("SELECT COUNT(*) FROM sessions").fetchone()[0] == 0


def test_erasure_leaves_no_row_and_no_trace_of_the_name(tmp_path):
    """Every table is checked; the name "Zebulon Quartermaine" is searched in the bytes of the database and its
    write-ahead log (secure_delete zeroes the deleted cells; the log is checkpointed and truncated)."""
    path = tmp_path / "p.sqlite"
    name = "Zebulon Quartermaine"
    with Store(path) as store:
        other = store.add_user("Other Person")
        uid = store.add_user(name, notes=f"notes about {name}")
        for _ in range(3):
            sid = store.add_session(
                uid,
                SESSION | {"summary": {"who": name}},
                {"basis_kind": "fourier", "basis_size": 1, "theta": np.ones(2), "p": np.eye(2)},
            )
        store.conn.execute("INSERT INTO fatigue (session_id, model) VALUES (?, 'x')", (sid,))
        store.add_session(other, SESSION)
        counts = store.remove_user(uid)
        assert counts == {"users": 1, "sessions": 3, "surfaces": 3, "fatigue": 1}
        c = store.conn
        assert c.execute("SELECT COUNT(*) FROM users WHERE id = ?", (uid,)).fetchone()[0] == 0
        assert c.execute("SELECT COUNT(*) FROM sessions WHERE user_id = ?", (uid,)).fetchone()[0] == 0
        for table in ("surfaces", "fatigue"):
            orphans = c.execute(f"SELECT COUNT(*) FROM {table} WHERE session_id NOT IN (SELECT id FROM sessions)")
            assert orphans.fetchone()[0] == 0, table
        assert [t for (t,) in c.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                if t != "sqlite_sequence"] == list(schema.TABLES)  # fmt: skip
        assert store.users()[0]["id"] == other  # the others' data stays
    for f in tmp_path.iterdir():
        assert name.encode() not in f.read_bytes(), f.name


def test_default_path_follows_xdg_and_the_environment(tmp_path):
    assert default_path({"XDG_DATA_HOME": str(tmp_path)}) == tmp_path / "smartgym" / "profiles.sqlite"
    home = default_path({})
    assert home.parts[-4:] == (".local", "share", "smartgym", "profiles.sqlite")
    assert default_path({"XDG_DATA_HOME": "relative"}) == home  # the spec: a relative path is ignored
    assert str(default_path({"XDG_DATA_HOME": str(tmp_path), "SMARTGYM_DB": "/x/y.sqlite"})) == "/x/y.sqlite"
    assert str(resolve_path("/a/b.sqlite", {"SMARTGYM_DB": "/x/y.sqlite"})) == "/a/b.sqlite"


def _untouched(path, make_error: str):
    before = path.read_bytes()
    with pytest.raises(StoreError) as info:
        Store(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message and make_error in message
    assert path.read_bytes() == before
    assert not (path.parent / (path.name + "-wal")).exists()
    return message


def test_a_corrupt_file_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "p.sqlite"
    path.write_bytes(np.random.default_rng(1).bytes(8192))
    assert "backup" in _untouched(path, "not an SQLite database")


def test_a_damaged_database_is_refused_and_left_untouched(tmp_path):
    """The header is SQLite's but the pages are garbage."""
    path = tmp_path / "p.sqlite"
    Store(path).close()
    data = bytearray(path.read_bytes())
    data[100:] = np.random.default_rng(2).bytes(len(data) - 100)
    path.write_bytes(bytes(data))
    _untouched(path, "corrupt")


def test_a_newer_schema_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "p.sqlite"
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {schema.VERSION + 1}")
    conn.close()
    assert "upgrade smartgym" in _untouched(path, "newer smartgym")


def test_a_read_only_file_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "p.sqlite"
    Store(path).close()
    path.chmod(0o444)
    try:
        assert "chmod" in _untouched(path, "read-only")
    finally:
        path.chmod(0o644)
