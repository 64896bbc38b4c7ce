"""The Python level of plug-in user models (issue 13, item 3): a :class:`smartgym.plugins.PythonUser` (a plain
``force`` method) runs where a compiled plug-in user runs (its force called through numba's object mode from the same
generated loops), equals the built-in user it restates, and is refused in one line when it breaks the protocol."""

from __future__ import annotations

import json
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

EXAMPLE = ROOT / "examples" / "hill_user_python.py"
EXAMPLE_SCENARIO = ROOT / "examples" / "hill_user_python.toml"

#: Part I eq. 4, F = a(x) - b(x) v with a(x) = a0 + a1 cos x + a2 sin x and b(x) = b0 + b1 cos x, written here from
#: the paper as a plain method: the Part I user of crank-part1.toml (a = {cos = [20, 4], sin = [2]}, b = {cos = [4,
#: 0.5]}), by a path of its own (math.cos and math.sin of x, not the package's packed Fourier evaluation)
PART1_USER = """
import math

from smartgym.plugins import PythonUser


class Part1User(PythonUser):
    params = {"a0": 20.0, "a1": 4.0, "a2": 2.0, "b0": 4.0, "b1": 0.5}

    def force(self, t, x, xd):
        c = math.cos(x)
        return self.a0 + self.a1 * c + self.a2 * math.sin(x) - (self.b0 + self.b1 * c) * xd

    @classmethod
    def rates(cls, params):
        return {"damping": abs(params["b0"]) + abs(params["b1"])}
"""
DYNAMIC_DAMPING = FAMILIES["dynamic_damping"][0]


def part1_user(tmp_path: Path) -> dict:
    return write_plugin(tmp_path, PART1_USER)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_a_python_user_equal_to_the_builtin_hill_user_runs_as_it_does(tmp_path, family, mode):
    """The Part I user written as a PythonUser from eq. 4 (PART1_USER) against the built-in Hill user of the same
    a(x), b(x), under each crank family of tests/test_user_plugins.py (dynamic damping, PVFC: Part I; isokinetic,
    isotonic): the same motion to round-off in every column (cos and sin are evaluated by different paths), so the
    loops run the Python force at every RK4 stage as they run a compiled one."""
    controller, extra = FAMILIES[family]
    a = run(scenario(part1_user(tmp_path), controller, mode=mode, **extra)).timeseries
    b = run(scenario(PART1_HILL, controller, mode=mode, **extra)).timeseries
    assert list(a.columns) == list(b.columns)
    assert_same_motion(a, b)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_the_python_example_settles_on_hills_hyperbola_against_an_isotonic_load(mode):
    """examples/hill_user_python.py with a flat torque-angle curve (t1 = 0) on a constant inertia J = 1 under an
    isotonic load T_L = 6 N m (the derivation of tests/test_user_plugins.py for its compiled twin): Hill's (1938)
    equation solved for v at F = T_L, v* = k v_max (F_0 - T_L)/(T_L + k F_0) = 0.25 * 8 * 14 / (6 + 5) = 28/11
    rad/s, reached to 1e-9 after 10 s (the error decays as exp(-2.42 t))."""
    data = scenario(
        {"kind": "plugin", "file": str(EXAMPLE), "class": "HillUserPython", "params": {"t1": 0.0}},
        {"kind": "isotonic", "torque": 6.0},
        duration=10.0,
        mode=mode,
        machine={"kind": "constant_inertia", "inertia": 1.0},
    )
    r = run(data)
    assert r.timeseries["xdot"].iloc[-1] == pytest.approx(28.0 / 11.0, abs=1e-6)
    assert r.timeseries["user_force"].iloc[-1] == pytest.approx(6.0, abs=1e-5)
    assert abs(r.summary["ledger"]["residual_max"]) < (1e-6 if mode == "continuous" else 1e-2)


def test_the_python_example_scenario_runs_and_check_user_passes_it():
    """The example's scenario runs finite and passive; check_user passes it, its "compiled" force (the object-mode
    call) equal to the method itself, and its declared slope at rest T_0 (1 + k)/(k v_max) = 24 * 1.25 / 2 = 15
    N m s/rad (examples/hill_user.py's docstring) bounding the measured one."""
    r = smartgym.simulate(EXAMPLE_SCENARIO)
    assert np.isfinite(r.timeseries[["x", "xdot", "user_force", "motor_torque", "supplied_energy"]].to_numpy()).all()
    assert r.summary["passivity"]["margin"] >= 0.0
    report = check_user(f"{EXAMPLE}:HillUserPython")
    assert report["compiled_vs_source"] == 0.0 and report["ledger_residual"] < 1e-6
    assert report["rates"]["damping"] == pytest.approx(15.0)
    assert 0.0 < report["measured_damping"] <= 15.0 * (1 + 1e-3)


def test_a_python_user_under_a_python_plugin_controller(tmp_path):
    """Both levels in Python (examples/speed_limit_python.py, its loop closed in Python on the Python user's
    kernels) with a and b constant (a1 = a2 = b1 = 0: F = 20 - 4 v): the brake's equilibrium a - b v = k_d (v -
    v_max), v = (20 + 8 * 3)/(4 + 8) = 11/3 rad/s (examples/speed_limit.py's docstring)."""
    user = part1_user(tmp_path) | {"params": {"a1": 0.0, "a2": 0.0, "b1": 0.0}}
    assert final_speed_at_constant_inertia(user, SPEED_LIMIT_PYTHON, "sampled") == pytest.approx(11.0 / 3.0, abs=1e-6)


def test_runtime_and_virtual_machine_run_a_python_user(tmp_path):
    """Runtime + VirtualMachine closed in Python on the Python user reproduce simulate() in the sampled mode, to
    the bit (both run the same compiled period and the same generated crank_advance)."""
    closed_loop_matches_simulate(scenario(part1_user(tmp_path), DYNAMIC_DAMPING, mode="sampled", duration=0.5))


# -- refusals -----------------------------------------------------------------------------------------------
def write_user(folder: Path, body: str, *, signature="self, t, x, xd") -> Path:
    text = ("import math\n\nfrom smartgym.plugins import PythonUser\n\n\n"
            "class Person(PythonUser):\n    params = {'a': 5.0}\n\n"
            f"    def force({signature}):\n{textwrap.indent(body, '        ')}\n")  # fmt: skip
    path = folder / "person.py"
    path.write_text(text)
    return path


ISOTONIC = "kind = 'isotonic'\ntorque = 1.0"


def run_cli(tmp_path: Path, *, duration=0.1, mode="continuous", controller=ISOTONIC, params: dict | None = None):
    lines = ["name = 'p'", "[simulation]", f"duration = {duration}", f"mode = '{mode}'", "[machine]",
             "kind = 'constant_inertia'", "inertia = 1.0", "xdot0 = 1.0", "[user]", "kind = 'plugin'",
             f"file = {json.dumps(str(tmp_path / 'person.py'))}", "class = 'Person'"]  # fmt: skip
    lines += ["[user.params]", *(f"{k} = {v}" for k, v in params.items())] if params else []
    lines += ["[controller]", controller]
    (tmp_path / "s.toml").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["run", str(tmp_path / "s.toml"), "--out", str(out)])
    return result, out


@pytest.mark.parametrize(
    ("case", "key", "fragment"),
    [
        ("wrong-signature", "user.file", "wrong signature or types"),
        ("raises-at-loading", "user.file", "raised ZeroDivisionError at t = 0"),
        ("not-a-number", "user.file", "not a number (the protocol: force(self, t, x, xd) -> N m)"),
        ("non-finite-at-loading", "user.file", "not finite"),
        ("unknown-parameter", "user.params", "no parameter 'gain'"),
    ],
)
def test_a_python_user_that_breaks_the_protocol_at_loading_is_refused_in_one_line(tmp_path, case, key, fragment):
    """Each breach the probe at loading finds gives exit 2, one line ``error: <key>: ...`` naming the plug-in, and
    no output folder."""
    good = "return self.a - 2.0 * xd"
    if case == "wrong-signature":
        write_user(tmp_path, "return self.a", signature="self, t")
    elif case == "raises-at-loading":
        write_user(tmp_path, "return self.a / t")
    elif case == "not-a-number":
        write_user(tmp_path, "return (self.a, xd)")
    elif case == "non-finite-at-loading":
        write_user(tmp_path, "return self.a if xd == 0.0 else math.inf")
    elif case == "unknown-parameter":
        write_user(tmp_path, good)
    result, out = run_cli(tmp_path, params={"gain": 2.0} if case == "unknown-parameter" else None)
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), lines
    assert fragment in lines[0] and "plug-in person.py:Person" in lines[0], lines[0]
    assert not out.exists()


PYTHON_BRAKE = f"kind = 'plugin'\nfile = {json.dumps(str(ROOT / 'examples' / 'speed_limit_python.py'))}\nclass = 'SpeedLimitPython'"


@pytest.mark.parametrize(
    ("mode", "controller"),
    [
        ("continuous", "kind = 'isotonic'\ntorque = 1.0"),
        ("sampled", "kind = 'isotonic'\ntorque = 1.0"),
        ("sampled", PYTHON_BRAKE),
    ],  # fmt: skip
    ids=["continuous", "sampled", "python-controller"],
)
def test_a_python_user_that_raises_mid_run_ends_in_one_line(tmp_path, mode, controller):
    """A force that passes the probe (finite at t = 0, 0.5, 2 and 30 s) but raises from t = 3 s on ends the run
    with one line naming the plug-in, what it raised and when: exit 2, no traceback, no output folder."""
    write_user(tmp_path, "if 3.0 <= t < 4.0:\n    raise RuntimeError('tired')\nreturn self.a - 2.0 * xd")
    result, out = run_cli(tmp_path, duration=3.5, mode=mode, controller=controller)
    assert result.exit_code == 2, result.output
    # stderr: the progress lines (one every 10% when it is not a terminal), then the error, alone on its line
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("simulating p: ")]
    assert len(lines) == 1 and lines[0].startswith("error: user.class: plug-in person.py:Person: its force raised "
                                                   "RuntimeError at t = 3"), lines  # fmt: skip
    assert "tired" in lines[0] and "Traceback" not in result.stderr
    assert not out.exists()


def test_a_python_user_non_finite_mid_run_is_a_divergence(tmp_path):
    """A force finite where the probe looks but nan from t = 3 s on is caught by the engine's divergence check,
    at t = 3 s: exit 3 (the CLI's code for a run that diverged), one line, no output folder."""
    write_user(tmp_path, "if 3.0 <= t < 4.0:\n    return math.nan\nreturn self.a - 2.0 * xd")
    result, out = run_cli(tmp_path, duration=3.5)
    assert result.exit_code == 3, result.output
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("simulating p: ")]
    assert len(lines) == 1 and lines[0].startswith("error: simulation: the run diverged: "), lines
    assert "at t = 3" in lines[0], lines[0]
    assert not out.exists()


@pytest.mark.parametrize("name", ["crank-part2", "kapadia-sec6"])
def test_part_two_and_rise_run_on_a_python_user(tmp_path, name):
    """The built-in scenario's controller (Part II's self-optimizing family, its continuous loop split; RISE with
    its extremum search) rebuilt on the eq. 4 PythonUser runs as on the built-in Hill user of the same surface,
    to round-off."""
    builtin, plugin = builtin_scenario_on(name, part1_user(tmp_path))
    assert_same_motion(plugin.timeseries, builtin.timeseries, ("xdot", "user_force", "motor_torque"))
