"""No run ends with exit 0 and nan (issue 12 section 2), and one reader for a recorded user's file (section 3).

What the integration step cannot resolve, what exceeds the run's time and memory budget, faults without the
supervisor and a recording that ends before the run are refused at loading with a fix-it line; a state that
becomes non-finite during a run stops it with :class:`smartgym.DivergenceError` (CLI: one line, exit 3, no output
folder). Every test here fails on the code before issue 12 (noted in each docstring).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import smartgym
from smartgym.build import MAX_RATE_STEP, MAX_RECORD_BYTES, build
from smartgym.cli import cli
from smartgym.engine import ClosedLoop, DivergenceError, run
from smartgym.scenarios import ScenarioError, builtin_path, load_scenario, parse_scenario
from smartgym.users import DamperUser, RecordedUser
from smartgym.users.recorded import RecordingError, read_recording

#: the crank of the built-ins, M(x) = 0.5 + 0.08 cos x + 0.03 sin x: least inertia 0.5 - hypot(0.08, 0.03)
M_MIN = 0.5 - math.hypot(0.08, 0.03)


def base(name: str = "crank-part1", **simulation) -> dict:
    d = copy.deepcopy(load_scenario(builtin_path(name)).data)
    d["simulation"].pop("output_rate", None)
    d["simulation"].update(simulation)
    return d


def with_user(d: dict, user: dict) -> dict:
    """The crank's Part I controller designed for the built-in's Hill surface, facing ``user``."""
    d["controller"]["hill"] = {"kind": "hill", "a": d["user"]["a"], "b": d["user"]["b"]}
    d["user"] = user
    return d


def refused(d: dict, key: str, fragment: str = "", base_dir=None) -> str:
    with pytest.raises(ScenarioError) as err:
        build(parse_scenario(d, base_dir=base_dir))
    assert err.value.key == key, str(err.value)
    assert fragment in str(err.value)
    return str(err.value)


def cli_run(tmp_path, d: dict) -> tuple:
    import tomli_w

    path, out = tmp_path / "s.toml", tmp_path / "out"
    path.write_text(tomli_w.dumps(d), encoding="utf-8")
    return CliRunner().invoke(cli, ["run", str(path), "--out", str(out)]), out


def assert_one_line(result, code: int, start: str, out) -> None:
    assert result.exit_code == code, (result.exit_code, result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), result.stderr
    assert "Traceback" not in result.output
    assert not out.exists()


# -- faults need the supervisor ---------------------------------------------------------------------------------
def test_faults_without_safety_are_refused(tmp_path):
    """Before: accepted, and a nan fault from t = 0 reached the plant (1,500 nan torque samples, exit 0)."""
    d = base(mode="sampled", duration=1.5)
    d["faults"] = [{"kind": "nan", "start": 0.0}]
    message = refused(d, "faults", "no [safety] table")
    assert "add a [safety] table" in message
    result, out = cli_run(tmp_path, d)
    assert_one_line(result, 2, "error: faults: ", out)


# -- what the step cannot resolve ---------------------------------------------------------------------------------
def test_damper_beyond_the_step_is_refused_at_the_rule_bound():
    """A damper F = -c v on inertia M decays at c / M; the rule rate x step <= MAX_RATE_STEP (build) puts the bound
    at c = 0.5 M_min / h, 207 N m s/rad at the default 1 ms step. Before: c = 1e4 was accepted (RK4 is unstable
    from c h / M = 2.785, the real root of 1 + z + z^2/2 + z^3/6 + z^4/24 = 1), and ran to nan."""
    bound = MAX_RATE_STEP * M_MIN / 1e-3
    message = refused(with_user(base(), {"kind": "damper", "c": 1e4}), "user.c", "too fast for the integration step")
    assert "simulation.substeps >= 49" in message  # ceil(1e4 / M_min / (0.5 / 1e-3)) = ceil(48.2)
    refused(with_user(base(), {"kind": "damper", "c": 1.01 * bound}), "user.c")
    build(parse_scenario(with_user(base(), {"kind": "damper", "c": 0.99 * bound})))
    # the fix it names is enough, in both modes (the sampled mode's plant is integrated at 1/(rate substeps) too)
    for mode in ("continuous", "sampled"):
        d = with_user(base(mode=mode, substeps=49), {"kind": "damper", "c": 1e4})
        if mode == "sampled":
            d["safety"] = {"torque_limit": 30.0, "velocity_limit": 30.0, "force_range": 1e5}
        build(parse_scenario(d))


def test_stiff_elbow_is_refused():
    """The elbow's damping (b_v + b_d) / J and stiffness sqrt(k_e1 / J) against the step (Allen et al. eq. 3)."""
    d = base("elbow-icl")
    d["machine"]["b_d"] = 1e3  # 1e3 / 0.09 kg m^2 = 1.1e4 1/s at 1 ms
    refused(d, "machine.b_d", "too fast")
    d = base("elbow-icl")
    d["machine"]["k_e1"] = 1e6  # sqrt(1e6 / J) = 3.3e3 rad/s
    refused(d, "machine.k_e1", "too fast")


def test_run_budget_substeps_and_delay_and_the_output_rate():
    """substeps = 1e8 validated and ran for minutes, a delay of 1e6 s failed to allocate 22 GiB; an 8 h session
    at output_rate = 10 Hz was refused for the record it would have at 1 kHz (28.8e6 rows of 19 columns, 4.1 GiB,
    over MAX_RECORD_BYTES), though it records 288,001 rows."""
    refused(base(substeps=10**8), "simulation.substeps", "integration steps")
    d = base("crank-safety")
    d["faults"][0].update(kind="delay", size=1e6)
    refused(d, "faults[0].size", "longer than the run")
    build(parse_scenario(base(duration=8 * 3600.0, output_rate=10.0)))
    rows = 8 * 3600 * 1000 + 1
    assert rows * 19 * 8 > MAX_RECORD_BYTES
    refused(base(duration=8 * 3600.0), "simulation.duration", "record less often (simulation.output_rate)")


def test_rise_search_log_is_in_the_budget():
    """The extremum search logs 2 values per experiment: 1e12 experiments (16 TB) were accepted."""
    d = base("kapadia-sec6")
    d["reference"]["max_evaluations"] = 10**12
    refused(d, "reference.max_evaluations", "GiB")


# -- divergence during a run -------------------------------------------------------------------------------------
def test_engine_raises_on_a_diverging_state():
    """The engine bypassed the loader's check: c h / M = 24 > 2.785, so RK4's amplification |R(-24)| = 1.3e4 per
    step overflows within ~80 steps (0.08 s). Before: the run returned a nan trajectory."""
    plan = build(parse_scenario(with_user(base(duration=1.0), {"kind": "damper", "c": 10.0})))
    loop = ClosedLoop(plan.loop.machine, DamperUser(1e4), plan.loop.controller)
    with pytest.raises(DivergenceError) as err:
        run(loop, 1.0, control_rate=1000.0, x0=0.0, xdot0=1.0)
    assert 0.0 <= err.value.time < 0.2, str(err.value)
    assert "\n" not in str(err.value) and "smaller step" in str(err.value)


def _diverging_rise() -> dict:
    """RISE on the crank with ks = 1e6: the loop's rate ks is 1e3 times the 1 ms step's limit (loadable: the
    loader bounds the plant's own rates and the PVFC coupling's, not every controller's)."""
    d = base(duration=0.5)
    d["controller"] = {"kind": "rise", "ks": 1e6, "beta": 1.0, "gain_condition": "report"}
    d["reference"] = {"kind": "constant", "value": 2.0}
    return d


def test_simulate_and_the_cli_stop_a_diverging_run(tmp_path):
    """simulate() raises the exported DivergenceError; the CLI prints one line, exit 3, no output folder.
    Before: a run of nan states ended with exit 0 (or a traceback in a summary)."""
    d = _diverging_rise()
    with pytest.raises(smartgym.DivergenceError):
        smartgym.simulate(parse_scenario(d))
    result, out = cli_run(tmp_path, d)
    assert_one_line(result, 3, "error: simulation: the run diverged: ", out)


def test_offline_fit_skips_non_finite_samples():
    """Part II Sec. V's off-line fit: samples on the line F = 20 - 4 v in every bin give a = 20, b = 4 exactly,
    and a nan sample is left out. Before: np.bincount raised on the nan sample's bin index."""
    from smartgym.families.self_optimizing.metrics import SETTLE, offline_fit

    n = 64 * 40
    x = (np.arange(n) % 64 + 0.5) / 64 * 2 * math.pi
    v = 1.0 + (np.arange(n) // 64) / 20.0  # 40 speeds from 1 to 2.95 rad/s in every bin
    df = pd.DataFrame({"t": SETTLE + np.arange(n, dtype=float), "x": x, "xdot": v, "observed_force": 20.0 - 4.0 * v})
    df.loc[5, "x"] = math.nan
    df.loc[9, "observed_force"] = math.inf
    a, b = offline_fit(df)
    assert np.allclose(a, 20.0) and np.allclose(b, 4.0)


# -- the recorded user -------------------------------------------------------------------------------------------
def recorded(tmp_path, text: str | bytes, **user) -> dict:
    path = tmp_path / "force.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    return with_user(base(duration=2.0), {"kind": "recorded", "file": str(path), **user})


def rows(duration: float, rate: float = 1000.0) -> str:
    t = np.arange(round(duration * rate) + 1) / rate
    return "t,F\n" + "".join(f"{ti:.6f},{math.sin(ti):.6f}\n" for ti in t)


def test_recording_shorter_than_the_run_is_refused_unless_said(tmp_path):
    """A 1 s recording for a 2 s run. Before: accepted, the last force held (the crank ran away)."""
    message = refused(recorded(tmp_path, rows(1.0)), "user.file", "ends at t = 1 s, before the run's end at 2 s")
    assert "user.after_end" in message
    for after in ("hold", "zero", "repeat"):
        build(parse_scenario(recorded(tmp_path, rows(1.0), after_end=after)))
    late = "t,F\n0.5,1\n2,1\n"
    refused(recorded(tmp_path, late, after_end="hold"), "user.file", "starts at t = 0.5 s")


def test_after_end_forces():
    """The documented continuations (models.RecordedUser): rows (0, 1), (1, 3), (2, 2); "zero" ramps to 0 over
    one more interval (1 s), "repeat" ramps back to F = 1 over it and repeats with period 3 s."""
    t, F = (0.0, 1.0, 2.0), (1.0, 3.0, 2.0)
    hold, zero, again = (RecordedUser(t, F, "", a) for a in ("hold", "zero", "repeat"))
    assert [hold.force(s, 0, 0) for s in (2.5, 10.0)] == [2.0, 2.0]
    assert [zero.force(s, 0, 0) for s in (2.5, 3.0, 10.0)] == [1.0, 0.0, 0.0]
    assert [again.force(s, 0, 0) for s in (2.5, 3.0, 3.5, 4.0, 7.5)] == [1.5, 1.0, 2.0, 3.0, 2.5]


def test_recording_rows_off_the_step_grid_are_refused(tmp_path):
    """A 1 kHz recording whose rows lie mid-step (t = k ms + 0.5 ms, step 1 ms): RK4's stages straddle its kinks,
    measured a ledger residual 86 times that of the same force on the grid (7.3e-3 J against 8.5e-5 J over 2 s).
    Before: accepted. The fix-it names the substeps that put the rows on the grid."""
    t = np.arange(2001) / 1000.0 - 0.0005
    text = "".join(f"{ti:.6f},{math.sin(ti):.6f}\n" for ti in t)
    message = refused(recorded(tmp_path, text, after_end="hold"), "user.file", "inside an integration step")
    assert "simulation.substeps = 2" in message
    d = recorded(tmp_path, text, after_end="hold")
    d["simulation"]["substeps"] = 2
    build(parse_scenario(d))


# the files: validated as good by the loader, then run as nan or as one row, or a traceback
ODD_FILES = {
    "quoted numbers": ('t,F\n"0","1"\n"1","2"\n"2","3"\n', 2, 1, "quoted value"),
    "a line of only a comma": ("t,F\n0,1\n,\n2,3\n", 3, 1, "empty value"),
    "a form feed as a separator": ("0,1\x0c1,2\x0c2,3\n", 1, 4, "U+000C"),
    "U+2028 as a separator": ("0,1\u20281,2\u20282,3\n", 1, 4, "U+2028"),
    "a vertical tab": ("0,1\n1,2\x0b\n2,3\n", 2, 4, "U+000B"),
    "nan": ("0,1\n1,nan\n2,3\n", 2, 3, "'nan' is not a decimal number"),
    "a lone carriage return": ("0,1\r1,2\r2,3\n", 1, 4, "carriage return"),
    "a trailing comma": ("0,1,\n2,3\n", 1, 4, "found 3"),
    "an underscore in a number": ("0,1_000\n2,3\n", 1, 4, "'1_000'"),
}


@pytest.mark.parametrize("label", list(ODD_FILES))
def test_odd_recordings_are_refused_with_file_line_and_column(label, tmp_path):
    """One reader for the check and the run (smartgym.users.recorded): each odd file is refused by the loader,
    naming the file, the line and the column, and by the loader of the run alike."""
    text, line, column, fragment = ODD_FILES[label]
    message = refused(recorded(tmp_path, text, after_end="hold"), "user.file", f"force.csv line {line}, column "
                      f"{column}: ")  # fmt: skip
    assert fragment in message
    with pytest.raises(RecordingError):
        RecordedUser.from_csv(tmp_path / "force.csv")


def test_good_recordings_run_as_validated(tmp_path):
    """What the loader accepts is what runs: line endings, a byte order mark, comments, blanks, a header."""
    expected = ((0.0, 0.5, 1.0), (1.0, -2.0, 3.5))
    for text in (
        "t,F\n0,1\n0.5,-2\n1,3.5\n",
        "\ufefft (s), F (N m)\r\n0,1\r\n0.5,-2\r\n1,3.5\r\n",
        "# a comment\n\n  0 ,\t1\n# another\n.5,-2e0\n+1.0,3.5",
    ):
        (tmp_path / "f.csv").write_text(text, encoding="utf-8", newline="")
        assert read_recording(tmp_path / "f.csv") == expected
        user = RecordedUser.from_csv(tmp_path / "f.csv")
        assert (user.t, user.F) == expected


def test_part2_from_a_runaway_start_stops_instead_of_saving_nan(tmp_path):
    """Found by tests/test_fuzz_runs.py on the code before issue 12: Part II on a unit-inertia crank started at
    xdot0 = -1000 rad/s, sampled at 2 kHz behind the supervisor, saved a time series whose stored energy ends in
    nan, with exit 0 ("passive: yes"). Issue 12 made that run stop (one line, exit 3, no output folder). Its nan
    was the controller's wind-up (its anti-windup clipped at the machine's limit, not at [safety]'s 30 N m, so the
    flywheel booked the energy of commands the supervisor cut: docs/reliability.md); since the law knows the
    lower limit, the run ends (exit 0) with every saved value finite."""
    d = base("crank-part2", duration=0.02, mode="sampled", control_rate=2000.0, substeps=1)
    d["machine"] = {"kind": "rotary", "inertia": {"cos": [1.0]}, "x0": 0.0, "xdot0": -1000.0}
    d["user"] = {"kind": "random", "amplitude": 1.0, "bandwidth": 1.0, "components": 2, "seed": 0}
    c = d["controller"]
    c.update(gamma=20.0, energy_margin=1.0, flywheel_inertia=1.0, basis={"kind": "fourier", "size": 1})
    c["bounds"] = {"a_min": 5.0, "b_min": 1.0, "b_max": 3.0}
    c["adaptation"] = {"observer_rate": math.e, "forgetting": 1.0, "gain": 1.0}
    c["training"] = {"v_high": 0.79, "v_low": 0.40, "turns": 1.0, "filter_rate": 1.0}
    c["supervisor"].update(rule="stochastic", threshold=1.0, gamma1=1.0, seed=0, spline_time=0.0, dwell_turns=1.0)
    d["safety"] = {"torque_limit": 30.0, "velocity_limit": 30.0, "force_range": 60.0, "watchdog_timeout": 0.005,
                   "passivity": "tank"}  # fmt: skip
    result, out = cli_run(tmp_path, d)
    assert result.exit_code == 0, result.output
    df = pd.read_parquet(out / "timeseries.parquet")
    assert np.isfinite(df.select_dtypes("number").to_numpy()).all()


@pytest.mark.parametrize("safety", [None, {"torque_limit": 100.0, "passivity": "tank"}])
def test_a_saved_time_series_holds_no_nan(safety, tmp_path):
    """A run's time series is results: no column of it is NaN, with or without the passivity layer (before, a run
    without the layer saved a ``tank_energy`` column of NaN, the level of a tank that is not there)."""
    d = base(duration=0.5)
    if safety is not None:
        d["safety"] = safety
    result = smartgym.simulate(parse_scenario(d))
    result.save(tmp_path / "out")
    df = pd.read_parquet(tmp_path / "out" / "timeseries.parquet")
    assert not df.isna().any().any(), df.columns[df.isna().any()].tolist()
    assert ("tank_energy" in df.columns) == (safety is not None)


def test_a_controller_whose_stored_energy_is_not_finite_is_stopped_and_the_run_says_so(tmp_path):
    """A law whose stored energy becomes infinite while its torque stays finite (a virtual store wound up past
    overflow): the supervisor trips to its safe state on it (engine.safety.actuate, cause "non-finite controller
    output"), so the plant gets its safe torque, and the run stops at the record's infinite stored energy with one
    line naming the stop, exit 3 and no output folder. Before, the supervisor let the finite command through and
    the line blamed the integration step alone."""
    (tmp_path / "broken_store.py").write_text(
        "import math\nfrom smartgym.plugins import CompiledController, kernel\n\n\n@kernel\n"
        "def law(p, t, x, xd, force, y, o, dy, out):\n"
        "    out[0] = -1.0\n    out[1] = 0.0\n    out[2] = xd\n    out[3] = math.inf if t >= 0.05 else 0.0\n\n\n"
        "class BrokenStore(CompiledController):\n    law = law\n"
    )
    d = {
        "name": "broken-store",
        "simulation": {"duration": 0.1, "control_rate": 1000.0, "mode": "sampled"},
        "machine": {"kind": "constant_inertia", "inertia": 1.0, "xdot0": 1.0},
        "user": {"kind": "hill", "a": 5.0, "b": 2.0},
        "controller": {"kind": "plugin", "file": str(tmp_path / "broken_store.py"), "class": "BrokenStore"},
        "safety": {"torque_limit": 40.0, "velocity_limit": 100.0, "force_range": 50.0},
    }
    stop = "the supervisor had stopped the controller at t = 0.05 s: non-finite controller output"
    with pytest.raises(smartgym.DivergenceError, match=stop):  # compiles the plug-in: the CLI's line is then alone
        smartgym.simulate(parse_scenario(d))
    result, out = cli_run(tmp_path, d)
    assert_one_line(result, 3, "error: simulation: the run diverged: stored_energy became inf at t = 0.05 s", out)
    assert stop in result.stderr
