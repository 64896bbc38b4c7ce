"""The record's memory, reused from one run to the next in the same process.

A 300 s run at 1 kHz records about 70 MB. An allocation that large comes from the kernel as fresh pages, which it
zeroes on their first touch: measured, 1.5 % of a crank-part2 case's time, with nothing gained, since the loop writes
every sample anyway. A study's worker runs case after case of the same size, so the buffer of the last record is
handed out again, but only once nothing refers to it any more: a trajectory, a DataFrame or any view of the record
holds a reference to the buffer, and while one does the next run gets new memory. Only one spare buffer is kept,
and only one at most twice the size the run asks for is reused: memory stays bounded at about one record of the last
run, not of the largest a long-lived process ever ran.
"""

from __future__ import annotations

import sys
import threading

import numpy as np

_LOCK = threading.Lock()
_spare: np.ndarray | None = None
# references to the spare when nothing else holds it: the module's own, the local in record(), getrefcount's argument
_UNUSED_REFS = 3


def record(rows: int, columns: int) -> np.ndarray:
    """An uninitialized column-major ``rows x columns`` float array for a run's record: the spare buffer when it is
    unreferenced and of 1 to 2 times the size, otherwise new memory (which then becomes the spare, the old one freed
    once nothing refers to it)."""
    global _spare
    n = rows * columns
    with _LOCK:
        buf = _spare
        if buf is None or not n <= buf.size <= 2 * n or sys.getrefcount(buf) != _UNUSED_REFS:
            buf = np.empty(n)
            _spare = buf
        return buf[:n].reshape((rows, columns), order="F")


def release() -> None:
    """Drop the spare buffer (its memory returns to the system once no record refers to it)."""
    global _spare
    with _LOCK:
        _spare = None
