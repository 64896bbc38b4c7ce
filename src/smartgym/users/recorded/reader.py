"""The one reader of a recorded user's CSV file, for the scenario loader's check and for the run alike.

The format is strict, so that what is checked is what runs:

- UTF-8 text (an optional byte order mark at the very start), at most :data:`MAX_FILE_BYTES`;
- rows separated by a line feed, optionally preceded by a carriage return (``\\n`` or ``\\r\\n``) and nothing
  else: no other control character (vertical tab, form feed, a lone carriage return, NUL...) and no Unicode
  line or paragraph separator (U+0085, U+2028, U+2029) anywhere in the file; a tab counts as a blank;
- a line that is blank, or whose first non-blank character is ``#``, is skipped (a comment);
- the first other line may be a header of two names (each starting with a letter, no quotes, not
  ``nan``/``inf``), e.g. ``t, F``;
- every other line is a data row: two decimal numbers in ASCII (``12``, ``-0.5``, ``1e-3``; no quotes,
  no ``nan``, ``inf``, ``1_000`` or hexadecimal) separated by one comma, blanks allowed around each, and
  finite as doubles: time ``t`` in s, then the force ``F`` in N m;
- at least 2 rows, ``t`` strictly increasing.

Every problem is a :class:`RecordingError` naming the file, the line and the column (1-based).
"""

from __future__ import annotations

import functools
import math
import os
import re
from pathlib import Path

__all__ = ["MAX_FILE_BYTES", "RecordingError", "read_recording"]

#: the largest recording read (1 GiB, some 30 million rows)
MAX_FILE_BYTES = 2**30

_NUMBER = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_ROW = re.compile(rf"[ \t]*({_NUMBER})[ \t]*,[ \t]*({_NUMBER})[ \t]*")
_NUMBER_RE = re.compile(_NUMBER)
_NAME = re.compile(r"[^\W\d][^,\"']*")
_NOT_NAMES = {"nan", "inf", "infinity"}
# control characters but the tab and the line feed (a carriage return is checked apart: only before a line
# feed), the Unicode line and paragraph separators, and a byte order mark after the start
_FORBIDDEN = re.compile("[\x00-\x08\x0b-\x0c\x0e-\x1f\x7f-\x9f\u2028\u2029\ufeff]|\r(?!\n)")


class RecordingError(ValueError):
    """A recording that cannot be used: ``<file> line L, column C: <problem>`` (line and column 1-based;
    without them for a problem of the whole file)."""

    def __init__(self, name: str, problem: str, line: int | None = None, column: int | None = None):
        self.name, self.problem, self.line, self.column = name, problem, line, column
        where = f" line {line}" if line is not None else ""
        where += f", column {column}" if column is not None else ""
        super().__init__(f"{name}{where}: {problem}")

    def __reduce__(self):
        return type(self), (self.name, self.problem, self.line, self.column)


def _char(c: str) -> str:
    return {"\r": "a carriage return not followed by a line feed"}.get(c, f"the character U+{ord(c):04X}")


def _diagnose(name: str, line: str, n: int) -> RecordingError:
    """Why ``line`` (line ``n``) is not a data row, with the column of the culprit."""
    fields, start = [], 0
    for part in line.split(","):
        fields.append((start, part))
        start += len(part) + 1
    if len(fields) != 2:
        col = fields[2][0] if len(fields) > 2 else len(line.rstrip()) + 1
        return RecordingError(name, f"expected 2 values separated by one comma (t, F), found {len(fields)}", n, col)
    for start, part in fields:
        text = part.strip(" \t")
        col = start + len(part) - len(part.lstrip(" \t")) + 1
        if not text:
            return RecordingError(name, "empty value", n, col)
        if text[0] in "\"'":
            return RecordingError(name, f"quoted value {text!r}: write the number without quotes", n, col)
        m = _NUMBER_RE.match(text)
        if m is None or m.end() != len(text):
            at = col + (m.end() if m is not None else 0)
            return RecordingError(name, f"{text!r} is not a decimal number (e.g. 0.25, -3, 1e-3)", n, at)
    return RecordingError(name, "not a data row", n, 1)  # pragma: no cover - every case is named above


def _is_header(line: str) -> bool:
    parts = [p.strip(" \t") for p in line.split(",")]
    return len(parts) == 2 and all(_NAME.fullmatch(p) and p.lower() not in _NOT_NAMES for p in parts)


@functools.lru_cache(maxsize=4)
def _read(path: str, mtime_ns: int, size: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The parsed file, cached by its identity and version: the loader's check and the run read it once."""
    name = Path(path).name
    if size > MAX_FILE_BYTES:
        raise RecordingError(name, f"is {size / 2**30:.3g} GiB, more than the {MAX_FILE_BYTES / 2**30:g} GiB allowed")
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise RecordingError(name, f"cannot be read ({type(exc).__name__}: {exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        n = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise RecordingError(name, "not UTF-8 text (the column counts bytes)", n, col) from None
    if text.startswith("\ufeff"):
        text = " " + text[1:]  # a byte order mark at the start is allowed; a blank keeps the columns
    bad = _FORBIDDEN.search(text)
    if bad is not None:
        i = bad.start()
        n = text.count("\n", 0, i) + 1
        col = i - (text.rfind("\n", 0, i) + 1) + 1
        raise RecordingError(
            name,
            f"{_char(bad.group()[0])} is not allowed (rows end with a line feed, values are separated by a comma)",
            n,
            col,
        )
    t: list[float] = []
    f: list[float] = []
    header_allowed = True
    for n, raw in enumerate(text.split("\n"), start=1):
        line = raw[:-1] if raw.endswith("\r") else raw
        stripped = line.strip(" \t")
        if not stripped or stripped.startswith("#"):
            continue
        m = _ROW.fullmatch(line)
        if m is None:
            if header_allowed and _is_header(line):
                header_allowed = False
                continue
            raise _diagnose(name, line, n)
        header_allowed = False
        ti, fi = float(m.group(1)), float(m.group(2))
        if not (math.isfinite(ti) and math.isfinite(fi)):
            col = m.start(1) + 1 if not math.isfinite(ti) else m.start(2) + 1
            raise RecordingError(name, "the value overflows a double", n, col)
        if t and not ti > t[-1]:
            raise RecordingError(name, f"t = {ti:g} s does not increase (the previous row's is {t[-1]:g} s)", n,
                                 m.start(1) + 1)  # fmt: skip
        t.append(ti)
        f.append(fi)
    if len(t) < 2:
        raise RecordingError(name, f"has {len(t)} data rows, needs at least 2")
    return tuple(t), tuple(f)


def read_recording(path: str | Path) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(t, F) of a recorded user's CSV file (the format of this module's doc), or :class:`RecordingError`."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise RecordingError(path.name, f"cannot be read ({type(exc).__name__})") from None
    return _read(str(path.resolve()), st.st_mtime_ns, st.st_size)
