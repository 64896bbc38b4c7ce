"""Python plug-in controllers (issue 13, item 3, the slow level: smartgym.plugins.PythonController): the example in
examples/ against its compiled twin, the passivity layer between it and the plant, the protocol's refusals, and
the command line's output folder."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smartgym
from output_contract import check_output
from smartgym.cli import cli
from smartgym.scenarios import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "speed_limit_python.py"
EXAMPLE_SCENARIO = ROOT / "examples" / "speed_limit_python.toml"
COMPILED_SCENARIO = ROOT / "examples" / "speed_limit.toml"


def scenario(controller: dict, duration: float = 2.0, mode: str = "sampled", **extra) -> smartgym.Scenario:
    sim = {"duration": duration, "control_rate": 1000.0} | ({"mode": mode} if mode else {})
    return smartgym.parse_scenario(
        {
            "name": "python-plugin",
            "simulation": sim,
            "machine": {"kind": "constant_inertia", "inertia": 1.0, "xdot0": 1.0},
            "user": {"kind": "hill", "a": 20.0, "b": 2.0},
            "controller": {"kind": "plugin"} | controller,
        }
        | extra
    )


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text("from smartgym.plugins import PythonController, CompiledController, kernel\n" +
                    textwrap.dedent(text))  # fmt: skip
    return path


def test_the_python_example_is_its_compiled_twin_and_settles_at_the_analytic_speed():
    """examples/speed_limit_python.py is examples/speed_limit.py's law in plain Python. Both run the same compiled
    pieces (the sample, the supervisor, the actuator, the plant's RK4 substeps) in the same order, and the law is
    the same sequence of IEEE double operations (a subtraction, a comparison, a product; numba compiles without
    fastmath), so the records agree to the bit; the test allows 1e-12 relative for a platform whose libm differs.
    The steady state: a - b v = k_d (v - v_max) on J = 1, a = 20, b = 2, k_d = 8, v_max = 3, so v = 44/10 = 4.4
    rad/s and T = -k_d (v - v_max) = -11.2 N m (examples/speed_limit.py's docstring)."""
    py = smartgym.simulate(EXAMPLE_SCENARIO)
    compiled = smartgym.simulate(smartgym.load_scenario(COMPILED_SCENARIO, ["simulation.mode=sampled"]))
    assert list(py.timeseries.columns) == list(compiled.timeseries.columns)
    a, b = py.timeseries.to_numpy(), compiled.timeseries.to_numpy()
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True)
    assert py.timeseries["xdot"].iloc[-1] == pytest.approx(4.4, abs=1e-6)
    assert py.timeseries["motor_torque"].iloc[-1] == pytest.approx(-11.2, abs=1e-5)
    assert py.summary["plugin"]["name"] == "speed_limit_python.py:SpeedLimitPython"
    assert py.summary["plugin"]["params"] == {"kd": 8.0, "v_max": 3.0} and py.summary["passivity"]["passive"]


STATEFUL_COMPILED = """
@kernel(inline=True)
def leaky_law(p, t, x, xd, force, y, o, dy, out):
    out[0] = -p[0] * y[o]
    out[1] = 0.0
    out[2] = p[0] * y[o] * xd
    out[3] = 0.5 * y[o + 1] * y[o + 1]
    out[4] = y[o]
    dy[o] = xd - p[1] * y[o]
    dy[o + 1] = -y[o + 1] + 0.1 * t

class Leaky(CompiledController):
    params = {"k": 3.0, "lam": 2.0}
    states = ("s", "w")
    initial = {"w": 0.5}
    outputs = ("s_out",)
    law = leaky_law
"""

STATEFUL_PYTHON = """
class Leaky(PythonController):
    params = {"k": 3.0, "lam": 2.0}
    states = ("s", "w")
    initial = {"w": 0.5}
    outputs = ("s_out",)

    def law(self, t, x, xd, force, z):
        s, w = z
        return -self.k * s, 0.0, self.k * s * xd, 0.5 * w * w, (xd - self.lam * s, -w + 0.1 * t), (s,)
"""


def test_a_python_law_with_states_is_integrated_as_a_compiled_one(tmp_path):
    """A law with two states (a leaky integral of the speed and a forced decay) written at both levels: the
    Python loop steps z by controller_rk4_step's RK4, stage for stage, so both records agree to round-off (the
    same operations in the same order; 1e-12 relative allowed, as above). The states are exercised: the
    integral's torque is not zero, and the stored energy 0.5 w^2 changes."""
    comp = write(tmp_path, "leaky_c.py", STATEFUL_COMPILED)
    pyth = write(tmp_path, "leaky_p.py", STATEFUL_PYTHON)
    a = smartgym.simulate(scenario({"file": str(pyth), "class": "Leaky"})).timeseries
    b = smartgym.simulate(scenario({"file": str(comp), "class": "Leaky"})).timeseries
    np.testing.assert_allclose(a.to_numpy(), b.to_numpy(), rtol=1e-12, atol=1e-12, equal_nan=True)
    assert np.max(np.abs(a["motor_torque"])) > 0.1 and np.ptp(a["stored_energy"] - 0.5 * a["xdot"] ** 2) > 1e-3


PUSH = """
class Push(PythonController):
    def law(self, t, x, xd, force, z):
        return 30.0, 0.0, 0.0, 0.0, (), ()
"""


def test_the_python_plugin_stays_behind_the_passivity_layer(tmp_path):
    """A Python plug-in that pushes (T = +30 N m always) gives the user energy unless the layer stands between:
    with the sampled tank on, Part I eq. 7 holds (margin >= 0); without it the margin goes negative."""
    path = write(tmp_path, "push.py", PUSH)
    safety = {"torque_limit": 40.0, "velocity_limit": 100.0, "force_range": 50.0, "passivity": "tank"}
    guarded = smartgym.simulate(scenario({"file": str(path), "class": "Push"}, safety=safety))
    bare = smartgym.simulate(scenario({"file": str(path), "class": "Push"}))
    assert guarded.summary["passivity"]["margin"] >= 0.0
    assert bare.summary["passivity"]["margin"] < -1.0


GOOD_LAW = "        return -xd, 0.0, xd * xd, 0.0, (), ()\n"


@pytest.mark.parametrize(
    ("case", "body", "key", "fragment"),
    [
        ("wrong-signature", "    def law(self, t, x):\n        return 0.0, 0.0, 0.0, 0.0, (), ()\n",
         "controller.file", "wrong signature"),
        ("too-few-values", "    def law(self, t, x, xd, force, z):\n        return -xd, 0.0, 0.0\n",
         "controller.file", "returns 3 values, not the 6"),
        ("outputs-count", "    outputs = ('a', 'b')\n    def law(self, t, x, xd, force, z):\n"
         "        return -xd, 0.0, 0.0, 0.0, (), (1.0,)\n", "controller.file", "returns 1 outputs (it declares 2)"),
        ("states-count", "    states = ('s',)\n    def law(self, t, x, xd, force, z):\n"
         "        return -xd, 0.0, 0.0, 0.0, (), ()\n", "controller.file", "returns 0 state derivatives dz"),
        ("update-states", "    states = ('s',)\n    def law(self, t, x, xd, force, z):\n"
         "        return -xd, 0.0, 0.0, 0.0, (0.0,), ()\n    def update(self, t, z, x, xd):\n        return ()\n",
         "controller.file", "its update returns 0 states z"),
        ("raises", "    def law(self, t, x, xd, force, z):\n        raise RuntimeError('no model')\n",
         "controller.file", "its law raised RuntimeError at the probe"),
        ("non-finite", "    def law(self, t, x, xd, force, z):\n        return float('nan'), 0.0, 0.0, 0.0, (), ()\n",
         "controller.file", "non-finite torque"),
        ("continuous", "    def law(self, t, x, xd, force, z):\n" + GOOD_LAW, "simulation.mode",
         'give simulation.mode = "sampled"'),
    ],
)  # fmt: skip
def test_a_python_plugin_that_breaks_the_protocol_is_refused_in_one_line(tmp_path, case, body, key, fragment):
    """Each breach: exit 2, one line ``error: <key>: ... law.py:Law ...`` naming what is wrong, no output
    folder (the protocol's refusals of issue 13 item 3, as for the compiled level)."""
    write(tmp_path, "law.py", "class Law(PythonController):\n" + body)
    mode = "" if case == "continuous" else "sampled"
    result, out = run_cli(tmp_path, mode)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), result.output
    assert "law.py:Law" in lines[0] and fragment in lines[0], lines[0]
    assert "Traceback" not in result.output and not out.exists()


def run_cli(tmp_path: Path, mode: str, duration: float = 0.1):
    path = tmp_path / "s.toml"
    sim = f"mode = '{mode}'\n" if mode else ""
    path.write_text(
        f"name = 'p'\n[simulation]\nduration = {duration}\n{sim}[machine]\nkind = 'constant_inertia'\n"
        "inertia = 1.0\nxdot0 = 1.0\n[user]\nkind = 'hill'\na = 20.0\nb = 2.0\n[controller]\nkind = 'plugin'\n"
        f"file = {json.dumps(str(tmp_path / 'law.py'))}\nclass = 'Law'\n"
    )
    out = tmp_path / "out"
    return CliRunner().invoke(cli, ["run", str(path), "--out", str(out)]), out


def test_an_exception_inside_the_law_midway_names_the_plugin_and_the_time(tmp_path):
    """The law raises at t >= 0.05 s only (the probe at loading, at t = 0, passes): the run stops with one line
    naming the plug-in and the time of the sample (0.05 s, the first sample at or after it at 1 kHz), exit 2 (the
    plug-in is the scenario's input: the CLI's bad-input code), and no output folder."""
    write(tmp_path, "law.py", "class Law(PythonController):\n    def law(self, t, x, xd, force, z):\n"
          "        if t >= 0.05:\n            raise ZeroDivisionError('model undefined')\n" + GOOD_LAW)  # fmt: skip
    result, out = run_cli(tmp_path, "sampled")
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "law.py:Law" in lines[0] and "t = 0.05 s" in lines[0], result.output
    assert "ZeroDivisionError" in lines[0] and not out.exists()


def test_a_law_that_turns_non_finite_midway_is_a_divergence(tmp_path):
    """A law whose torque becomes inf at t >= 0.05 s, with no supervisor to catch it, diverges: the CLI's
    ``error: simulation: the run diverged ...`` line, exit 3, no output folder (as a built-in's divergence)."""
    write(tmp_path, "law.py", "class Law(PythonController):\n    def law(self, t, x, xd, force, z):\n"
          "        if t >= 0.05:\n            return float('inf'), 0.0, 0.0, 0.0, (), ()\n" + GOOD_LAW)  # fmt: skip
    result, out = run_cli(tmp_path, "sampled")
    assert result.exit_code == 3, result.output
    assert result.output.startswith("error: simulation: the run diverged") and not out.exists()


def test_smartgym_run_on_the_python_example_writes_a_valid_output_folder(tmp_path):
    """``smartgym run examples/speed_limit_python.toml`` (a 2 s run) keeps the output contract
    (shared/tools/check_output.py), and its summary is the plug-in family's."""
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["run", str(EXAMPLE_SCENARIO), "--out", str(out), "--set",
                                      "simulation.duration=2"])  # fmt: skip
    assert result.exit_code == 0, result.output
    folders = [p.parent for p in out.rglob("summary.json")]
    assert len(folders) == 1
    check_output(folders[0])
    summary = json.loads((folders[0] / "summary.json").read_text())
    assert summary["plugin"]["name"] == "speed_limit_python.py:SpeedLimitPython" and summary["passivity"]["passive"]


def test_a_runtime_refuses_a_python_plugin_in_one_line():
    """Runtime.step runs a compiled period; a Python plug-in has none (its loop is the Python one): refused with
    the key, not a crash."""
    with pytest.raises(ScenarioError, match="controller.kind"):
        smartgym.Runtime.from_scenario(EXAMPLE_SCENARIO)


def test_check_family_checks_a_python_plugin(tmp_path):
    """check_family takes the Python level too: the probe, then a 2 s sampled run whose ledger closes to sampling's
    accuracy (the law books its dissipation at the sample's power, the plant's power varies over the period: an
    error first order in dt, within 1% of the motor's work at 1 kHz). A law that brakes but books no dissipation
    (its ledger then misses all the motor's work) is refused."""
    from smartgym.plugins import PluginError, check_family

    report = check_family(f"{EXAMPLE}:SpeedLimitPython")
    assert report["plugin"] == "speed_limit_python.py:SpeedLimitPython"
    assert report["ledger_residual"] <= report["ledger_tolerance"]
    liar = write(tmp_path, "liar.py", "class Liar(PythonController):\n    def law(self, t, x, xd, force, z):\n"
                 "        return -5.0 * xd, 0.0, 0.0, 0.0, (), ()\n")  # fmt: skip
    with pytest.raises(PluginError, match="liar.py:Liar: the energy ledger"):
        check_family(f"{liar}:Liar")
