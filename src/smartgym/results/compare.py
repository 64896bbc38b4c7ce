"""Saved runs side by side (``smartgym compare DIR... [--out DIR]``, issue 15 item 4).

Each folder is read back with :func:`smartgym.results.load.load_result` (a simulation's or a machine session's).
The comparison is

- a table of headline numbers, one column per run: the scenario, the controller, simulation or machine session,
  the duration (s, the time series' span), the exercise metrics of ``summary["exercise"]`` as the run's report
  shows them (:func:`smartgym.results.report.exercise_items`: work in kJ, mean and peak power in W, cadence in rpm
  or repetitions per minute, revolutions or repetitions, the time within 5% of V* in s and its share, why there is
  no work: "not recorded" for a run whose summary has no such entry), the time in training (s, as the run's
  family reads its summary: :func:`time_in_training`), then every item of the runs' summary headlines (label and
  unit as the run gave them; "not recorded" for a run without it);
- overlaid figures: the crank velocity (rad/s, with each run's V_d dashed), the user's power F xdot (W, a moving
  mean over 1 s: the power swings within each revolution, and a 300 s plot of the raw signal is a solid band)
  and, when any run identified a Hill surface (its family's ``profile`` of the run: Li & Horowitz Part II eq. 9 on
  the theta layout that hook's contract states), the identified strength a(x) (N m) and V*(x) = rho/(rho+1)
  a(x)/b(x) (rad/s, Part I eq. 6; a/2b for rho = 1), with a simulated user's true V* dotted.

With ``out``, the page ``compare.html`` (self-contained, :mod:`smartgym.results.pages`), the PNGs and the table
as ``compare.json`` are written all or nothing.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from smartgym.families.registry import family_hook, time_in_training
from smartgym.results import pages
from smartgym.results.integrate import cumulative_trapezoid
from smartgym.results.load import LoadError, load_result
from smartgym.results.report import exercise_items, format_value
from smartgym.results.result import Result

__all__ = ["Comparison", "compare", "write_comparison", "passivity_text", "NOT_RECORDED", "INDEX", "DATA"]

NOT_RECORDED = "not recorded"
#: the page, and the table as JSON beside it (with the PNGs, what a compare folder holds)
INDEX = "compare.html"
DATA = "compare.json"
#: plotted points per run and curve at most (a 300 s run at 1 kHz has 300 001 samples)
MAX_POINTS = 4000
POWER_WINDOW_S = 1.0


@dataclass(frozen=True)
class Comparison:
    """Runs side by side: ``labels[i]`` names ``runs[i]`` (its folder); ``rows`` are ``(label, unit, values)``
    with one value (text) per run."""

    folders: list[Path]
    labels: list[str]
    runs: list[Result]
    rows: list[tuple[str, str, list[str]]]

    def table(self) -> list[str]:
        """The table as aligned text lines (the first one the header)."""
        head = ["", *self.labels]
        body = [[f"{label} ({unit})" if unit else label, *values] for label, unit, values in self.rows]
        widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
        return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in [head, *body]]


def _labels(folders: Sequence[Path]) -> list[str]:
    names = [f.name for f in folders]
    if len(set(names)) == len(names):
        return names
    return [f"{i + 1}: {f.name}" for i, f in enumerate(folders)]


def _duration(r: Result) -> float:
    t = r.timeseries["t"]
    return float(t.iloc[-1] - t.iloc[0]) if len(t) else 0.0


def passivity_text(p: Any) -> str | None:
    """The verdict of a summary's ``passivity`` section in a few words (Part I eq. 7: the margin, J), or None when
    there is no such section: "does not apply (why)" for a design that is not passive, "not measured (why)" for a
    session whose user force was not measured (no force channel: nothing to judge), else "yes" or "NO" with the
    margin. The run's one-line summary (``smartgym run``) and the compare table both say it so."""
    if not isinstance(p, Mapping):
        return None
    if p.get("applies") is False:
        return f"does not apply ({p.get('reason', 'not a passive design')})"
    if p.get("measured") is False:
        return f"not measured ({p.get('why', 'the user force was not measured')})"
    margin = p.get("margin")
    return f"{'yes' if p.get('passive') else 'NO'} (margin {format_value(margin)} J)"


def _passive(p: Any) -> str:
    text = passivity_text(p)
    return NOT_RECORDED if text is None else text


def _rows(runs: Sequence[Result]) -> list[tuple[str, str, list[str]]]:
    rows: list[tuple[str, str, list[str]]] = [
        ("scenario", "", [r.name for r in runs]),
        ("controller", "", [str(r.scenario.data.get("controller", {}).get("kind", NOT_RECORDED)) for r in runs]),
        ("kind", "", ["machine session" if r.summary.get("session") else "simulation" for r in runs]),
        ("duration", "s", [f"{_duration(r):.4g}" for r in runs]),
    ]
    rows.append(("passive (margin >= 0)", "", [_passive(r.summary.get("passivity")) for r in runs]))
    rows += _union(rows, [{(i.label, i.unit): format_value(i.value) for i in exercise_items(r.summary)} for r in runs])
    training = [time_in_training(_kind(r), r.summary) for r in runs]
    rows.append(("time in training", "s", [NOT_RECORDED if t is None else format_value(t) for t in training]))
    headlines = [
        {(str(i.get("label", "?")), str(i.get("unit") or "")): format_value(i.get("value"))
         for i in r.summary.get("headline") or []
         if isinstance(i, Mapping) and not str(i.get("label", "?")).startswith("passive")}  # its own row, above
        for r in runs
    ]  # fmt: skip
    return rows + _union(rows, headlines)


def _kind(r: Result) -> str:
    return str(r.scenario.data.get("controller", {}).get("kind", ""))


def _union(rows: Sequence[tuple[str, str, list[str]]], values: Sequence[Mapping[tuple[str, str], str]]):
    """One row per (label, unit) any run has, in order of first appearance, "not recorded" for a run without it;
    a (label, unit) that is already a row (the duration) is not repeated."""
    taken = {(label, unit) for label, unit, _ in rows}
    order = [k for k in dict.fromkeys(k for v in values for k in v) if k not in taken]
    return [(label, unit, [v.get((label, unit), NOT_RECORDED) for v in values]) for label, unit in order]


def compare(folders: Sequence[str | Path]) -> Comparison:
    """Read the runs in ``folders`` (at least two) and tabulate them.

    Raises:
        LoadError: fewer than two folders, or one that cannot be read back (the message names its file).
    """
    folders = [Path(f) for f in folders]
    if len(folders) < 2:
        raise LoadError(f"comparing needs at least two output folders, got {len(folders)}; give two or more")
    runs = [load_result(f) for f in folders]
    return Comparison(folders, _labels(folders), runs, _rows(runs))


def _reduced(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At most :data:`MAX_POINTS` of ``(t, y)``: each bucket's min and max sample (the run report's
    :func:`~smartgym.results.figures._envelope`: all of it when the curve has a non-finite sample), so a spike is
    drawn where a stride would drop it."""
    from smartgym.results.figures import _envelope

    return _envelope(t, y, MAX_POINTS // 2)


def _moving_mean(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """The mean of ``y`` over the trailing ``window`` seconds (fewer at the start), by cumulative trapezoids
    (:func:`~smartgym.results.integrate.cumulative_trapezoid`). An interval with a non-finite end adds neither to
    the integral nor to the time it is divided by, so a bad sample leaves a gap (NaN only where the window holds
    no finite interval and the sample itself is not finite), not NaN to the end."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    finite = np.isfinite(y)
    c = cumulative_trapezoid(t, y)
    covered = cumulative_trapezoid(t, np.where(finite, 1.0, np.nan))  # the time of the finite intervals
    j = np.searchsorted(t, t - window)
    span = covered - covered[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(span > 0, (c - c[j]) / np.where(span > 0, span, 1.0), np.where(finite, y, np.nan))


def _force_measured(r: Result) -> bool:
    """False for a run whose exercise metrics say the work is undefined (``work_kJ`` None: a session without a
    force channel, :mod:`smartgym.results.exercise`); a summary without them (an older folder) is taken as is."""
    ex = r.summary.get("exercise")
    return not (isinstance(ex, Mapping) and "work_kJ" in ex and ex["work_kJ"] is None)


def _identified(r: Result) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(x, a(x), V*(x))`` of the Hill surface the run identified: its family's ``profile`` of the run (what it
    gives the profile store, from the final state) on the stated theta layout (:func:`~smartgym.profiles.progress.
    curves`, Part II eq. 9, V* by Part I eq. 6 with the scenario's rho); None when the family identifies none."""
    from smartgym.profiles.progress import GRID, curves

    hook = family_hook(_kind(r), "profile")
    surface = None if hook is None else hook(r)
    if surface is None:
        return None
    x = np.linspace(0.0, 2 * np.pi, GRID, endpoint=False)
    rho = r.scenario.data.get("objective", {}).get("rho", 1.0)
    a, _, v = curves(surface, x, float(rho))
    return x, a, v


def figures(cmp: Comparison) -> dict[str, tuple[bytes, str]]:
    """name -> (PNG, caption) of the overlaid figures."""
    import matplotlib

    colours = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    out: dict[str, tuple[bytes, str]] = {}
    title = "compare: " + ", ".join(cmp.labels)

    fig, ax = pages.new_figure(3.6)
    for i, (label, r) in enumerate(zip(cmp.labels, cmp.runs, strict=True)):
        df, c = r.timeseries, colours[i % len(colours)]
        t = df["t"].to_numpy(float)
        ax.plot(*_reduced(t, df["xdot"].to_numpy(float)), color=c, lw=0.8, label=label)
        ax.plot(*_reduced(t, df["v_desired"].to_numpy(float)), color=c, lw=0.6, ls="--")
    ax.set(xlabel="time t (s)", ylabel="crank velocity ẋ (rad/s)", title=f"{title}\nvelocity (dashed: V_d)")
    ax.legend(fontsize="small")
    out["velocity"] = (pages.png(fig), "Crank velocity ẋ of each run (rad/s), its desired velocity V_d dashed")

    fig, ax = pages.new_figure(3.6)
    unmeasured = [label for label, r in zip(cmp.labels, cmp.runs, strict=True) if not _force_measured(r)]
    for i, (label, r) in enumerate(zip(cmp.labels, cmp.runs, strict=True)):
        if label in unmeasured:
            continue  # its user_force is the 0 the controller was given, not a measured force
        df = r.timeseries
        t = df["t"].to_numpy(float)
        p = _moving_mean(t, df["user_force"].to_numpy(float) * df["xdot"].to_numpy(float), POWER_WINDOW_S)
        ax.plot(*_reduced(t, p), color=colours[i % len(colours)], lw=0.9, label=label)
    ax.set(xlabel="time t (s)", ylabel=f"user power F ẋ, {POWER_WINDOW_S:g} s mean (W)", title=f"{title}\npower")
    ax.legend(fontsize="small")
    caption = f"The user's power F ẋ (W), a moving mean over {POWER_WINDOW_S:g} s"
    if unmeasured:
        caption += f"; not drawn, the user's force not measured (no force channel): {', '.join(unmeasured)}"
    out["power"] = (pages.png(fig), caption)

    identified = [(i, label, r, _identified(r)) for i, (label, r) in enumerate(zip(cmp.labels, cmp.runs, strict=True))]
    identified = [x for x in identified if x[3] is not None]
    if identified:
        fig, (ax_a, ax_v) = pages.new_figure(6, rows=2, sharex=True)
        for i, label, r, (x, a, v) in identified:
            c = colours[i % len(colours)]
            ax_a.plot(x, a, color=c, label=label)
            ax_v.plot(x, v, color=c, label=f"{label}: identified")
            if "v_star" in r.fields and "x_grid" in r.fields:
                ax_v.plot(r.fields["x_grid"], r.fields["v_star"], color=c, ls=":", label=f"{label}: true (simulated)")
        ax_a.set(ylabel="identified strength a(x) (N m)", title=f"{title}\nidentified Hill surface")
        ax_v.set(xlabel="crank angle x (rad)", ylabel="optimal velocity V*(x) (rad/s)")
        ax_a.legend(fontsize="small")
        ax_v.legend(fontsize="small")
        out["strength"] = (
            pages.png(fig),
            "The identified strength a(x) (N m) and optimal velocity V*(x) = ρ/(ρ+1) a/b (rad/s; Li & Horowitz "
            "Part I eq. 6), as each run ended (Part II eq. 9); dotted: a simulated user's true V*",
        )
    return out


def write_comparison(cmp: Comparison, out: str | Path) -> Path:
    """Write ``compare.html``, the PNGs and ``compare.json`` into ``out``, all or nothing."""
    figs = figures(cmp)
    table = pages.table_html(
        ["", *cmp.labels], [[f"{lbl} ({unit})" if unit else lbl, *vals] for lbl, unit, vals in cmp.rows]
    )
    folders = "".join(
        f"<li>{pages.esc(lbl)}: {pages.esc(f)}</li>" for lbl, f in zip(cmp.labels, cmp.folders, strict=True)
    )
    body = (
        f"<h2>Headline numbers</h2>\n{table}"
        f'<p class="note">"{NOT_RECORDED}": the run\'s summary has no such number.</p>\n'
        f"<h2>Figures</h2>\n" + "".join(pages.figure_html(f"{n}.png", d, cap) for n, (d, cap) in figs.items())
    )
    body += f"<h2>Runs</h2>\n<ul>{folders}</ul>\n"
    data = {
        "runs": [
            {"label": lbl, "folder": str(Path(f).absolute())} for lbl, f in zip(cmp.labels, cmp.folders, strict=True)
        ],
        "rows": [{"label": lbl, "unit": unit, "values": vals} for lbl, unit, vals in cmp.rows],
    }
    files: dict[str, bytes | str] = {f"{n}.png": d for n, (d, _) in figs.items()}
    files[DATA] = json.dumps(data, indent=2, ensure_ascii=False) + "\n"
    files[INDEX] = pages.page("Runs compared", f"{len(cmp.runs)} runs side by side", body)
    return pages.write_page_folder(out, files, INDEX)
