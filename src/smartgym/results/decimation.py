"""The rows of a long record that its output folder keeps: a person's rate, and every sample near an event.

A 20-minute session at 1 kHz writes 0.55 GB of Parquet per hour (docs/hardware.md, "Long sessions"), though a
person's movement at the machine (a crank's revolution, a curl) has no content above a few Hz and a therapist reads
the series at a few samples per revolution at most. So by default (``output.record_rate = "auto"``) a record longer
than :data:`FULL_RATE_UP_TO` s is written at :data:`AUTO_RATE` Hz, and every sample within ``output.event_window``
of an event is kept at full rate: the start and the end, each of the supervisor's events, each injected fault's
start and end, and each change of a column that says what phase the run is in (:data:`EVENT_COLUMNS`: the
supervisor's state, Part II's training/control mode, the ICL's active muscle, the RISE search's phase, the drive's
state). A session's deadline misses are kept as single rows, without a window: on a loaded machine they come by the
dozen a minute (67 in a 60 s session at 1 kHz here), and a second of full rate around each would keep half the
record; the summary's ``timing`` counts them all.

Thinning selects rows, never averages them (an average of two states is a state the machine never was in), and
keeps the time column, so the sampling is visibly irregular near events. It is applied when the output folder is
written (:func:`smartgym.results.save.save_result`): the summaries and figures are computed on every sample first,
so that no summary number depends on the record rate. :func:`choose` says which rows, and what summary.json's
``record`` section reports of it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

__all__ = [
    "AUTO_RATE",
    "EVENT_COLUMNS",
    "FULL_RATE_UP_TO",
    "SINGLE_ROWS",
    "check_record_rate",
    "choose",
    "record_rows",
    "every_of",
    "event_times",
    "report_line",
]

#: the rate a long record is written at by default, Hz: 100 samples a revolution at 60 rpm, 10 per 0.1 s
AUTO_RATE = 100.0
#: records up to this long (s) are written at full rate by default: 60 s at 1 kHz are 9 MB (crank-part1)
FULL_RATE_UP_TO = 60.0
#: columns of a record whose change of value is an event (a phase switch, a change of the supervisor's or the
#: drive's state)
EVENT_COLUMNS = ("safety_state", "mode", "active", "search_phase", "drive_state")
#: a boolean column whose true rows are kept, alone (a session's missed deadlines)
SINGLE_ROWS = "deadline_miss"


def every_of(setting: str | float, base_rate: float, span: float) -> int:
    """Rows of the full record per kept row outside events: 1 for ``'full'`` and for an ``'auto'`` record of at most
    :data:`FULL_RATE_UP_TO` s, ``floor(base_rate / AUTO_RATE)`` (at least 1) for a longer ``'auto'`` one, and
    ``base_rate / setting`` for a rate in Hz (whose divisibility the scenario's check has made sure of)."""
    if setting == "full":
        return 1
    if setting == "auto":
        return max(1, math.floor(base_rate / AUTO_RATE + 1e-9)) if span > FULL_RATE_UP_TO else 1
    return max(1, round(base_rate / float(setting)))


def _changes(values: np.ndarray) -> np.ndarray:
    """Indices i >= 1 where ``values[i]`` differs from ``values[i-1]`` (NaN equal to NaN: a column without a
    supervisor is NaN throughout and changes nowhere)."""
    differ = values[1:] != values[:-1]  # Part II's mode is a string ('train', 'control')
    if values.dtype.kind == "f":
        differ &= ~(np.isnan(values[1:]) & np.isnan(values[:-1]))
    return np.flatnonzero(differ) + 1


def event_times(df, faults: Iterable[Mapping[str, Any]] = (), summary: Mapping[str, Any] | None = None) -> np.ndarray:
    """The times (s) of a record's events: its first and last sample, each change of an :data:`EVENT_COLUMNS`
    column (the sample before it and the one at it), each fault's start and end (``faults``: the scenario's
    ``[[faults]]``), and each of the supervisor's events in ``summary["safety"]["events"]``."""
    t = df["t"].to_numpy(dtype=float)
    times = [t[:1], t[-1:]]
    for name in EVENT_COLUMNS:
        if name in df.columns:
            column = df[name]
            # a categorical changes where its codes do (its values as strings cost a Python object per sample)
            values = column.cat.codes.to_numpy() if str(column.dtype) == "category" else column.to_numpy()
            i = _changes(values)
            times += [t[i], t[np.maximum(i - 1, 0)]]
    for f in faults:
        start = float(f.get("start", 0.0))
        times.append(np.array([start]))
        if f.get("duration") is not None:
            times.append(np.array([start + float(f["duration"])]))
    safety = summary.get("safety") if isinstance(summary, Mapping) else None
    for e in (safety.get("events") or []) if isinstance(safety, Mapping) else []:
        if isinstance(e, Mapping) and isinstance(e.get("time"), int | float) and math.isfinite(e["time"]):
            times.append(np.array([float(e["time"])]))
    return np.unique(np.concatenate(times))


def check_record_rate(output: Mapping[str, Any], base: float) -> None:
    """``output.record_rate`` in Hz selects every n-th row of a record taken at ``base`` Hz: n = base / record_rate
    must be a whole number >= 1 (a word, 'auto' or 'full', always fits).

    Raises:
        ScenarioError: naming ``output.record_rate``, with a rate that would do.
    """
    rate = output.get("record_rate", "auto")
    if isinstance(rate, str):
        return
    n = base / rate
    if rate > base * (1 + 1e-12) or abs(n - round(n)) > 1e-9 * n:
        from smartgym.scenarios import ScenarioError

        raise ScenarioError(
            "output.record_rate",
            f"{rate:g} Hz does not divide the record's rate {base:g} Hz (a whole number of its rows per kept row)",
            f"use 'full', 'auto' or a rate such as {base / max(1, math.ceil(n)):g} Hz",
        )


def record_rows(scenario, df, base_rate: float, faults, summary: dict) -> tuple[Any, dict]:
    """The rows of ``df`` (a record at ``base_rate`` Hz: a simulation's at its output rate, a session's at its
    control rate, every period) the output folder keeps at the scenario's ``output.record_rate``, with every sample
    near an event, and summary.json's ``record`` section. Called once the summary is computed: the summary is the
    full record's. The record rate is checked against ``base_rate``, the rate this record was taken at."""
    out = scenario.data.get("output") or {}
    check_record_rate(out, base_rate)
    setting, window = out.get("record_rate", "auto"), float(out.get("event_window", 0.5))
    return choose(df, setting, window, base_rate, event_times(df, faults, summary))


def choose(df, setting: str | float, window: float, base_rate: float, events: np.ndarray) -> tuple[Any, dict]:
    """The rows of ``df`` an output folder keeps, and summary.json's ``record`` section.

    ``setting`` is ``output.record_rate``, ``window`` ``output.event_window`` (s), ``base_rate`` the record's rate
    (Hz, one row per 1/base_rate s), ``events`` the times of :func:`event_times`. Kept: the rows k with
    ``k % every == 0`` (:func:`every_of`), the last row, every row within ``window`` of an event, and each row
    where :data:`SINGLE_ROWS` is true. Returns
    ``(None, section)`` when every row is kept (the folder's series is then the record, bit for bit), else the
    ascending row indices and the section: ``decimated``, ``rate_hz`` (outside the windows), ``full_rate_hz``,
    ``setting``, ``event_window_s``, ``windows`` ([from, to] s, each at full rate), ``rows`` and ``rows_full``."""
    n = len(df)
    t = df["t"].to_numpy(dtype=float)
    span = float(t[-1] - t[0]) if n else 0.0
    every = every_of(setting, base_rate, span)
    section = {"setting": setting, "full_rate_hz": base_rate, "rows_full": n}
    if every == 1 or n < 3:
        return None, {"decimated": False, "rate_hz": base_rate, **section, "rows": n}
    # every row inside [e - window, e + window] of an event: +1 where a window opens, -1 past where it closes
    lo = np.searchsorted(t, events - window, side="left")
    hi = np.searchsorted(t, events + window, side="right")
    edges = np.zeros(n + 1, dtype=np.int64)
    np.add.at(edges, lo, 1)
    np.add.at(edges, hi, -1)
    near = np.cumsum(edges[:n]) > 0
    keep = near.copy()
    keep[::every] = True
    keep[-1] = True
    if SINGLE_ROWS in df.columns:
        keep |= df[SINGLE_ROWS].to_numpy(dtype=bool)
    runs = np.flatnonzero(np.diff(np.concatenate([[0], near.astype(np.int8), [0]])))
    windows = [[float(t[a]), float(t[b - 1])] for a, b in zip(runs[::2], runs[1::2], strict=True)]
    rows = np.flatnonzero(keep)
    section = {"decimated": True, "rate_hz": base_rate / every, **section, "event_window_s": window}
    return rows, section | {"windows": windows, "rows": int(rows.size)}


def report_line(record: Mapping[str, Any] | None) -> str:
    """One line on how the output folder's time series was sampled (empty when the summary says nothing)."""
    if not isinstance(record, Mapping) or "rate_hz" not in record:
        return ""
    full = record.get("full_rate_hz")
    if not record.get("decimated"):
        return f"time series: every sample, at {full:g} Hz"
    windows = record.get("windows") or []
    return (
        f"time series decimated: {record['rate_hz']:g} Hz, with every sample ({full:g} Hz) kept within "
        f"{record.get('event_window_s', 0):g} s of an event ({len(windows)} window{'s' if len(windows) != 1 else ''}); "
        f"{record.get('rows')} of {record.get('rows_full')} samples written"
    )
