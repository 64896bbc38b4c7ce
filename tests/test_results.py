"""Tests of smartgym.results: the output folder, its atomic writing, the figures and the HTML report."""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w

from output_contract import check_output
from smartgym.results import Result, figures, save_result
from smartgym.results.report import glance_items, render_report
from smartgym.results.save import FIGURES_DIR, is_output_folder

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DURATION = 12.0
N = 400


@dataclasses.dataclass
class FakeScenario:
    """The three things the results package asks of a scenario."""

    name: str
    data: dict

    def to_toml(self) -> str:
        return tomli_w.dumps(self.data)


def hill(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """An affine Hill surface F_h = a(x) - b(x) v (Part I eq. 4) with a = 20 + 4 cos x, b = 2."""
    return 20.0 + 4.0 * np.cos(x) - 2.0 * v


def make_result(name: str = "synthetic run", **summary_overrides) -> Result:
    """A run from analytic signals: velocity converging onto V* = a/(2b) of a Hill user (rho = 1)."""
    t = np.linspace(0.0, DURATION, N)
    # x(t) solves nothing in particular; it only needs to turn a few times and have xdot = dx/dt.
    w0, amp, rate = 5.0, 1.5, 0.4
    x = w0 * t + amp * (1.0 - np.exp(-rate * t)) / rate
    xdot = w0 + amp * np.exp(-rate * t)
    v_desired = w0 + 0.5 * np.cos(x)
    e1 = xdot - v_desired
    user_force = hill(x, xdot)
    motor_torque = -1.5 * xdot + 0.3 * np.sin(x)
    power = user_force * xdot
    # Exactly the trapezoid integral, as check_output.py recomputes it.
    supplied = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    stored = 0.5 * 0.8 * xdot**2 + 3.0
    motor_work = np.concatenate([[0.0], np.cumsum(0.5 * (motor_torque[1:] + motor_torque[:-1]) * np.diff(x))])
    dissipated = supplied + stored[0] - stored + motor_work
    df = pd.DataFrame(
        {
            "t": t,
            "x": x,
            "xdot": xdot,
            "user_force": user_force,
            "motor_torque": motor_torque,
            "v_desired": v_desired,
            "stored_energy": stored,
            "supplied_energy": supplied,
            "dissipated_energy": dissipated,
            "motor_work": motor_work,
            "flywheel_velocity": np.sqrt(np.maximum(2 * 10.0 - 0.8 * xdot**2, 0.0)),
            "error_norm": np.sqrt(0.8) * np.abs(e1) + 1e-3 * np.exp(-t),
            "e1": e1,
            "mode": np.where(t < DURATION / 3, "train", "control"),
        }
    )
    x_grid = np.linspace(0.0, 2 * np.pi, 128, endpoint=False)
    hill_x = np.linspace(0.0, 2 * np.pi, 73)
    hill_v = np.linspace(0.0, 10.0, 41)
    fields = {
        "x_grid": x_grid,
        "v_desired": w0 + 0.5 * np.cos(x_grid),
        "v_star": (20.0 + 4.0 * np.cos(x_grid)) / 4.0,
        "hill_x": hill_x,
        "hill_v": hill_v,
        "hill_F": hill(hill_x[None, :], hill_v[:, None]),
    }
    summary = {
        "name": name,
        "controller": "dynamic_damping",
        "mode": "control",
        "passivity": {
            "margin": np.float64(supplied.min() + stored[0]),
            "min_supplied_energy": float(supplied.min()),
            "initial_stored_energy": float(stored[0]),
            "passive": np.bool_(True),
        },
        "tracking": {"rms_e1": float(np.sqrt(np.mean(e1**2))), "final_e1": float("nan")},
        "theorem2": {"zeta": 0.5, "P_min": 40.0, "Ebar": 80.0, "measured_rate": float("inf")},
        "steps": np.int64(N),
        "x_final": np.float32(x[-1]),
        "samples": np.arange(3),
    }
    summary.update(summary_overrides)
    scenario = FakeScenario(
        name=name,
        data={
            "name": name,
            "simulation": {"duration": DURATION, "dt": DURATION / (N - 1)},
            "controller": {"kind": "dynamic_damping", "Ebar": 80.0},
            "user": {"kind": "hill", "a": 20.0, "b": 2.0},
        },
    )
    return Result(scenario=scenario, timeseries=df, summary=summary, fields=fields)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> tuple[Result, Path]:
    """One run saved once; the read-only tests share it (drawing figures is the slow part)."""
    result = make_result()
    outdir = tmp_path_factory.mktemp("runs") / "run1"
    return result, save_result(result, outdir)


def test_all_files_written(saved):
    result, outdir = saved
    for name in ("summary.json", "timeseries.parquet", "scenario.toml", "report.html"):
        assert (outdir / name).is_file(), name
    pngs = sorted(p.stem for p in (outdir / FIGURES_DIR).glob("*.png"))
    assert pngs == sorted(figures.render_figures(result))  # every figure whose data the run has
    assert is_output_folder(outdir)
    # Nothing hidden left next to the output.
    assert [p.name for p in outdir.parent.iterdir()] == ["run1"]


def test_parquet_round_trip(saved):
    result, outdir = saved
    back = pd.read_parquet(outdir / "timeseries.parquet")
    pd.testing.assert_frame_equal(back, result.timeseries)


def test_summary_json_nulls_and_numpy_types(saved):
    _, outdir = saved
    text = (outdir / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    summary = json.loads(text)
    assert summary["tracking"]["final_e1"] is None
    assert summary["theorem2"]["measured_rate"] is None
    assert summary["passivity"]["passive"] is True
    assert summary["steps"] == N and isinstance(summary["steps"], int)
    assert summary["samples"] == [0, 1, 2]
    assert math.isclose(summary["theorem2"]["zeta"], 0.5)
    assert text.startswith('{\n  "')  # indent 2


def test_scenario_toml(saved):
    result, outdir = saved
    data = tomllib.loads((outdir / "scenario.toml").read_text())
    assert data == result.scenario.data


def test_pngs_valid(saved):
    _, outdir = saved
    for png in (outdir / FIGURES_DIR).glob("*.png"):
        assert png.read_bytes().startswith(PNG_SIGNATURE), png.name


def test_report_self_contained(saved):
    _, outdir = saved
    page = (outdir / "report.html").read_text()
    pngs = list((outdir / FIGURES_DIR).glob("*.png"))
    assert page.count("data:image/png;base64,") == len(pngs)
    for png in pngs:
        assert base64.b64encode(png.read_bytes()).decode() in page
        assert html.escape(figures.REGISTRY[png.stem].caption) in page
    assert "http://" not in page and "https://" not in page
    assert "synthetic run" in page and "[controller]" in page
    assert "passivity margin" in page


def test_check_output_accepts_folder(saved):
    _, outdir = saved
    check_output(outdir)


def test_failure_mid_save_leaves_nothing(tmp_path, monkeypatch):
    def boom(result):
        raise RuntimeError("figure failed")

    spec = figures.REGISTRY["energy_ledger"]
    monkeypatch.setitem(figures.REGISTRY, "energy_ledger", dataclasses.replace(spec, func=boom))
    outdir = tmp_path / "out"
    with pytest.raises(RuntimeError, match="figure failed"):
        save_result(make_result(), outdir)
    assert not outdir.exists()
    assert list(tmp_path.iterdir()) == []


def test_failure_keeps_previous_output(tmp_path, monkeypatch):
    outdir = save_result(make_result(summary_marker="first"), tmp_path / "out")
    before = {p.relative_to(outdir): p.read_bytes() for p in outdir.rglob("*") if p.is_file()}

    def boom(result):
        raise RuntimeError("figure failed")

    spec = figures.REGISTRY["torques"]
    monkeypatch.setitem(figures.REGISTRY, "torques", dataclasses.replace(spec, func=boom))
    with pytest.raises(RuntimeError):
        save_result(make_result(summary_marker="second"), outdir)
    after = {p.relative_to(outdir): p.read_bytes() for p in outdir.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_overwrite_replaces_previous_output(tmp_path):
    outdir = save_result(make_result(), tmp_path / "out")
    assert len(list((outdir / FIGURES_DIR).glob("*.png"))) == len(figures.render_figures(make_result()))
    # A second run with fewer figures: the folder is replaced, not merged.
    save_result(make_result(figures=["torques"], summary_marker="second"), outdir)
    assert [p.name for p in (outdir / FIGURES_DIR).iterdir()] == ["torques.png"]
    assert json.loads((outdir / "summary.json").read_text())["summary_marker"] == "second"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_overwrite_false_refuses(tmp_path):
    outdir = save_result(make_result(figures=["torques"]), tmp_path / "out")
    with pytest.raises(FileExistsError):
        save_result(make_result(figures=["torques"]), outdir, overwrite=False)


def test_empty_existing_folder_is_used(tmp_path):
    outdir = tmp_path / "out"
    outdir.mkdir()
    save_result(make_result(figures=["torques"]), outdir, overwrite=False)
    assert (outdir / "report.html").is_file()


def test_foreign_folder_refused(tmp_path):
    outdir = tmp_path / "mine"
    outdir.mkdir()
    (outdir / "notes.txt").write_text("my thesis")
    (outdir / "summary.json").write_text("{}")
    with pytest.raises(ValueError, match="not a smartgym output folder"):
        save_result(make_result(), outdir)
    assert (outdir / "notes.txt").read_text() == "my thesis"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_foreign_file_in_figures_refused(tmp_path):
    outdir = save_result(make_result(figures=["torques"]), tmp_path / "out")
    (outdir / FIGURES_DIR / "sketch.svg").write_text("<svg/>")
    with pytest.raises(ValueError, match="sketch.svg"):
        save_result(make_result(figures=["torques"]), outdir)


def test_target_is_a_file_refused(tmp_path):
    target = tmp_path / "out"
    target.write_text("not a folder")
    with pytest.raises(ValueError, match="not a folder"):
        save_result(make_result(), target)


def test_result_save_method(tmp_path):
    out = make_result(figures=["velocity_field"]).save(tmp_path / "a" / "b")
    assert out == (tmp_path / "a" / "b").absolute()
    assert (out / FIGURES_DIR / "velocity_field.png").is_file()


def test_unserializable_summary_fails_cleanly(tmp_path):
    with pytest.raises(TypeError, match="summary.bad"):
        save_result(make_result(bad=object()), tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------------ figures


def test_figures_skip_absent_data():
    result = make_result()
    bare = dataclasses.replace(
        result,
        fields={},
        timeseries=result.timeseries.drop(columns=["error_norm", "e1", "flywheel_velocity"]),
        summary={},
    )
    drawn = figures.render_figures(bare)
    assert "hill_surface" not in drawn  # no Hill surface in the fields
    assert {"velocity_field", "tracking_error", "energy_ledger", "torques"} <= set(drawn)
    # tracking_error falls back to |xdot - v_desired|, without the Theorem 2 line (no zeta).
    ax = drawn["tracking_error"].axes[0]
    assert [ln.get_label() for ln in ax.get_lines()] == [r"$|e_1| = |\dot x - V_d|$"]


def test_tracking_bound_label_and_floor():
    result = make_result()
    df = result.timeseries.copy()
    df["error_norm"] = np.where(df["t"] > 6.0, 0.0, df["error_norm"])  # exact zeros must stay drawable
    fig = figures.REGISTRY["tracking_error"].func(dataclasses.replace(result, timeseries=df))
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert any(lbl.startswith("Theorem 2 bound, rate") and "0.25" in lbl for lbl in labels)
    assert np.all(ax.get_lines()[0].get_ydata() >= figures.LOG_FLOOR)


def test_figure_selection_order_and_unknown_names():
    result = make_result(figures=["torques", "velocity_field", "torques"])
    assert figures.selected_names(result) == ["torques", "velocity_field"]
    with pytest.raises(ValueError, match="unknown figures"):
        figures.selected_names(make_result(figures=["nope"]))


def test_figure_decorator_registers(monkeypatch):
    monkeypatch.setattr(figures, "REGISTRY", dict(figures.registry()))  # the families registered first

    @figures.figure("flywheel_test", caption="Flywheel velocity against time.")
    def flywheel(result):
        return None  # no data: skipped

    assert figures.caption_of("flywheel_test") == "Flywheel velocity against time."
    assert "flywheel_test" not in figures.render_figures(make_result(figures=["flywheel_test", "torques"]))
    with pytest.raises(ValueError, match="already registered"):
        figures.figure("flywheel_test", caption="again")(flywheel)
    with pytest.raises(ValueError, match="file stem"):
        figures.figure("bad name/", caption="x")


# ------------------------------------------------------------------------------------------------- report


def test_report_escapes_and_headline():
    result = make_result(
        name="<script>alert(1)</script>",
        headline=[{"label": "estimation error <a>", "value": 0.0123, "unit": "N m"}],
    )
    page = render_report(result, {"torques": PNG_SIGNATURE + b"fake"})
    assert "<script>" not in page
    assert "&lt;script&gt;" in page and "estimation error &lt;a&gt;" in page
    items = glance_items(result.summary)
    assert items[0].label == "estimation error <a>" and items[0].unit == "N m"
    labels = [it.label for it in items]
    assert "passivity margin" in labels and "Theorem 2: ζ = P_min/Ē (rate of W)" in labels
    assert "steps" in labels  # other top-level scalars


def test_report_flags_non_passive_run():
    result = make_result(passivity={"margin": -0.5, "passive": False})
    items = glance_items(result.summary)
    assert any(it.warn and it.value is False for it in items)
    assert '<tr class="warn">' in render_report(result, {})


def test_report_flags_broken_theorem2_bound():
    theorem2 = {"zeta": 0.5, "bound_rate": 0.25, "measured_rate": 0.1, "bound_holds": False}
    result = make_result(theorem2=theorem2)
    flagged = [it for it in glance_items(result.summary) if it.warn]
    assert [it.label for it in flagged] == ["Theorem 2: bound holds"]
    rates = {it.label: it.value for it in glance_items(result.summary)}
    assert rates["Theorem 2: guaranteed rate of |e|, ζ/2"] == 0.25


def test_report_robust_to_missing_summary_keys():
    page = render_report(dataclasses.replace(make_result(), summary={}), {})
    assert "<h1>synthetic run</h1>" in page


# -- hidden folders of a save killed outright (issue 12, section 3) ----------------------------------
_PAUSED_SAVE = """
import os, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[3])
from test_results import make_result
import smartgym.results.save as save

def paused(result, dpi):  # stands for a long figure: the data files are written, the PNGs are not
    Path(sys.argv[2]).write_text(str(os.getpid()))
    time.sleep(600)

save.render_pngs = paused
save.save_result(make_result(), sys.argv[1])
"""


def _hidden(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def _paused_save(tmp_path: Path, outdir: Path) -> subprocess.Popen:
    """A subprocess saving to ``outdir``, paused mid-save (its hidden folder holds the data files)."""
    import os
    import time

    marker = tmp_path / "paused"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-c", _PAUSED_SAVE, str(outdir), str(marker), str(Path(__file__).parent)], env=env
    )
    deadline = time.monotonic() + 120
    while not marker.exists():
        assert proc.poll() is None, "the paused save ended early"
        assert time.monotonic() < deadline, "the save never reached its figures"
        time.sleep(0.05)
    return proc


def test_save_killed_with_sigkill_is_cleaned_by_the_next_save(tmp_path):
    """A real ``kill -9`` mid-save leaves the hidden folder (no clean-up can run); while its process lives a
    concurrent save leaves it alone, once it is dead the next save in that folder removes it."""
    import signal

    runs = tmp_path / "runs"
    proc = _paused_save(tmp_path, runs / "killed")
    try:
        [hidden] = _hidden(runs)
        assert hidden.startswith(".killed.tmp-") and f"-{proc.pid}-" in hidden
        assert {p.name for p in (runs / hidden).iterdir()} >= {"summary.json", "timeseries.parquet"}
        save_result(make_result(), runs / "concurrent")  # the owner is alive: not stale
        assert _hidden(runs) == [hidden]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert _hidden(runs) == [hidden], "SIGKILL runs no clean-up: the hidden folder stays"
    save_result(make_result(), runs / "later")
    assert _hidden(runs) == []
    assert sorted(p.name for p in runs.iterdir()) == ["concurrent", "later"]


def test_stale_cleanup_touches_only_its_own_kind(tmp_path):
    """Kept: another host's folder, a live pid's, one holding foreign files, a young one of the old naming,
    a symlink. Removed: a dead pid's, an old-naming one older than a day. A previous output moved aside by
    a save killed mid-swap is put back under its name."""
    import os

    from smartgym.results import save

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)  # ran and exited: no such process now
    host = save._host()
    other_host = "0" * 8 if host != "0" * 8 else "1" * 8
    parent = tmp_path / "runs"
    made = {
        f".a.tmp-{host}-{dead_pid}-0123abcd": "ours",
        f".b.tmp-{other_host}-{dead_pid}-0123abcd": "ours",
        f".c.tmp-{host}-{os.getppid()}-0123abcd": "ours",
        f".d.tmp-{host}-{dead_pid}-0123abcd": "foreign",
        ".e.tmp-0123abcd": "ours",
        ".f.tmp-4567cdef": "ours",
        f".g.old-{host}-{dead_pid}-0123abcd": "ours",
        ".h.tmp-0123abcd-notours": "ours",
    }
    for name, content in made.items():
        (parent / name).mkdir(parents=True)
        (parent / name / ("summary.json" if content == "ours" else "notes.txt")).write_text("{}")
    os.utime(parent / ".f.tmp-4567cdef", (0, 0))  # 1970: older than a day
    (parent / f".i.tmp-{host}-{dead_pid}-0123abcd").symlink_to(parent / ".e.tmp-0123abcd")
    removed = save.remove_stale_temporaries(parent)
    assert sorted(p.name for p in removed) == sorted(
        [f".a.tmp-{host}-{dead_pid}-0123abcd", ".f.tmp-4567cdef", f".g.old-{host}-{dead_pid}-0123abcd"]
    )
    assert sorted(p.name for p in parent.iterdir()) == sorted(
        [
            f".b.tmp-{other_host}-{dead_pid}-0123abcd",
            f".c.tmp-{host}-{os.getppid()}-0123abcd",
            f".d.tmp-{host}-{dead_pid}-0123abcd",
            ".e.tmp-0123abcd",
            ".h.tmp-0123abcd-notours",
            f".i.tmp-{host}-{dead_pid}-0123abcd",
            "g",
        ]
    )
    assert (parent / "g" / "summary.json").read_text() == "{}"


def test_reproduction_killed_mid_write_is_cleaned_by_the_next(tmp_path):
    """A reproduction writes its index through the same hidden naming as a save: what a killed one left (a
    dead pid's folder holding a run's output and a PNG) goes at the next reproduction in that folder; a
    dead pid's folder holding anything else stays."""
    from smartgym.reproductions.common import write_index
    from smartgym.results import save

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".repro.tmp-{save._host()}-{int(dead.stdout)}-0123abcd"
    save_result(make_result(), stale / "run-1")
    (stale / "comparison.png").write_bytes(b"")
    foreign = tmp_path / f".other.tmp-{save._host()}-{int(dead.stdout)}-0123abcd"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("precious")
    write_index(tmp_path / "repro", "a reproduction", [], [], {})
    assert sorted(p.name for p in tmp_path.iterdir()) == [foreign.name, "repro"]
    assert (foreign / "notes.txt").read_text() == "precious"


# -- figures of runs with non-finite data (issue 12, section 1) -------------------------------------
def _with_nonfinite(result: Result, whole: str | None = None) -> Result:
    """``result`` with +inf at the first sample (a fault at t = 0), NaN in the middle and -inf at the end of
    every float column but time, and the column ``whole`` entirely NaN."""
    df = result.timeseries.copy()
    n = len(df)
    for name in df.columns:
        if name != "t" and df[name].dtype.kind == "f":
            values = df[name].to_numpy(copy=True)
            values[[0, n // 3, n - 1]] = [np.inf, np.nan, -np.inf]
            if name == whole:
                values[:] = np.nan
            df[name] = values
    return dataclasses.replace(result, timeseries=df)


@pytest.fixture(scope="module")
def short_runs() -> dict[str, Result]:
    """Half a second of every built-in: each family's figures, on the columns its engine writes."""
    import smartgym
    from smartgym.scenarios import builtin_names, builtin_path, load_scenario

    return {
        name: smartgym.simulate(load_scenario(builtin_path(name), ["simulation.duration=0.5"]))
        for name in builtin_names()
    }


@pytest.mark.parametrize("whole", [None, "xdot"])
def test_every_figure_draws_a_run_with_nonfinite_values(short_runs, whole):
    """NaN and infinities anywhere (at t = 0 too, where a sensor fault made the tracking figure raise "axis
    limits cannot be NaN or Inf") never make a figure raise: every figure of the clean run is drawn from the
    dirty one too, as a valid PNG that says on its face that values were left out."""
    for name, clean in short_runs.items():
        drawn = set(figures.render_figures(clean))
        dirty = _with_nonfinite(clean, whole)
        rendered = figures.render_figures(dirty)
        assert set(rendered) >= drawn, (name, drawn - set(rendered))
        for fig_name, fig in rendered.items():
            notes = [t.get_text() for t in fig.texts] + [t.get_text() for ax in fig.axes for t in ax.texts]
            assert any("non-finite values (NaN/inf) left out" in text for text in notes), (name, fig_name)
        pngs = figures.render_pngs(dirty)
        assert set(pngs) == set(rendered)
        assert all(png.startswith(PNG_SIGNATURE) for png in pngs.values())


def test_tracking_error_masks_nonfinite_samples():
    """The tracking figure's limits come from the finite samples only: +inf at t = 0 and NaN later leave
    gaps, and the y range still frames the synthetic run's error (|e1| <= 0.5 + 1.5 + 1e-3, make_result)."""
    fig = figures.render_figures(_with_nonfinite(make_result()), ["tracking_error"])["tracking_error"]
    lo, hi = fig.axes[0].get_ylim()
    assert math.isfinite(lo) and math.isfinite(hi) and hi <= 3.0 * 2.01
    figures.figure_to_png(fig)


def test_a_figure_failing_on_nonfinite_data_says_so(monkeypatch):
    """Should a figure still raise on non-finite data, it is replaced by one naming the figure and the
    values; on finite data the same error is raised (a bug must not hide behind a placeholder)."""

    def fragile(result):
        if not np.isfinite(result.timeseries["xdot"]).all():
            raise ValueError("cannot draw this")
        return figures._new_figure()[0]

    spec = figures.REGISTRY["torques"]
    monkeypatch.setitem(figures.REGISTRY, "torques", dataclasses.replace(spec, func=fragile))
    fig = figures.render_figures(_with_nonfinite(make_result()), ["torques"])["torques"]
    text = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    assert "torques: not drawn" in text and "xdot" in text and "cannot draw this" in text

    def broken(result):
        raise ValueError("a bug")

    monkeypatch.setitem(figures.REGISTRY, "torques", dataclasses.replace(spec, func=broken))
    with pytest.raises(ValueError, match="a bug"):
        figures.render_figures(make_result(), ["torques"])


def test_save_of_a_run_with_nonfinite_values(tmp_path):
    """The whole folder is written: figures drawn, NaN/inf as null in summary.json."""
    outdir = save_result(_with_nonfinite(make_result()), tmp_path / "out")
    assert len(list((outdir / FIGURES_DIR).glob("*.png"))) == len(figures.render_figures(make_result()))


#: the fuzz's case (tests/test_fuzz_runs.py), as it drew it
FUZZ_ELBOW = """
name = "elbow-icl"
faults = []

[simulation]
duration = 0.02
mode = "sampled"
control_rate = 2000.0
substeps = 1
seed = 0
torque_noise = 0.0

[machine]
kind = "elbow"
inertia = 0.1
mgl = 0.0
theta0 = 1.5707963267948966
k_e1 = 1.5000818122737702e-273
k_e2 = 1.8849004555612523
b_v = 0.0
b_d = 0.0
motor_gain = 0.5
x0 = 0.4858290842491686
xdot0 = 0.0

[user]
kind = "fes_muscle"
effectiveness = 0.05
pulse_width_max = 100.0

[objective]
rho = 1.0

[reference]
kind = "trajectory"
offset = 0.4858290842491686
amplitude = 0.23690301137443154
period = 2.0

[controller]
kind = "icl_switched"
k1 = 1.0
k2 = 149.58677306519448
k3 = 6.2280784658815564
k4 = 9.708380139670663
k_m = 5.0
alpha = 1.9862675020187903
gamma_motor = [
    210.0,
    5.0,
    0.05,
    0.01,
    2.0,
]
gamma_fes = [
    95.0,
    20.0,
    0.05,
    0.05,
    15.0,
]
theta_motor0 = [
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
]
theta_fes0 = [
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
]
eigen_threshold = 0.07798163350582075
window = 0.4775
stack_size = 5
stack_interval = 0.0095
gain_condition = "refuse"

[safety]
torque_limit = 10.0
velocity_limit = 6.0
force_range = 20.0
watchdog_timeout = 0.005
passivity = "tank"
"""


def test_a_figure_of_finite_values_beyond_the_plots_range_still_draws(tmp_path):
    """Found by the fuzz: an elbow whose true elastic stiffness k_e1 is 1.5e-273 N m/rad, and whose initial
    estimates are 0, has relative estimate errors near 1e273, finite, and the log axis of Fig. 4 overflowed
    matplotlib's tick arithmetic (OverflowError, a traceback from `smartgym run`). The run saves whole, every
    figure included."""
    import tomllib

    import smartgym
    from smartgym.scenarios import parse_scenario

    r = smartgym.simulate(parse_scenario(tomllib.loads(FUZZ_ELBOW)))
    out = r.save(tmp_path / "out")
    assert (out / "figures" / "icl_estimate_errors.png").stat().st_size > 0
