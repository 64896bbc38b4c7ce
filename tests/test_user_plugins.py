"""User models from outside the package (issue 13, item 3, the user half): the example plug-in user in examples/,
the engine's loops rebuilt on a plug-in user for every crank family, the protocol's refusals, and check_user."""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smartgym
from plugin_users import (
    FAMILIES,
    PART1_HILL,
    ROOT,
    SPEED_LIMIT_PYTHON,
    assert_same_motion,
    builtin_scenario_on,
    closed_loop_matches_simulate,
    final_speed_at_constant_inertia,
    run,
    scenario,
    write_plugin,
)
from smartgym.cli import cli
from smartgym.plugins import check_user

EXAMPLE = ROOT / "examples" / "hill_user.py"
EXAMPLE_SCENARIO = ROOT / "examples" / "hill_user.toml"

#: Part I eq. 4, a(x) - b(x) v, written here from the paper with a(x) = a0 + a1 cos x + a2 sin x and b(x) = b0 +
#: b1 cos x: the Part I user of crank-part1.toml (a = {cos = [20, 4], sin = [2]}, b = {cos = [4, 0.5]}), by a
#: path of its own (math.cos and math.sin of x, not the package's packed Fourier evaluation)
PART1_USER = """
import math

from smartgym.plugins import CompiledUser, kernel


@kernel(inline=True)
def eq4(p, t, x, xd):
    c = math.cos(x)
    return p[0] + p[1] * c + p[2] * math.sin(x) - (p[3] + p[4] * c) * xd


class Part1User(CompiledUser):
    params = {"a0": 20.0, "a1": 4.0, "a2": 2.0, "b0": 4.0, "b1": 0.5}
    force = eq4

    @classmethod
    def rates(cls, params):
        return {"damping": abs(params["b0"]) + abs(params["b1"])}
"""


def part1_user(tmp_path: Path) -> dict:
    return write_plugin(tmp_path, PART1_USER)


# -- the example ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_the_example_user_settles_on_hills_hyperbola_against_an_isotonic_load(mode):
    """examples/hill_user.py with a flat torque-angle curve (t1 = 0) on a constant inertia J = 1 under an isotonic
    load T_L = 6 N m: the speed settles where the person's torque meets the load, Hill's (1938) equation
    (F + a)(v + b) = (F_0 + a) b with a = k F_0, b = k v_max solved for v at F = T_L,
    v* = k v_max (F_0 - T_L)/(T_L + k F_0) = 0.25 * 8 * 14 / (6 + 5) = 28/11 rad/s. Near v* the speed error decays
    as exp(-|F'(v*)| t / J), |F'(v*)| = F_0 k (1 + k) v_max / (v* + k v_max)^2 = 2.42 N m s/rad: 1e-9 after 10 s.
    In the sampled mode the load's torque is the same constant above v_eps, so the equilibrium is the same."""
    data = scenario(
        {"kind": "plugin", "file": str(EXAMPLE), "class": "HillUser", "params": {"t1": 0.0}},
        {"kind": "isotonic", "torque": 6.0},
        duration=10.0,
        mode=mode,
        machine={"kind": "constant_inertia", "inertia": 1.0},
    )
    r = run(data)
    assert r.timeseries["xdot"].iloc[-1] == pytest.approx(28.0 / 11.0, abs=1e-6)
    assert r.timeseries["user_force"].iloc[-1] == pytest.approx(6.0, abs=1e-5)
    assert abs(r.summary["ledger"]["residual_max"]) < (1e-6 if mode == "continuous" else 1e-2)


def test_the_example_scenario_runs_and_check_user_passes_it():
    r = smartgym.simulate(EXAMPLE_SCENARIO)
    assert np.isfinite(r.timeseries[["x", "xdot", "user_force", "motor_torque", "supplied_energy"]].to_numpy()).all()
    assert r.summary["passivity"]["margin"] >= 0.0
    report = check_user(f"{EXAMPLE}:HillUser")
    assert report["compiled_vs_source"] <= 1e-12 and report["ledger_residual"] < 1e-6
    # the slope at rest, T_0 (1 + k)/(k v_max) = 24 * 1.25 / 2 = 15 N m s/rad (the example's docstring), bounds
    # what the checker measures at random points and is what the class declares
    assert report["rates"]["damping"] == pytest.approx(15.0)
    assert 0.0 < report["measured_damping"] <= 15.0 * (1 + 1e-3)


# -- the loops of every crank family on a plug-in user -------------------------------------------------------
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_a_plugin_user_equal_to_a_builtin_one_runs_as_it_does(tmp_path, family, mode):
    """The Part I user written as a plug-in from eq. 4 (PART1_USER) against the built-in Hill user of the same
    a(x), b(x): the two runs are the same motion to round-off (the two evaluate cos and sin by different paths),
    in every column; so the family's loops rebuilt on the plug-in (its law, its update, the plant, the ledger)
    are its own loops with another user."""
    controller, extra = FAMILIES[family]
    plugin = run(scenario(part1_user(tmp_path), controller, mode=mode, **extra))
    builtin = run(scenario(PART1_HILL, controller, mode=mode, **extra))
    assert list(plugin.timeseries.columns) == list(builtin.timeseries.columns)
    assert_same_motion(plugin.timeseries, builtin.timeseries)


@pytest.mark.parametrize(
    ("name", "why"),
    [
        (
            "crank-part2",
            "Part II's self-optimizing family integrates its information matrix in closed form "
            "(split_steps): its continuous loop",
        ),
        ("kapadia-sec6", "RISE with its online extremum search (Kapadia et al.)"),
    ],
)
def test_part_two_and_rise_run_on_a_plugin_user(tmp_path, name, why):
    """The built-in scenario's controller, rebuilt on the plug-in Part I user, runs as on the built-in Hill user of
    the same surface, to round-off."""
    builtin, plugin = builtin_scenario_on(name, part1_user(tmp_path))
    assert_same_motion(plugin.timeseries, builtin.timeseries, ("xdot", "user_force", "motor_torque"), why)


def test_a_plugin_user_under_a_plugin_controller(tmp_path):
    """examples/speed_limit.py's brake against the plug-in Part I user at constant inertia, with a and b constant
    (a1 = a2 = b1 = 0: F = 20 - 4 v): a - b v = k_d (v - v_max), v = (20 + 8 * 3)/(4 + 8) = 11/3 rad/s."""
    user = part1_user(tmp_path) | {"params": {"a1": 0.0, "a2": 0.0, "b1": 0.0}}
    controller = {"kind": "plugin", "file": str(ROOT / "examples" / "speed_limit.py"), "class": "SpeedLimit"}
    for mode in ("continuous", "sampled"):
        assert final_speed_at_constant_inertia(user, controller, mode) == pytest.approx(11.0 / 3.0, abs=1e-6), mode


def test_a_plugin_user_under_a_python_plugin_controller(tmp_path):
    """The Python twin of the speed limiter (examples/speed_limit_python.py, sampled mode: its loop closed in Python
    on the user's generated kernels) against the same plug-in user: the same v = (20 + 8 * 3)/(4 + 8) = 11/3."""
    user = part1_user(tmp_path) | {"params": {"a1": 0.0, "a2": 0.0, "b1": 0.0}}
    assert final_speed_at_constant_inertia(user, SPEED_LIMIT_PYTHON, "sampled") == pytest.approx(11.0 / 3.0, abs=1e-6)


def test_the_virtual_machine_runs_a_plugin_user(tmp_path):
    """Runtime + VirtualMachine closed in Python on the plug-in user reproduce simulate() in the sampled mode, to
    the bit (both run the same compiled period and the same generated crank_advance)."""
    closed_loop_matches_simulate(
        scenario(part1_user(tmp_path), {"kind": "isotonic", "torque": 6.0}, mode="sampled", duration=0.5)
    )


# -- refusals -----------------------------------------------------------------------------------------------
def write_user(folder: Path, body: str, *, signature="p, t, x, xd", compiled=True, extra="") -> Path:
    deco = "@kernel\n" if compiled else ""
    text = ("import math\n\nfrom smartgym.plugins import CompiledUser, PythonUser, kernel\n\n\n"
            f"{deco}def force({signature}):\n{textwrap.indent(body, '    ')}\n\n\n"
            f"class Person(CompiledUser):\n    params = {{'a': 5.0}}\n    force = force\n{extra}")  # fmt: skip
    path = folder / "person.py"
    path.write_text(text)
    return path


def run_cli(tmp_path: Path, user: dict, machine: str = "kind = 'constant_inertia'\ninertia = 1.0") -> tuple:
    lines = ["name = 'p'", "[simulation]", "duration = 0.1", "[machine]", machine, "[user]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in user.items() if not isinstance(v, dict)]
    for k, v in user.items():
        if isinstance(v, dict):
            lines += [f"[user.{k}]"] + [f"{kk} = {json.dumps(vv)}" for kk, vv in v.items()]
    lines += ["[controller]", "kind = 'isotonic'", "torque = 1.0"]
    (tmp_path / "s.toml").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["run", str(tmp_path / "s.toml"), "--out", str(out)])
    return result, out


@pytest.mark.parametrize(
    ("case", "key", "fragment"),
    [
        ("no-such-class", "user.class", "no class 'Nope'"),
        ("not-a-subclass", "user.class", "not a subclass of smartgym.plugins.CompiledUser or PythonUser"),
        ("not-compiled", "user.file", "is not compiled"),
        ("wrong-signature", "user.file", "wrong signature"),
        ("reads-outside", "user.file", "reads outside its parameters"),
        ("raises", "user.file", "raised ValueError"),
        ("non-finite", "user.file", "not finite"),
        ("not-a-number", "user.file", "not a number"),
        ("unknown-parameter", "user.params", "no parameter 'gain'"),
        ("bad-rates", "user.file", "rates(params)['damping']"),
        ("too-fast", "user.class", "too fast for the integration step"),
    ],
)
def test_a_plugin_user_that_breaks_the_protocol_is_refused_in_one_line(tmp_path, case, key, fragment):
    """Each breach gives exit 2, one line ``error: <key>: ...`` naming the plug-in, and no output folder."""
    user = {"kind": "plugin", "file": str(tmp_path / "person.py"), "class": "Person"}
    good = "return p[0] - 2.0 * xd"
    if case == "no-such-class":
        write_user(tmp_path, good)
        user["class"] = "Nope"
    elif case == "not-a-subclass":
        (tmp_path / "person.py").write_text("class Person:\n    pass\n")
    elif case == "not-compiled":
        write_user(tmp_path, good, compiled=False)
    elif case == "wrong-signature":
        write_user(tmp_path, "return p[0]", signature="p, t")
    elif case == "reads-outside":
        write_user(tmp_path, "return p[0] + p[1] - 2.0 * xd")
    elif case == "raises":
        write_user(tmp_path, "if xd > 0.5:\n    raise ValueError('too fast for me')\nreturn p[0]")
    elif case == "non-finite":
        write_user(tmp_path, "return p[0] if xd == 0.0 else math.inf")
    elif case == "not-a-number":
        write_user(tmp_path, "return (p[0], xd)")
    elif case == "unknown-parameter":
        write_user(tmp_path, good)
        user["params"] = {"gain": 2.0}
    elif case == "bad-rates":
        write_user(tmp_path, good, extra="\n    @classmethod\n    def rates(cls, params):\n"
                   "        return {'damping': -1.0}\n")  # fmt: skip
    elif case == "too-fast":
        # a damping of 2000 N m s/rad on J = 1 is a rate of 2000 1/s: x the 1 ms step = 2 > 0.5 (build.MAX_RATE_STEP)
        write_user(tmp_path, "return p[0] - 2000.0 * xd", extra="\n    @classmethod\n    def rates(cls, params):\n"
                   "        return {'damping': 2000.0}\n")  # fmt: skip
    result, out = run_cli(tmp_path, user)
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), lines
    assert fragment in lines[0], lines[0]
    if case != "too-fast":
        assert "plug-in person.py:" in lines[0], lines[0]
    assert not out.exists()


def test_a_plugin_user_on_the_elbow_is_refused(tmp_path):
    """The elbow's user is a stimulated muscle whose torque follows the pulse width, not a force of (t, x, xd):
    a plug-in user there names user.kind and what the elbow's controller takes."""
    write_user(tmp_path, "return p[0]")
    data = smartgym.load_scenario(smartgym.builtin_path("elbow-icl")).data
    data = json.loads(json.dumps(data)) | {"user": {"kind": "plugin", "file": str(tmp_path / "person.py"),
                                                    "class": "Person"}}  # fmt: skip
    from smartgym.build import build

    with pytest.raises(smartgym.ScenarioError, match=r"^user.kind: is 'plugin', but controller.kind = 'icl\w*' takes"):
        build(smartgym.parse_scenario(data))


def test_check_user_refuses_a_slope_steeper_than_declared(tmp_path):
    """A person F = 5 - 2 xd has the slope -dF/dxd = 2 everywhere; declaring no rates (damping 0) hides it from
    the step check, which check_user tells."""
    write_user(tmp_path, "return p[0] - 2.0 * xd")
    with pytest.raises(smartgym.plugins.PluginError, match=r"slope -dF/dxd reaches 2 N m s/rad"):
        check_user(f"{tmp_path / 'person.py'}:Person")


def test_editing_a_plugin_user_recompiles_it(tmp_path):
    """The same file, edited between two processes (the example's curvature k written into the kernel as 0.5):
    the second run follows the edit. Isotonic T_L = 6 on J = 1 with t1 = 0 (Hill's equation solved for v, the
    example's docstring): v* = k v_max (F_0 - T_L)/(T_L + k F_0), 28/11 at k = 0.25, then 4 * 14 / 16 = 3.5."""
    import subprocess
    import sys

    shutil.copy(EXAMPLE, tmp_path / "hill_user.py")
    data = scenario({"kind": "plugin", "file": "hill_user.py", "class": "HillUser", "params": {"t1": 0.0}},
                    {"kind": "isotonic", "torque": 6.0}, duration=10.0,
                    machine={"kind": "constant_inertia", "inertia": 1.0})  # fmt: skip
    code = ("import json, smartgym; r = smartgym.simulate(smartgym.parse_scenario(json.loads(open('s.json').read()),"
            " base_dir='.')); print(float(r.timeseries['xdot'].iloc[-1]))")  # fmt: skip
    (tmp_path / "s.json").write_text(json.dumps(data))

    def once():
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=600)
        assert proc.returncode == 0, proc.stderr
        return float(proc.stdout.split()[-1])

    assert once() == pytest.approx(28.0 / 11.0, abs=1e-6)
    src = (tmp_path / "hill_user.py").read_text()
    (tmp_path / "hill_user.py").write_text(src.replace("    k = p[K]\n", "    k = 0.5\n"))
    assert once() == pytest.approx(3.5, abs=1e-6)
