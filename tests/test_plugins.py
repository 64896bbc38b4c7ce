"""Controllers from outside the package (issue 13, item 3): the example plug-in in examples/, the protocol's
refusals, entry-point families, and recompilation on an edit of the plug-in's source."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

import smartgym
from smartgym.cli import cli
from smartgym.plugins import check_family

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "speed_limit.py"
EXAMPLE_SCENARIO = ROOT / "examples" / "speed_limit.toml"


def test_the_example_plugin_settles_where_its_brake_meets_the_user(tmp_path):
    """examples/speed_limit.py's docstring: a - b v = k_d (v - v_max) on J = 1, a = 20, b = 2, k_d = 8,
    v_max = 3, so v = (20 + 24)/(2 + 8) = 4.4 rad/s and T = -k_d (v - v_max) = -11.2 N m."""
    r = smartgym.simulate(EXAMPLE_SCENARIO)
    assert r.timeseries["xdot"].iloc[-1] == pytest.approx(4.4, abs=1e-6)
    assert r.timeseries["motor_torque"].iloc[-1] == pytest.approx(-11.2, abs=1e-5)
    assert r.summary["passivity"]["margin"] >= 0.0 and r.summary["plugin"]["params"] == {"kd": 8.0, "v_max": 3.0}


def test_check_family_passes_the_example():
    report = check_family(f"{EXAMPLE}:SpeedLimit")
    assert report["compiled_vs_source"] <= 1e-12 and report["ledger_residual"] < 1e-6


def test_the_plugin_stays_behind_the_passivity_layer(tmp_path):
    """A plug-in that pushes (T = +30 N m always) gives the user energy unless the layer stands between: with
    the sampled tank on, Part I eq. 7 holds (margin >= 0), without it the margin goes negative."""
    write_plugin(
        tmp_path, "push.py", "Push", "    out[0] = 30.0\n    out[1] = 0.0\n    out[2] = 0.0\n    out[3] = 0.0\n"
    )
    base = {
        "name": "push",
        "simulation": {"duration": 2.0, "control_rate": 1000.0, "mode": "sampled"},
        "machine": {"kind": "constant_inertia", "inertia": 1.0, "xdot0": 1.0},
        "user": {"kind": "hill", "a": 5.0, "b": 2.0},
        "controller": {"kind": "plugin", "file": str(tmp_path / "push.py"), "class": "Push"},
    }
    safety = {"torque_limit": 40.0, "velocity_limit": 100.0, "force_range": 50.0, "passivity": "tank"}
    guarded = smartgym.simulate(smartgym.parse_scenario({**base, "safety": safety}))
    bare = smartgym.simulate(smartgym.parse_scenario(base))
    assert guarded.summary["passivity"]["margin"] >= 0.0
    assert bare.summary["passivity"]["margin"] < -1.0


# -- refusals ----------------------------------------------------------------------------------------------
def write_plugin(folder: Path, name: str, cls: str, body: str, *, header: str = "", compiled: bool = True,
                 signature: str = "p, t, x, xd, force, y, o, dy, out", extra: str = "") -> Path:  # fmt: skip
    deco = "@kernel\n" if compiled else ""
    text = (
        "from smartgym.plugins import CompiledController, kernel\n"
        + header
        + f"\n\n{deco}def law({signature}):\n{body}\n\nclass {cls}(CompiledController):\n    law = law\n{extra}"
    )
    path = folder / name
    path.write_text(text)
    return path


GOOD_BODY = "    out[0] = -xd\n    out[1] = 0.0\n    out[2] = xd * xd\n    out[3] = 0.0\n"


def run_cli(tmp_path: Path, controller: dict):
    scenario = tmp_path / "s.toml"
    lines = ["name = 'p'", "[simulation]", "duration = 0.1", "[machine]", "kind = 'constant_inertia'", "inertia = 1.0",
             "[user]", "kind = 'hill'", "a = 20.0", "b = 2.0", "[controller]"]  # fmt: skip
    for k, v in controller.items():
        if isinstance(v, dict):
            continue
        lines.append(f"{k} = {json.dumps(v)}")
    for k, v in controller.items():
        if isinstance(v, dict):
            lines.append(f"[controller.{k}]")
            lines += [f"{kk} = {json.dumps(vv)}" for kk, vv in v.items()]
    scenario.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["run", str(scenario), "--out", str(out)])
    return result, out


@pytest.mark.parametrize(
    ("case", "key", "fragment"),
    [
        ("missing-file", "controller.file", "file not found"),
        ("no-such-class", "controller.class", "no class 'Nope'"),
        ("not-a-subclass", "controller.class", "not a subclass"),
        ("not-compiled", "controller.file", "is not compiled"),
        ("wrong-signature", "controller.file", "wrong signature"),
        ("writes-outside", "controller.file", "outside its arrays"),
        ("raises", "controller.file", "raised"),
        ("non-finite", "controller.file", "non-finite torque"),
        ("unknown-parameter", "controller.params", "no parameter 'gain'"),
        ("syntax-error", "controller.file", "importing"),
        ("does-not-compile", "controller.file", "does not compile"),
    ],
)
def test_a_plugin_that_breaks_the_protocol_is_refused_in_one_line(tmp_path, case, key, fragment):
    """Each breach gives exit 2, one line ``error: <key>: plug-in <file>:<Class>: ...`` and no output folder."""
    controller = {"kind": "plugin", "file": str(tmp_path / "law.py"), "class": "Law"}
    if case == "missing-file":
        controller["file"] = str(tmp_path / "absent.py")
    elif case == "no-such-class":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY)
        controller["class"] = "Nope"
    elif case == "not-a-subclass":
        (tmp_path / "law.py").write_text("class Law:\n    pass\n")
    elif case == "not-compiled":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY, compiled=False)
    elif case == "wrong-signature":
        write_plugin(tmp_path, "law.py", "Law", "    out[0] = 0.0\n", signature="p, t, x")
    elif case == "writes-outside":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY + "    out[5] = 1.0\n", extra="    outputs = ('e1',)\n")
    elif case == "raises":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY + "    raise ValueError('bad state')\n")
    elif case == "non-finite":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY + "    out[0] = xd / (xd - xd)\n",
                     header="import numpy as np\n")  # fmt: skip
        # uncompiled, 1/0 raises; the protocol check runs the source, so this is the 'raised' path unless the
        # division gives inf: make it numpy's
        (tmp_path / "law.py").write_text((tmp_path / "law.py").read_text().replace("xd / (xd - xd)", "np.inf"))
    elif case == "unknown-parameter":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY, extra="    params = {'kd': 1.0}\n")
        controller["params"] = {"gain": 2.0}
    elif case == "syntax-error":
        (tmp_path / "law.py").write_text("def law(:\n")
    elif case == "does-not-compile":
        write_plugin(tmp_path, "law.py", "Law", GOOD_BODY + "    out[1] = len({})\n")
    result, out = run_cli(tmp_path, controller)
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), lines
    assert fragment in lines[0], lines[0]
    if case != "missing-file":
        assert "plug-in law.py:" in lines[0] or "plug-in law.py:Nope" in lines[0], lines[0]
    assert not out.exists()


# -- entry points and the cache ----------------------------------------------------------------------------
def _subprocess(code: str, env_extra: dict, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, **env_extra}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def test_entry_point_families_load_and_a_broken_one_breaks_nothing(tmp_path):
    """Two installed distributions (dist-info folders on the path, as pip makes them) register a family each
    through the group ``smartgym.families``: a good one (a brake kind of its own) and one whose module raises.
    The good kind runs; the broken one is reported by plugin_errors() and a warning; every built-in still runs."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "acme_family.py").write_text(
        textwrap.dedent("""
        from smartgym.families import Family
        from smartgym.families.isotonic.scenario import SCHEMA as _ISOTONIC

        SCHEMA = {"acme_brake": _ISOTONIC["isotonic"]}
        FAMILY = Family("acme", ("acme_brake",), "acme_family:SCHEMA",
                        "smartgym.families.isotonic.scenario:build", "smartgym.families.isotonic.summary:summarize",
                        assumptions="smartgym.families.isotonic.scenario:assumptions")
    """)
    )
    (site / "broken_family.py").write_text("raise ImportError('the vendor forgot a dependency')\n")
    for dist, target in (("acme", "acme_family"), ("broken", "broken_family")):
        info = site / f"{dist}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text(f"[smartgym.families]\n{dist} = {target}\n")
    code = textwrap.dedent("""
        import json, warnings
        warnings.simplefilter("always")
        import smartgym
        from smartgym.families import plugin_errors, controller_kinds
        s = smartgym.parse_scenario({"name": "e", "simulation": {"duration": 10.0},
            "machine": {"kind": "constant_inertia", "inertia": 1.0}, "user": {"kind": "hill", "a": 20.0, "b": 2.0},
            "controller": {"kind": "acme_brake", "torque": 12.0}})
        r = smartgym.simulate(s)
        p1 = smartgym.load_scenario(smartgym.builtin_path("crank-part1"))
        d = dict(p1.data); d["simulation"] = {**d["simulation"], "duration": 0.2}
        smartgym.simulate(smartgym.parse_scenario(d))
        print(json.dumps({"errors": plugin_errors(), "kinds": controller_kinds(),
                          "v": float(r.timeseries["xdot"].iloc[-1])}))
    """)
    proc = _subprocess(code, {"PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}, tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "acme_brake" in out["kinds"] and "pvfc" in out["kinds"]
    assert len(out["errors"]) == 1 and "broken" in out["errors"][0] and "forgot a dependency" in out["errors"][0]
    assert "failed to load" in proc.stderr  # the warning
    # isotonic: (a - T_0)/b = 4 rad/s, within 4 exp(-b (t - 1)/J) = 2e-7 at t = 10 s (tests/test_baselines.py)
    assert out["v"] == pytest.approx((20.0 - 12.0) / 2.0, abs=1e-6)


def test_editing_a_plugin_recompiles_it(tmp_path):
    """The same file, edited between two processes (its brake gain doubled inside the law): the second run
    follows the edit, v = (a + 2 k_d v_max)/(b + 2 k_d) = (20 + 48)/(2 + 16) = 3.778 rad/s, not the cached
    4.4 of the first (examples/speed_limit.py's steady state)."""
    shutil.copy(EXAMPLE, tmp_path / "speed_limit.py")
    shutil.copy(EXAMPLE_SCENARIO, tmp_path / "speed_limit.toml")
    code = ("import smartgym; r = smartgym.simulate('speed_limit.toml'); "
            "print(float(r.timeseries['xdot'].iloc[-1]))")  # fmt: skip
    first = _subprocess(code, {}, tmp_path)
    assert first.returncode == 0, first.stderr
    assert float(first.stdout.split()[-1]) == pytest.approx(4.4, abs=1e-6)
    src = (tmp_path / "speed_limit.py").read_text()
    (tmp_path / "speed_limit.py").write_text(src.replace("torque = -p[0] * excess", "torque = -2.0 * p[0] * excess"))
    second = _subprocess(code, {}, tmp_path)
    assert second.returncode == 0, second.stderr
    assert float(second.stdout.split()[-1]) == pytest.approx(68.0 / 18.0, abs=1e-6)


def test_a_compiled_law_reads_the_position_as_a_number(tmp_path):
    """The protocol gives the law the measured position x (rad) as a float: a law of x (T = -cos x, a
    position-dependent resistance) runs, and at the first sample (x(0) = 0, at rest) asks for T = -cos 0 = -1 N m.
    The generated adapter passed the engine's (x, cos x, sin x) triple instead, which the probe (on a float) did
    not see: the run failed inside numba's typing."""
    write_plugin(tmp_path, "xlaw.py", "XLaw", "    out[0] = -math.cos(x)\n    out[1] = 0.0\n    out[2] = 0.0\n"
                 "    out[3] = 0.0\n", header="import math\n")  # fmt: skip
    data = {
        "name": "xlaw",
        "simulation": {"duration": 0.05, "control_rate": 1000.0, "mode": "sampled"},
        "machine": {"kind": "constant_inertia", "inertia": 1.0},
        "user": {"kind": "hill", "a": 1.0, "b": 2.0},
        "controller": {"kind": "plugin", "file": str(tmp_path / "xlaw.py"), "class": "XLaw"},
    }
    r = smartgym.simulate(smartgym.parse_scenario(data))
    assert r.timeseries["motor_torque"].iloc[0] == pytest.approx(-1.0, abs=1e-12)
