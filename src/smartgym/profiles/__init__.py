"""The profile store (issue 15): the people on the machine and their sessions, in one SQLite file.

- :mod:`~smartgym.profiles.paths`: where the file lives (``--db``, ``SMARTGYM_DB``, the XDG data directory);
- :mod:`~smartgym.profiles.schema`: its tables and the ordered migrations (``PRAGMA user_version``);
- :mod:`~smartgym.profiles.store`: :class:`Store`, the only code that reads or writes the file;
- :mod:`~smartgym.profiles.contribution`: what a run or a session contributes to the store.

Only the standard library's :mod:`sqlite3` and :mod:`json` are needed; nothing here loads numpy at import.
"""

from smartgym.profiles.paths import default_path, resolve_path
from smartgym.profiles.store import Store, StoreError, UnknownUser, new_user_id

__all__ = ["Store", "StoreError", "UnknownUser", "default_path", "new_user_id", "resolve_path"]
