"""The recorded user in a scenario: its [user] kind, the model from the file, and what the run checks of it (that
the record covers the run, and its kinks fall on the integration step's grid)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smartgym.scenarios.schema import Choice, Field, FilePath, Kind, ScenarioError, csv_series

SCHEMA = {
    "recorded": Kind(
        "A recorded torque F(t), linearly interpolated.",
        (
            Field(
                "file",
                FilePath(csv_series, "a CSV file of (t, F) rows"),
                "",
                "CSV of (t in s, F in N m), relative to the scenario file's folder: UTF-8, rows ended by a "
                "line feed (or CR LF), each two decimal numbers (no quotes, nan or inf) separated by one comma, "
                "blanks and tabs allowed around them; blank lines and lines starting with # skipped; an optional "
                "header of two names first; t strictly increasing, from t <= 0; no other control or separator "
                "character (smartgym.users.recorded). Every row's time inside the run must fall on the "
                "integration step's grid 1/(control_rate substeps), where RK4 resolves the force's kinks.",
            ),
            Field(
                "after_end",
                Choice(("refuse", "hold", "zero", "repeat")),
                "",
                "A recording that ends before the run: refuse it, or hold its last value, ramp to 0 over one "
                "more interval of its last two rows', or ramp back to its first value over that interval and "
                "repeat it.",
                "refuse",
            ),
        ),
    ),
}


def build(d: dict, seed: int, base_dir: Path):
    """The recording of [user] (its file relative to the scenario's folder); a recording refused when shorter
    than the run holds its last value if it is not (:func:`check` refuses the shorter one)."""
    from smartgym.users.recorded.model import RecordedUser

    path = Path(d["file"])
    after = d.get("after_end", "refuse")
    return RecordedUser.from_csv(
        path if path.is_absolute() else base_dir / path, "hold" if after == "refuse" else after
    )


#: how far (in steps) a recording's row may lie from the integration grid and still count as on it
GRID_TOLERANCE = 1e-6


def _off_grid(times: np.ndarray, step: float) -> np.ndarray:
    """The entries of ``times`` that do not lie on the grid of multiples of ``step``."""
    n = times / step
    return np.abs(n - np.round(n)) > GRID_TOLERANCE * np.maximum(1.0, 1e-9 * np.abs(n))


def check(scenario, user) -> None:
    """A recording covers the run, from t = 0 to its end, or says what follows it (user.after_end); and its
    kinks, the rows' times, fall on the plant's step grid. RK4 integrates a force that is linear over each step
    exactly in time (its stages at t, t + h/2, t + h); a kink inside a step breaks its order: measured, a 1 kHz
    recording whose rows lie mid-step integrates with a ledger residual 86 times that of the same rows on the
    grid (docs/reliability.md)."""
    sim = scenario.data["simulation"]
    duration, rate, substeps = float(sim["duration"]), float(sim["control_rate"]), int(sim["substeps"])
    after = scenario.get("user.after_end", "refuse")
    name = Path(user.source).name
    if user.t[0] > 0.0:
        raise ScenarioError(
            "user.file",
            f"{name} starts at t = {user.t[0]:.9g} s, after the run's start: the force before it is unknown",
            "shift its times so that the first row is at t = 0 (or before)",
        )
    if user.t[-1] < duration and after == "refuse":
        raise ScenarioError(
            "user.file",
            f"{name} ends at t = {user.t[-1]:.9g} s, before the run's end at {duration:.9g} s",
            "give a recording of the whole run, or say what follows its end: user.after_end = 'hold', 'zero' or "
            "'repeat'",
        )
    t, _ = user.knots()
    times = np.asarray(t)
    if after == "repeat" and times[-1] < duration:
        times = np.append(times, times[-1] - times[0])  # the period: the repeated rows then lie on the grid too
    else:
        times = times[(times > 0.0) & (times < duration)]
    bad = _off_grid(times, 1.0 / (rate * substeps))
    if not bad.any():
        return
    first = float(times[np.argmax(bad)])
    fits = [s for s in range(substeps + 1, 65) if not _off_grid(times, 1.0 / (rate * s)).any()]
    fix = (
        f"use simulation.substeps = {fits[0]} (a step of {1.0 / (rate * fits[0]):.4g} s), or resample the recording"
        if fits
        else f"resample the recording onto multiples of the integration step {1.0 / (rate * substeps):.4g} s"
    )
    raise ScenarioError(
        "user.file",
        f"{name} has a row at t = {first:.9g} s, inside an integration step of {1.0 / (rate * substeps):.4g} s: RK4 "
        "cannot resolve the force's kink there",
        fix,
    )
