"""Logs off line (smartgym.logs): a recorded session replayed through a controller, and the Hill user identified."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import smartgym
from output_contract import check_output
from smartgym.cli import cli

_channels = itertools.count()


def _saved_session(tmp_path_factory, scenario, overrides, force_sensor="absent"):
    """A 1 s session of ``scenario`` at 250 Hz on the CiA 402 emulator (virtual bus), saved."""
    pytest.importorskip("canopen")
    from smartgym.hardware.bus import open_bus
    from smartgym.hardware.drive import CiA402Drive
    from smartgym.hardware.emulator import CiA402Emulator
    from smartgym.hardware.session import run_session, save_record
    from smartgym.hardware.units import DriveSettings

    settings = DriveSettings(node_id=9, counts_per_revolution=4096, gear_ratio=10.0, rated_torque=200.0,
                             heartbeat_period=0.05, force_sensor=force_sensor)  # fmt: skip
    channel = f"logs-{next(_channels)}"
    runtime = smartgym.Runtime.from_scenario(scenario, overrides)
    machine = smartgym.VirtualMachine.from_scenario(scenario, overrides)
    emulator = CiA402Emulator(open_bus("virtual", channel), machine, settings, sync_timeout=0.5)
    try:
        drive = CiA402Drive(open_bus("virtual", channel), settings, silence_limit=50)
        record = run_session(runtime, drive, rate=250.0, duration=1.0, realtime=False, miss_limit=250)
    finally:
        emulator.close()
    assert record.ended == "duration"
    out = tmp_path_factory.mktemp("logs") / "session"
    save_record(record, out, {}, runtime, runtime.scenario)
    return out


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory):
    """crank-part1's dynamic damping (Part I eq. 35), no force channel."""
    return _saved_session(tmp_path_factory, "crank-part1", ["simulation.control_rate=250.0", "simulation.duration=1.0"])


def test_replaying_a_session_through_its_own_scenario_gives_back_its_torques(session_dir, tmp_path):
    """The reference is the session's own record: smartgym.logs.replay's docstring derives why the replayed torques
    are the recorded ones to round-off (the same deterministic runtime step on the same float64 measurements at the
    same times); Parquet keeps float64, so they are equal. The folder keeps the output contract."""
    out = tmp_path / "replay"
    result = CliRunner().invoke(cli, ["replay", str(session_dir), "--out", str(out)])
    assert result.exit_code == 0, (result.output, result.exception)
    df = pd.read_parquet(out / "timeseries.parquet")
    recorded = pd.read_parquet(session_dir / "timeseries.parquet")["motor_torque"].to_numpy()
    assert len(df) == 250 and np.abs(recorded).max() > 0.1
    np.testing.assert_array_equal(df["recorded_torque"].to_numpy(), recorded)
    np.testing.assert_allclose(df["motor_torque"].to_numpy(), recorded, rtol=0, atol=1e-12)
    assert json.loads((out / "summary.json").read_text())["replay"]["torque_max_abs_difference"] <= 1e-12
    check_output(out)


def test_replaying_a_rise_session_gives_back_its_torques_through_the_force_channel(tmp_path_factory, tmp_path):
    """RISE (Kapadia et al.) reads the user's torque (TPDO3) and its extremum search fires events at sample times:
    replayed on the recorded force at the recorded times, the torques are the recorded ones (replay's docstring)."""
    overrides = ["simulation.control_rate=250.0", "simulation.duration=1.0", "reference.settle_time=0.3",
                 "reference.average_time=0.1"]  # fmt: skip
    session = _saved_session(tmp_path_factory, "kapadia-sec6", overrides, force_sensor="tpdo")
    out = tmp_path / "replay"
    result = CliRunner().invoke(cli, ["replay", str(session), "--out", str(out)])
    assert result.exit_code == 0, (result.output, result.exception)
    df = pd.read_parquet(out / "timeseries.parquet")
    assert np.abs(df["user_force"]).max() > 1.0  # the force channel carried the user's torque
    np.testing.assert_allclose(df["motor_torque"], df["recorded_torque"], rtol=0, atol=1e-12)


def test_replaying_through_another_controller_runs_that_controller(session_dir, tmp_path):
    """PVFC (Part I Theorem 1) in place of dynamic damping on the same measurements: not the recorded torques (the
    replay runs the controller it is given), and the same torques as that runtime stepped here on the log."""
    out = tmp_path / "replay"
    result = CliRunner().invoke(cli, ["replay", str(session_dir), "--controller", "crank-part1", "--set",
                                      "controller.kind=pvfc", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, (result.output, result.exception)
    df = pd.read_parquet(out / "timeseries.parquet")
    assert np.abs(df["motor_torque"] - df["recorded_torque"]).max() > 1e-3
    log = pd.read_parquet(session_dir / "timeseries.parquet")
    runtime = smartgym.Runtime.from_scenario(
        "crank-part1", ["controller.kind=pvfc", "simulation.control_rate=250.0", "simulation.duration=1.0"]
    )
    mine = [runtime.step(r.t, r.x, r.xdot, r.user_force, fresh=bool(r.fresh)) for r in log.itertuples()]
    np.testing.assert_array_equal(df["motor_torque"].to_numpy(), mine)


def test_replay_refuses_a_missing_log_with_one_line(tmp_path):
    result = CliRunner().invoke(cli, ["replay", str(tmp_path / "nothing"), "--controller", "crank-part1", "--out",
                                      str(tmp_path / "out")])  # fmt: skip
    assert result.exit_code == 2 and result.stderr.startswith("error: LOG: ") and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def _hill_log(path, velocity, noise=0.5, seed=1, rate=100.0, duration=120.0):
    """A log of crank-part1's Hill user (its model in smartgym.users: HillUser.hill) at the velocities
    ``velocity(t)``, its force read by a sensor with Gaussian noise of ``noise`` N m."""
    from smartgym.build import build
    from smartgym.scenarios import load_scenario

    sc = load_scenario(smartgym.builtin_path("crank-part1"))
    user = build(sc).loop.user
    t = np.arange(int(rate * duration)) / rate
    v = velocity(t)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / rate)])
    f = np.array([float(user.hill(xi, vi)) for xi, vi in zip(x, v, strict=True)])
    f = f + np.random.default_rng(seed).normal(0.0, noise, f.size)
    pd.DataFrame({"t": t, "x": x, "xdot": v, "F": f}).to_csv(path, index=False, float_format="%.17g")
    return sc.data["user"]


def test_identify_recovers_the_hill_user_within_its_confidence(tmp_path):
    """The truth is the scenario's user, a = 20 + 4 cos x + 2 sin x N m, b = 4 + 0.5 cos x N m s/rad (crank-part1,
    Part I eq. 4), sampled at speeds that vary at every angle. With Gaussian errors of known sigma the fit's
    coefficients are unbiased with the covariance sigma^2 (A^T A)^-1 (Gauss-Markov): each lies within 3.5 of its
    standard errors of the truth (a two-sided 99.95% band, 10 coefficients), and the residual's std is sigma to
    within a few percent (n = 12000)."""
    log, out = tmp_path / "log.csv", tmp_path / "fit.json"
    truth = _hill_log(log, lambda t: 2.0 + 1.2 * np.sin(0.37 * t) + 0.4 * np.sin(1.9 * t))
    result = CliRunner().invoke(cli, ["identify", str(log), "--out", str(out)])
    assert result.exit_code == 0, (result.output, result.exception)
    assert result.stdout.startswith("a(x) [N m], 95%: cos = [")
    fit = json.loads(out.read_text())
    for name in ("a", "b"):
        spec = truth[name]
        cos = list(spec["cos"]) if isinstance(spec, dict) else [spec]
        sin = list(spec.get("sin", [])) if isinstance(spec, dict) else []
        cos, sin = cos + [0.0] * (3 - len(cos)), sin + [0.0] * (2 - len(sin))
        got = np.array(fit[name]["cos"] + fit[name]["sin"])
        se = np.array(fit[name]["cos_se"] + fit[name]["sin_se"])
        assert np.all(np.abs(got - np.array(cos + sin)) <= 3.5 * se), (name, got, se)
        assert np.all(se < 0.05)  # the log is informative: the intervals are narrow
    assert fit["residual_std"] == pytest.approx(0.5, rel=0.05)


def test_identify_refuses_a_log_at_one_velocity_per_angle(tmp_path):
    """At a constant speed a(x) and b(x) xdot are the same function of x: the fit cannot tell them apart."""
    log = tmp_path / "log.csv"
    _hill_log(log, lambda t: np.full_like(t, 2.0))
    result = CliRunner().invoke(cli, ["identify", str(log)])
    assert result.exit_code == 2, (result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: LOG: a and b cannot be told apart"), result.stderr


@pytest.mark.parametrize(("args", "key"), [(["--harmonics", "-1"], "--harmonics"), (["--level", "1.5"], "--level")])
def test_identify_refuses_bad_options(tmp_path, args, key):
    log = tmp_path / "log.csv"
    pd.DataFrame({"t": [0.0, 1.0], "x": [0.0, 1.0], "xdot": [1.0, 1.0], "F": [1.0, 1.0]}).to_csv(log, index=False)
    result = CliRunner().invoke(cli, ["identify", str(log), *args])
    assert result.exit_code == 2 and result.stderr.startswith(f"error: {key}: "), result.stderr
