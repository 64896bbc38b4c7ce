"""The profile store's schema, version by version.

``PRAGMA user_version`` holds the schema's version (0: an empty file). :data:`MIGRATIONS` is ordered:
``MIGRATIONS[k]`` is the DDL that takes version ``k`` to ``k + 1``, run in the same transaction as the bump of
``user_version``, so a migration is whole or absent. A file of a version above :data:`VERSION` was written by a
newer smartgym and is refused, never touched.

Units: times are UTC ISO 8601 text (``2026-12-17T14:05:00+00:00``), durations in seconds, arrays float64
little-endian blobs with their shape as JSON text (``[10, 10]``).

Version 1: the tables.

- ``users``: ``id`` the pseudonymous id (random, never derived from the name), ``name`` the display name,
  ``notes``, ``created``.
- ``sessions``: one per run or session, ``user_id`` (deleted with its user), the scenario's ``scenario`` name,
  its resolved TOML ``scenario_toml`` and that text's SHA-256 ``scenario_sha256``, ``machine`` (machine.kind),
  ``controller`` (controller.kind), ``started``, ``duration_s``, the ``summary_json`` (summary.json's text),
  the output ``folder`` (absolute path) and ``simulated`` (1: a simulation, 0: a session on a drive).
- ``surfaces``: at most one per session, the Hill surface the controller identified (Li & Horowitz Part II
  eq. 9: a(x), b(x) on a basis): ``basis_kind``, ``basis_size`` (N; theta has 2N entries), ``theta`` (theta_hat
  at the end), ``p`` (the PAA's information matrix P, eq. 22, 2N x 2N; NULL when the record does not hold it),
  ``identified_at`` (UTC ISO 8601) and ``identified_t_s`` (the session time of the estimate, s).
- ``fatigue``: at most one per session, what the session saw of the user's fatigue; every column but the key
  nullable: issue 16 fills it (nothing writes it yet).

Version 2: an index on ``sessions(user_id, started)``: ``user list`` and ``user show`` read a user's sessions
in time order, which without it is a scan of every session of every user.
"""

from __future__ import annotations

#: MIGRATIONS[k]: the statements that take the schema from version k to k + 1
MIGRATIONS: tuple[tuple[str, ...], ...] = (
    (
        """CREATE TABLE users (
            id TEXT PRIMARY KEY NOT NULL,
            name TEXT NOT NULL,
            notes TEXT NOT NULL DEFAULT '',
            created TEXT NOT NULL
        )""",
        """CREATE TABLE sessions (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
            scenario TEXT NOT NULL,
            scenario_toml TEXT NOT NULL,
            scenario_sha256 TEXT NOT NULL,
            machine TEXT NOT NULL,
            controller TEXT,
            started TEXT NOT NULL,
            duration_s REAL NOT NULL CHECK (duration_s >= 0),
            summary_json TEXT NOT NULL,
            folder TEXT,
            simulated INTEGER NOT NULL CHECK (simulated IN (0, 1))
        )""",
        """CREATE TABLE surfaces (
            session_id INTEGER PRIMARY KEY NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
            basis_kind TEXT NOT NULL,
            basis_size INTEGER NOT NULL CHECK (basis_size > 0),
            theta BLOB NOT NULL,
            theta_shape TEXT NOT NULL,
            p BLOB,
            p_shape TEXT,
            identified_at TEXT NOT NULL,
            identified_t_s REAL
        )""",
        """CREATE TABLE fatigue (
            session_id INTEGER PRIMARY KEY NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
            model TEXT,
            data_json TEXT,
            recorded_at TEXT
        )""",
    ),
    ("CREATE INDEX sessions_by_user ON sessions(user_id, started)",),
)

#: the schema this smartgym writes
VERSION = len(MIGRATIONS)

#: the tables that hold something of a user (every one is checked by the erasure test)
TABLES: tuple[str, ...] = ("users", "sessions", "surfaces", "fatigue")


def migrate(conn, upto: int = VERSION) -> int:
    """Bring ``conn``'s schema to version ``upto`` in one immediate transaction (another process migrating at the
    same time waits, then finds nothing to do); returns the version found before. ``conn`` is in autocommit mode
    (``isolation_level=None``)."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        found = conn.execute("PRAGMA user_version").fetchone()[0]
        for k in range(found, upto):
            for statement in MIGRATIONS[k]:
                conn.execute(statement)
        if upto > found:
            conn.execute(f"PRAGMA user_version = {int(upto)}")
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    return found
