"""Where the profile store lives: ``--db PATH`` over ``$SMARTGYM_DB`` over the user's data directory
(``$XDG_DATA_HOME/smartgym/profiles.sqlite``, else ``~/.local/share/smartgym/profiles.sqlite``: the XDG Base
Directory Specification's default for user data)."""

from __future__ import annotations

import os
from pathlib import Path

#: the environment variable that names the store's file
ENV = "SMARTGYM_DB"
#: the file's name in the data directory
FILENAME = "profiles.sqlite"


def default_path(environ: dict | None = None) -> Path:
    """The store's path when no ``--db`` is given: ``$SMARTGYM_DB``, else the XDG data directory's."""
    env = os.environ if environ is None else environ
    if env.get(ENV):
        return Path(env[ENV]).expanduser()
    data = env.get("XDG_DATA_HOME")
    # the spec: a relative XDG_DATA_HOME is invalid and ignored
    base = Path(data) if data and Path(data).is_absolute() else Path.home() / ".local" / "share"
    return base / "smartgym" / FILENAME


def resolve_path(db: str | os.PathLike | None, environ: dict | None = None) -> Path:
    """``--db`` when given, else :func:`default_path`."""
    return Path(db).expanduser() if db is not None else default_path(environ)
