"""Bad input, end to end: every edit of a built-in scenario that breaks a type, a range or an assumption of
the controller's paper is refused by ``smartgym run`` / ``validate`` with exit status 2 and one ``error:``
line naming the key, with no traceback and no output folder; fuzzing (hypothesis) the parsed documents, the
TOML text and the command line finds no other outcome.

The counts of bad inputs tried and refused are written to ``$SMARTGYM_BAD_INPUT_COUNTS`` (default
``/tmp/smartgym-bad-input-counts.json``) and printed at the end of the module (docs/reliability.md).
"""

from __future__ import annotations

import collections
import contextlib
import copy
import importlib
import json
import math
import os
import re
import tomllib
from pathlib import Path
from unittest import mock

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from smartgym.build import build
from smartgym.cli import cli
from smartgym.scenarios import ScenarioError, builtin_names, builtin_path, load_scenario, parse_scenario
from smartgym.scenarios.schema import iter_fields

TEXTS = {name: builtin_path(name).read_text(encoding="utf-8") for name in builtin_names()}
DOCS = {name: tomllib.loads(text) for name, text in TEXTS.items()}
DELETE = object()
COUNTS_FILE = Path(os.environ.get("SMARTGYM_BAD_INPUT_COUNTS", "/tmp/smartgym-bad-input-counts.json"))

#: per test: how many inputs were tried, refused (ScenarioError / exit 2) and accepted
COUNTS: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)

# a key as ScenarioError names it: dotted names (odd ones JSON-quoted, as in TOML), array items as [i]
_SEGMENT = r'(?:[A-Za-z0-9_-]+|"(?:[^"\\]|\\.)*")(?:\[\d+\])*'
DOTTED_KEY = re.compile(rf"{_SEGMENT}(?:\.{_SEGMENT})*")


class Simulated(Exception):
    """Raised instead of simulating: the input was accepted (the tests never run a whole session)."""


def _no_simulation(*args, **kwargs):
    raise Simulated


@contextlib.contextmanager
def no_simulation():
    """``smartgym run`` up to the engine: load, build, check the output folder; then stop."""
    with mock.patch.object(importlib.import_module("smartgym.simulate"), "run", _no_simulation):
        yield


@pytest.fixture(scope="module", autouse=True)
def report_counts(request):
    """Save and print how many bad inputs were tried and refused (the numbers of docs/reliability.md)."""
    yield
    totals = collections.Counter()
    for c in COUNTS.values():
        totals.update(c)
    data = {
        "hypothesis_profile": os.environ.get("HYPOTHESIS_PROFILE", "ci"),
        "tests": {name: dict(c) for name, c in sorted(COUNTS.items())},
        "total": dict(totals),
    }
    COUNTS_FILE.write_text(json.dumps(data, indent=2) + "\n")
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(
            f"\nbad input: {totals['tried']} tried, {totals['refused']} refused, {totals['accepted']} accepted "
            f"(profile {data['hypothesis_profile']}; details in {COUNTS_FILE})"
        )


# -- editing a built-in scenario ---------------------------------------------------------------------
def edited(name: str, change) -> str:
    """The TOML text of built-in ``name`` after ``change``: a dict of dotted keys set (tables created as
    needed) or removed (value DELETE), or a function of the text (for TOML literals such as nan)."""
    if callable(change):
        text = change(TEXTS[name])
        assert text != TEXTS[name], "the edit must change the text"
        return text
    import tomli_w

    doc = copy.deepcopy(DOCS[name])
    for dotted, value in change.items():
        *parents, last = dotted.split(".")
        node = doc
        for part in parents:
            node = node.setdefault(part, {})
        if value is DELETE:
            del node[last]
        else:
            node[last] = value
    return tomli_w.dumps(doc)


def sub(old: str, new: str):
    """A text edit: replace the one occurrence of ``old``."""

    def change(text: str) -> str:
        assert text.count(old) == 1, old
        return text.replace(old, new)

    return change


def assert_refused(result, key: str, out: Path) -> None:
    """Exit 2, one ``error: <key>: ...`` line on stderr, nothing on stdout, no traceback, no output folder."""
    COUNTS["cli"]["tried"] += 1
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"error: {key}: "), (key, lines[0])
    assert result.stdout == ""
    assert "Traceback" not in result.output
    assert not out.exists(), "a refused run must leave no output folder"
    COUNTS["cli"]["refused"] += 1


# (id, built-in, change, key named by the error)
# fmt: off
CASES = [
    # wrong types
    ("string-for-number", "crank-part2", {"controller.training.v_high": "6"}, "controller.training.v_high"),
    ("table-for-number", "kapadia-sec6", {"controller.ks": {"value": 5}}, "controller.ks"),
    ("list-for-table", "crank-part2", {"controller.bounds": [28.0, 3.0, 4.4]}, "controller.bounds"),
    ("number-for-array", "elbow-icl", {"controller.gamma_motor": 210.0}, "controller.gamma_motor"),
    ("short-array", "elbow-icl", {"controller.gamma_fes": [95.0, 20.0, 0.05]}, "controller.gamma_fes"),
    ("string-in-array", "elbow-icl", {"controller.theta_fes0": [0, 0, "0", 0, 2]}, "controller.theta_fes0[2]"),
    ("string-for-bracket", "kapadia-sec6", {"reference.bracket": "1-30"}, "reference.bracket"),
    ("periodic-for-elbow-inertia", "elbow-icl", {"machine.inertia": {"cos": [0.09]}}, "machine.inertia"),
    ("bool-for-gain", "elbow-icl", {"controller.k1": True}, "controller.k1"),
    ("float-for-integer", "elbow-icl", {"controller.stack_size": 500.5}, "controller.stack_size"),
    ("date-for-number", "crank-part1", sub("duration = 150.0", "duration = 2024-01-01"), "simulation.duration"),
    ("string-for-kind", "crank-part2", {"controller.supervisor.rule": "random"}, "controller.supervisor.rule"),
    # missing required keys
    ("no-bounds", "crank-part2", {"controller.bounds": DELETE}, "controller.bounds"),
    ("no-a-min", "crank-part2", {"controller.bounds.a_min": DELETE}, "controller.bounds.a_min"),
    ("no-mgl", "elbow-icl", {"machine.mgl": DELETE}, "machine.mgl"),
    ("no-effectiveness", "elbow-icl", {"user.effectiveness": DELETE}, "user.effectiveness"),
    ("no-bracket", "kapadia-sec6", {"reference.bracket": DELETE}, "reference.bracket"),
    ("no-user-b", "kapadia-sec6", {"user.b": DELETE}, "user.b"),
    ("no-controller-kind", "crank-part1", {"controller.kind": DELETE}, "controller.kind"),
    # unknown keys, and renamed tables
    ("unknown-key", "crank-part2", {"controller.training.v_hihg": 6.0}, "controller.training.v_hihg"),
    ("unknown-gain", "elbow-icl", {"controller.k5": 1.0}, "controller.k5"),
    ("other-kinds-key", "kapadia-sec6", {"controller.gamma": 1.0}, "controller.gamma"),
    ("renamed-table", "crank-part2", sub("[controller.bounds]", "[controller.bound]"), "controller.bound"),
    ("renamed-top-table", "elbow-icl", sub("[machine]", "[machin]"), "machin"),
    ("odd-key", "crank-part1", sub("gamma = 1.0", '"gam ma" = 1.0'), 'controller."gam ma"'),
    # negative and zero inertias
    ("zero-inertia", "kapadia-sec6", {"machine.inertia": 0.0}, "machine.inertia"),
    ("negative-elbow-inertia", "elbow-icl", {"machine.inertia": -0.09}, "machine.inertia"),
    ("inertia-dips", "crank-part2", {"machine.inertia": {"cos": [0.05, 0.08]}}, "machine.inertia"),
    ("negative-flywheel", "crank-part1", {"controller.flywheel_inertia": -1.0}, "controller.flywheel_inertia"),
    # NaN and infinities as TOML literals
    ("nan-bound", "crank-part2", sub("a_min = 28.0", "a_min = nan"), "controller.bounds.a_min"),
    ("inf-gain", "elbow-icl", sub("k2 = 25.0", "k2 = inf"), "controller.k2"),
    ("inf-in-bracket", "kapadia-sec6", sub("[1.0, 30.0]", "[1.0, inf]"), "reference.bracket[1]"),
    ("-inf-velocity", "crank-part1", sub("xdot0 = 1.0", "xdot0 = -inf"), "machine.xdot0"),
    ("nan-estimate", "elbow-icl", sub("theta_fes0 = [0.0, 0.0, 0.0, 0.0, 2.0]", "theta_fes0 = [0.0, 0.0, 0.0, 0.0, nan]"), "controller.theta_fes0[4]"),
    ("nan-in-inertia", "crank-part1", sub("sin = [0.03]", "sin = [nan]"), "machine.inertia.sin[0]"),
    ("huge-gamma", "crank-part1", sub("gamma = 1.0", "gamma = 9223372036854775807"), "simulation.substeps"),
    # out-of-range gains
    ("negative-gamma", "crank-part1", {"controller.gamma": -1.0}, "controller.gamma"),
    ("gamma-too-fast", "crank-part1", {"controller.gamma": 100.0}, "simulation.substeps"),
    ("gamma-too-fast-sampled", "crank-part1", {"controller.gamma": 100.0, "simulation.mode": "sampled"}, "simulation.control_rate"),
    ("ks-zero", "kapadia-sec6", {"controller.ks": 0.0}, "controller.ks"),
    ("ks-negative", "kapadia-sec6", {"controller.ks": -5.0}, "controller.ks"),
    ("beta-zero", "kapadia-sec6", {"controller.beta": 0.0}, "controller.beta"),
    ("alpha-half", "elbow-icl", {"controller.alpha": 0.5}, "controller.alpha"),
    ("alpha-below-half", "elbow-icl", {"controller.alpha": 0.3}, "controller.alpha"),
    ("window-half-period", "elbow-icl", {"controller.window": 10.0}, "controller.window"),
    ("window-longer-than-phase", "elbow-icl", {"reference.period": 0.8}, "controller.window"),
    ("window-off-grid", "elbow-icl", {"controller.window": 0.5005}, "controller.window"),
    ("window-of-no-period", "elbow-icl", {"controller.window": 1e-10}, "controller.window"),
    ("gamma-fes-zero", "elbow-icl", {"controller.gamma_fes": [95.0, 20.0, 0.0, 0.05, 15.0]}, "controller.gamma_fes[2]"),
    ("stack-too-small", "elbow-icl", {"controller.stack_size": 4}, "controller.stack_size"),
    ("stack-interval-short", "elbow-icl", {"controller.stack_interval": 0.0001}, "controller.stack_interval"),
    ("adaptation-gain-zero", "crank-part2", {"controller.adaptation.gain": 0.0}, "controller.adaptation.gain"),
    ("bspline-too-small", "crank-part2", {"controller.basis": {"kind": "bspline", "size": 3}}, "controller.basis.size"),
    # Part I: Assumption 1 and the energy condition (eqs. 13-14)
    ("constant-v-zero", "crank-part1", {"reference": {"kind": "constant", "value": 0.0}}, "reference.value"),
    ("constant-v-negative", "crank-part1", {"reference": {"kind": "constant", "value": -2.0}}, "reference.value"),
    ("field-crosses-zero", "crank-part1", {"reference": {"kind": "field", "v": {"cos": [0.5, 1.0]}}}, "reference.v"),
    ("constant-fd-vd-negative", "crank-part1", {"reference": {"kind": "constant", "value": 8.0}}, "reference.value"),
    ("field-fd-vd-negative", "crank-part1", {"reference": {"kind": "field", "v": {"cos": [4.0, 1.5]}}}, "reference.v"),
    ("energy-too-small", "crank-part1", {"controller.energy": 1.0}, "controller.energy"),
    ("pvfc-energy-too-small", "crank-part1", {"controller.kind": "pvfc", "controller.energy": 0.5}, "controller.energy"),
    ("energy-margin-overflows", "crank-part1", {"controller.energy_margin": 1e308}, "controller.energy_margin"),
    ("gamma-overflows", "crank-part1", {"controller.gamma": 1e308}, "controller.gamma"),
    ("energy-overflows-the-rate", "crank-part1", {"controller.energy": 1e308}, "controller.gamma"),
    ("kinetic-energy-overflows", "crank-part1", {"controller.kind": "pvfc", "reference": {"kind": "constant", "value": 1e200}}, "reference.value"),
    ("no-hill-to-assume", "crank-part1", {"user": {"kind": "damper", "c": 1.0}}, "controller.hill"),
    ("duration-off-the-grid", "crank-part1", {"simulation.duration": 0.0015}, "simulation.duration"),
    ("duration-below-a-period", "crank-part1", {"simulation.duration": 0.0001}, "simulation.duration"),
    ("rate-too-slow-for-duration", "kapadia-sec6", {"simulation.control_rate": 0.001}, "simulation.duration"),
    ("record-too-large", "elbow-icl", {"simulation.duration": 1e9}, "simulation.duration"),
    ("rate-overflows-the-record", "crank-part1", {"simulation.control_rate": 1e300}, "simulation.duration"),
    ("basis-too-large", "crank-part2", {"controller.basis.size": 100_000}, "controller.basis.size"),
    ("components-too-many", "crank-part2", {"user.effort.components": 10**12}, "user.effort.components"),
    ("random-components-too-many", "crank-part1", {"user": {"kind": "random", "amplitude": 1.0, "bandwidth": 1.0, "components": 2**62}, "controller.hill": {"a": 20.0, "b": 4.0}}, "user.components"),
    ("stack-too-large", "elbow-icl", {"controller.stack_size": 10**11}, "controller.stack_size"),
    ("noise-in-continuous-mode", "crank-part2", {"simulation.torque_noise": 0.1}, "simulation.torque_noise"),
    # PVFC and dynamic damping read no force, and no [safety] supervisor is there to: the noise would change nothing
    ("noise-nobody-reads", "crank-part1", {"simulation.torque_noise": 0.1, "simulation.mode": "sampled"}, "simulation.torque_noise"),
    # Part II: Assumption 1's bounds and Theorem 1's velocity band
    ("b-min-equals-b-max", "crank-part2", {"controller.bounds.b_min": 4.4}, "controller.bounds.b_max"),
    ("b-min-above-b-max", "crank-part2", {"controller.bounds.b_min": 5.0}, "controller.bounds.b_max"),
    ("a-min-zero", "crank-part2", {"controller.bounds.a_min": 0.0}, "controller.bounds.a_min"),
    ("a-min-negative", "crank-part2", {"controller.bounds.a_min": -28.0}, "controller.bounds.a_min"),
    ("v-high-outside-band", "crank-part2", {"controller.training.v_high": 6.5}, "controller.training.v_high"),
    ("b-max-narrows-band", "crank-part2", {"controller.bounds.b_max": 5.0}, "controller.training.v_high"),
    ("f-min-above-a-min", "crank-part2", {"controller.bounds.f_min": 30.0}, "controller.training.v_high"),
    ("v-low-above-v-high", "crank-part2-fatigue", {"controller.training.v_low": 5.0}, "controller.training.v_low"),
    ("narrowing-whole", "crank-part2-measured", {"controller.bounds.narrowing": 1.0}, "controller.bounds.narrowing"),
    ("part2-energy-too-small", "crank-part2", {"controller.energy": 5.0}, "controller.energy"),
    ("part2-band-overflows", "crank-part2", {"controller.bounds.a_min": 1e300}, "controller.bounds"),
    ("part2-energy-margin-overflows", "crank-part2", {"controller.energy_margin": 1e308}, "controller.energy_margin"),
    ("part2-given-reference", "crank-part2", {"reference": {"kind": "constant", "value": 3.0}}, "reference.kind"),
    # RISE (Kapadia et al.): the search's bracket, the set-point
    ("bracket-reversed", "kapadia-sec6", {"reference.bracket": [30.0, 1.0]}, "reference.bracket"),
    ("bracket-empty", "kapadia-sec6", {"reference.bracket": [5.0, 5.0]}, "reference.bracket"),
    ("bracket-at-zero", "kapadia-sec6", {"reference.bracket": [0.0, 30.0]}, "reference.bracket[0]"),
    ("bracket-negative", "kapadia-sec6", {"reference.bracket": [-1.0, 30.0]}, "reference.bracket[0]"),
    ("bracket-three", "kapadia-sec6", {"reference.bracket": [1.0, 10.0, 30.0]}, "reference.bracket"),
    ("rise-setpoint-zero", "kapadia-sec6", {"reference": {"kind": "constant", "value": 0.0}}, "reference.value"),
    ("rise-tracks-a-field", "kapadia-sec6", {"reference": {"kind": "optimal"}}, "reference.kind"),
    ("tolerance-zero", "kapadia-sec6", {"reference.tolerance": 0.0}, "reference.tolerance"),
    # mismatched kinds
    ("elbow-with-hill-user", "elbow-icl", {"user": {"kind": "hill", "a": 20.0, "b": 4.0}}, "user.kind"),
    ("elbow-with-rise", "elbow-icl", {"controller": {"kind": "rise"}}, "controller.kind"),
    # the machine, user and reference of a crank: the controller is the odd one out
    ("crank-with-icl", "crank-part1", {"controller": {"kind": "icl_switched"}}, "controller.kind"),
    ("crank-with-trajectory", "crank-part1", {"reference": {"kind": "trajectory"}}, "reference.kind"),
    ("search-for-a-field-controller", "kapadia-sec6", {"controller": {"kind": "dynamic_damping"}}, "reference.kind"),
    ("pvfc-key-on-elbow", "elbow-icl", {"controller.gamma": 1.0}, "controller.gamma"),
    ("noise-on-elbow", "elbow-icl", {"simulation.torque_noise": 0.1, "simulation.mode": "sampled"}, "simulation.torque_noise"),
    ("fatigue-on-hill-user", "crank-part1", {"user.fatigue": {"kind": "decay", "rate": 0.1, "floor": 0.5}}, "user.fatigue"),
    # the safety supervisor and the faults (issue 6)
    ("sampled-safety-in-continuous-mode", "crank-safety", {"simulation.mode": "continuous"}, "safety.velocity_limit"),
    ("watchdog-in-continuous-mode", "crank-part1", {"safety": {"torque_limit": 30.0, "passivity": "tank", "watchdog_timeout": 0.005}}, "safety.watchdog_timeout"),
    ("brake-in-continuous-mode", "crank-part1", {"safety": {"torque_limit": 30.0, "safe_state": "brake"}}, "safety.safe_state"),
    ("faults-in-continuous-mode", "crank-part1", {"faults": [{"kind": "nan", "start": 1.0}]}, "faults"),
    ("negative-tank-threshold", "kapadia-sec6", {"safety": {"torque_limit": 60.0, "passivity": "tank", "tank_threshold": -1.0}}, "safety.tank_threshold"),
    ("tank-threshold-in-sampled-mode", "crank-safety", {"safety.tank_threshold": 0.1}, "safety.tank_threshold"),
    ("sampled-safety-without-velocity-limit", "crank-safety", {"safety.velocity_limit": DELETE}, "safety.velocity_limit"),
    ("negative-torque-limit", "crank-safety", {"safety.torque_limit": -30.0}, "safety.torque_limit"),
    ("unknown-safe-state", "crank-safety", {"safety.safe_state": "coast"}, "safety.safe_state"),
    ("safety-without-force-range", "crank-safety", {"safety.force_range": DELETE}, "safety.force_range"),
    ("nan-watchdog", "crank-safety", sub("watchdog_timeout = 0.005", "watchdog_timeout = nan"), "safety.watchdog_timeout"),
    ("unknown-passivity-layer", "crank-safety", {"safety.passivity": "damper"}, "safety.passivity"),
    ("reset-time-not-a-list", "crank-safety", {"safety.reset_times": 10.0}, "safety.reset_times"),
    ("unknown-fault", "crank-safety", sub('kind = "stale"', 'kind = "melt"'), "faults[0].kind"),
    ("fault-on-the-torque-sensor", "crank-safety", sub('signal = "all"', 'signal = "torque"'), "faults[0].signal"),
    ("fault-without-start", "crank-safety", sub("start = 8.0\n", ""), "faults[0].start"),
    ("negative-fault-duration", "crank-safety", sub("duration = 0.05", "duration = -0.05"), "faults[0].duration"),
    # what the step cannot resolve, and the run's budget (issue 12)
    ("faults-without-safety", "crank-safety", {"safety": DELETE}, "faults"),
    ("damper-too-stiff-for-the-step", "crank-part1", {"user": {"kind": "damper", "c": 1e4}, "controller.hill": {"a": 20.0, "b": 4.0}}, "user.c"),
    ("hill-slope-too-stiff-for-the-step", "crank-part1", {"user.b": 1e4}, "user.b"),
    ("elbow-damping-too-stiff", "elbow-icl", {"machine.b_d": 1e3}, "machine.b_d"),
    ("substeps-beyond-the-budget", "crank-part1", {"simulation.substeps": 10**8}, "simulation.substeps"),
    ("delay-longer-than-the-run", "crank-safety", sub('kind = "stale"', 'kind = "delay"\nsize = 1e6'), "faults[0].size"),
    ("search-log-beyond-the-budget", "kapadia-sec6", {"reference.max_evaluations": 10**12}, "reference.max_evaluations"),
    # recorded data
    ("recorded-file-missing", "crank-part1", {"user": {"kind": "recorded", "file": "missing.csv"}}, "user.file"),
    ("recorded-file-is-a-folder", "crank-part1", {"user": {"kind": "recorded", "file": "."}}, "user.file"),
    # TOML syntax: the file is named
    ("truncated", "crank-part2", lambda t: t[: t.index("[controller.bounds]") + 12], "<file>"),
    ("duplicate-table", "kapadia-sec6", lambda t: t + "\n[controller]\nks = 1.0\n", "<file>"),
]
# fmt: on
HAS_OUTPUT_RATE = any(path.endswith("output_rate") for path, _ in iter_fields())
if HAS_OUTPUT_RATE:  # on branches with an output rate, it must divide the control rate
    CASES.append(("output-rate-divides", "crank-part1", {"simulation.output_rate": 300.0}, "simulation.output_rate"))


def _write(tmp_path: Path, name: str, change) -> tuple[Path, Path]:
    path = tmp_path / "bad.toml"
    path.write_text(edited(name, change), encoding="utf-8")
    return path, tmp_path / "out"


def _key(key: str, path: Path) -> str:
    return str(path) if key == "<file>" else key


@pytest.mark.parametrize(("name", "change", "key"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_run_refuses_bad_scenario(name, change, key, tmp_path):
    """`smartgym run FILE --out DIR`: exit 2, one line naming the key, and DIR never created."""
    path, out = _write(tmp_path, name, change)
    with no_simulation():
        result = CliRunner().invoke(cli, ["run", str(path), "--out", str(out)])
    assert_refused(result, _key(key, path), out)
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


@pytest.mark.parametrize(("name", "change", "key"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_validate_refuses_bad_scenario(name, change, key, tmp_path):
    """`smartgym validate FILE` names the same key as the library's ScenarioError."""
    path, out = _write(tmp_path, name, change)
    assert_refused(CliRunner().invoke(cli, ["validate", str(path)]), _key(key, path), out)
    with pytest.raises(ScenarioError) as err:
        build(load_scenario(path))
    assert err.value.key == _key(key, path)


def test_cases_cover_every_builtin_and_their_edits_are_small():
    """The table starts from each built-in, and each built-in itself is valid (so the edit is the culprit)."""
    assert {c[1] for c in CASES} == set(builtin_names())
    assert len(CASES) >= 80 and len({c[0] for c in CASES}) == len(CASES)
    for name in builtin_names():
        build(load_scenario(builtin_path(name)))


OVERRIDES = [
    ("kapadia-sec6", "controller.ks=-1", "controller.ks"),
    ("kapadia-sec6", "reference.bracket=[30, 1]", "reference.bracket"),
    ("crank-part2", "controller.bounds.b_min=9", "controller.bounds.b_max"),
    ("crank-part2", "controller.training.v_high=nan", "controller.training.v_high"),
    ("elbow-icl", "controller.alpha=0.5", "controller.alpha"),
    ("elbow-icl", "user.kind=hill", "user.effectiveness"),
    ("crank-part1", "reference.kind=constant", "reference.value"),
    ("crank-part1", "machine.inertia.cos=oops", "machine.inertia.cos"),
    ("crank-part1", "controller.gamma.x=1", "controller.gamma"),
]


@pytest.mark.parametrize(("name", "override", "key"), OVERRIDES, ids=[o[1] for o in OVERRIDES])
def test_bad_override_of_a_builtin(name, override, key, tmp_path):
    """`--set` edits of the built-ins are refused like edits of the file, for run and validate alike."""
    out = tmp_path / "out"
    with no_simulation():
        result = CliRunner().invoke(cli, ["run", name, "--set", override, "--out", str(out)])
    assert_refused(result, key, out)
    assert_refused(CliRunner().invoke(cli, ["validate", name, "--set", override]), key, out)


# -- fuzzing the parsed document ---------------------------------------------------------------------
NAMES = sorted({p.split(".")[-1].split("]")[-1] for p, _ in iter_fields()} | {"kind", "cos", "sin"})
BASE_DIR = Path(__file__).parent

numbers = st.sampled_from([math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, 1e308, -1e308, 1e-300, 2**63, 10**30])
numbers |= st.floats(allow_nan=True, allow_infinity=True) | st.integers(-(2**70), 2**70)
wrong_types = (
    st.booleans()
    | st.text(max_size=8)
    | st.sampled_from(["", "nan", "1.0", "hill", "rotary", "elbow", "rise", "bspline", "trajectory"])
    | st.lists(st.floats(-10, 10) | st.text(max_size=3), max_size=6)
    | st.dictionaries(st.sampled_from(NAMES) | st.text(max_size=4), st.floats(-5, 5) | st.text(max_size=3), max_size=3)
    | st.datetimes()
)
#: a leaf scaled: near the valid range, where the papers' conditions (bands, brackets, energies) bite
scales = st.sampled_from([-1.0, 0.0, 0.1, 0.5, 0.99, 1.01, 1.5, 2.0, 10.0, 1e6])


def _paths(node, prefix=()):
    """Every key path of a document, tables and leaves, list items by index."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        yield (*prefix, k)
        yield from _paths(v, (*prefix, k))


def _tables(node, prefix=()):
    if isinstance(node, dict):
        yield prefix
        for k, v in node.items():
            yield from _tables(v, (*prefix, k))


def _at(doc, path):
    for part in path:
        doc = doc[part]
    return doc


@st.composite
def mutated(draw, names=tuple(DOCS)):
    """A built-in's document after 1-3 random edits: a leaf replaced (wrong type, odd number, or scaled),
    a key deleted, an unknown key added, a table renamed."""
    name = draw(st.sampled_from(names))
    doc = copy.deepcopy(DOCS[name])
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["replace", "replace", "scale", "delete", "add", "rename"]))
        paths = sorted(_paths(doc), key=repr)
        if op in ("replace", "scale", "delete") and paths:
            path = draw(st.sampled_from(paths))
            parent, last = _at(doc, path[:-1]), path[-1]
            if op == "delete":
                del parent[last]  # a list item or a key
            elif op == "scale" and isinstance(parent[last], int | float) and not isinstance(parent[last], bool):
                parent[last] = parent[last] * draw(scales)
            else:
                parent[last] = draw(numbers | wrong_types)
        elif op == "add":
            table = _at(doc, draw(st.sampled_from(sorted(_tables(doc), key=repr))))
            table[draw(st.sampled_from(NAMES) | st.text(min_size=1, max_size=6))] = draw(numbers | wrong_types)
        else:
            tables = [p for p in _tables(doc) if p]
            if tables:
                path = draw(st.sampled_from(sorted(tables, key=repr)))
                parent = _at(doc, path[:-1])
                new = draw(st.sampled_from(NAMES) | st.text(min_size=1, max_size=6))
                parent[new] = parent.pop(path[-1])
    return name, doc


def _parse_and_build(source, count: str) -> None:
    """Load and build; accept success or a one-line ScenarioError naming a dotted key, nothing else."""
    COUNTS[count]["tried"] += 1
    try:
        build(load_scenario(source) if isinstance(source, Path) else parse_scenario(source, base_dir=BASE_DIR))
    except ScenarioError as err:
        message = str(err)
        assert "\n" not in message and message.startswith(f"{err.key}: "), message
        if not isinstance(source, Path) or err.key != str(source):
            assert DOTTED_KEY.fullmatch(err.key), err.key
        COUNTS[count]["refused"] += 1
    else:
        COUNTS[count]["accepted"] += 1


@settings(max_examples=max(1000, settings.default.max_examples), deadline=None)
@given(mutated())
def test_mutated_builtins_build_or_raise_scenario_error(case):
    """Random edits of every built-in reach the builders (design checks included): ScenarioError or success."""
    _parse_and_build(case[1], "dict")


# -- fuzzing the TOML text ---------------------------------------------------------------------------
@st.composite
def mutated_text(draw):
    """A built-in's TOML text after 1-3 edits: truncated, characters inserted, a line duplicated, deleted
    or swapped with another, a number replaced."""
    text = TEXTS[draw(st.sampled_from(sorted(TEXTS)))]
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["truncate", "insert", "duplicate", "delete", "swap", "number"]))
        lines = text.splitlines(keepends=True)
        at = draw(st.integers(0, max(len(text) - 1, 0)))
        i, j = draw(st.integers(0, max(len(lines) - 1, 0))), draw(st.integers(0, max(len(lines) - 1, 0)))
        if op == "truncate":
            text = text[:at]
        elif op == "insert":
            alphabet = st.characters(codec="utf-8") | st.sampled_from(list("[]{}=\",.#\n\t \\'0123456789eE+-_"))
            text = text[:at] + draw(st.text(alphabet, min_size=1, max_size=6)) + text[at:]
        elif op == "duplicate" and lines:
            text = "".join(lines[: i + 1] + [lines[i]] + lines[i + 1 :])
        elif op == "delete" and lines:
            text = "".join(lines[:i] + lines[i + 1 :])
        elif op == "swap" and lines:
            lines[i], lines[j] = lines[j], lines[i]
            text = "".join(lines)
        else:
            found = list(re.finditer(r"(?<![\w.])-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.])", text))
            if found:
                m = draw(st.sampled_from(found))
                new = draw(st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e999", "0x10", "1_0", "1e-400", "+"]))
                text = text[: m.start()] + new + text[m.end() :]
    return text


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-text")


@settings(max_examples=max(500, settings.default.max_examples), deadline=None)
@given(mutated_text())
def test_mutated_toml_text_loads_or_raises_scenario_error(scratch, text):
    """Broken TOML files: the loader names the file (syntax) or the key (schema), never raises anything else."""
    path = scratch / "fuzz.toml"
    path.write_text(text, encoding="utf-8")
    _parse_and_build(path, "text")


# -- fuzzing the command line ------------------------------------------------------------------------
def _invoke_and_check(args: list[str], out: Path | None, count: str) -> None:
    """Exit 2 with one error line, or acceptance (validate: 0; run: stopped at the engine); never a traceback,
    never an output folder."""
    COUNTS[count]["tried"] += 1
    with no_simulation():
        result = CliRunner().invoke(cli, args)
    assert "Traceback" not in result.output
    if out is not None:
        assert not out.exists()
    if result.exit_code == 2:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
        key = lines[0][len("error: ") :].split(": ", 1)[0]
        assert DOTTED_KEY.fullmatch(key) or key in args, key
        COUNTS[count]["refused"] += 1
        return
    if args[0] == "run":
        assert isinstance(result.exception, Simulated), (result.exit_code, result.output, result.exception)
    else:
        assert result.exit_code == 0 and result.stdout.startswith("ok: "), (result.output, result.exception)
    COUNTS[count]["accepted"] += 1


@settings(max_examples=max(200, settings.default.max_examples // 4), deadline=None)
@given(mutated(), st.sampled_from(["run", "validate"]))
def test_cli_on_mutated_builtins(scratch, case, command):
    """The CLI, in process, on random edits of the built-ins: exit 2 and one line, or an accepted scenario."""
    import tomli_w

    path, out = scratch / "cli.toml", scratch / "cli-out"
    try:
        path.write_text(tomli_w.dumps(case[1]), encoding="utf-8")
    except (TypeError, ValueError):  # not writable as TOML (nan keys are fine; some values are not)
        return
    _invoke_and_check([command, str(path), *(["--out", str(out)] if command == "run" else [])], out, "cli-fuzz")


KEYS = sorted({re.sub(r"\[[^]]*\]", "", p) for p, _ in iter_fields()})


@settings(max_examples=max(100, settings.default.max_examples // 4), deadline=None)
@given(
    st.sampled_from(sorted(DOCS)),
    st.lists(
        st.tuples(
            st.sampled_from(KEYS) | st.text(max_size=10),
            st.sampled_from(["nan", "-inf", "-1", "0", "1e400", "[1, 2]", "{x = 1}", "true", "'x'", "", "[", "fast"])
            | st.text(max_size=8),
        ),
        min_size=1,
        max_size=3,
    ),
)
def test_cli_on_random_overrides(name, overrides):
    """`validate BUILTIN --set key=value` with odd keys and values: exit 2 and one line, or accepted."""
    args = ["validate", name]
    for key, value in overrides:
        args += ["--set", f"{key}={value}"]
    _invoke_and_check(args, None, "cli-set")


# -- nesting depth and names (issue 12, section 3) ----------------------------------------------------
def _nested(depth: int, kind: str) -> str:
    """A TOML value nesting ``depth`` arrays (``[[...]]``) or inline tables (``{a = {a = ... 1}}``)."""
    if kind == "array":
        return "[" * depth + "]" * depth
    return "{a = " * depth + "1" + "}" * depth


def _nested_dict(depth: int) -> dict:
    node: object = 1
    for _ in range(depth):
        node = {"a": node}
    return node


@pytest.mark.parametrize("kind", ["array", "table"])
@pytest.mark.parametrize("depth", [17, 600, 5000])
def test_deep_nesting_is_refused_in_every_entry(kind, depth, tmp_path):
    """Arrays or tables nested past the documented limit (docs/scenarios.md: 16 levels; the deepest schema
    key is 5) are a one-line error from TOML text, a file, ``--set``, ``with_overrides`` and a dict, never
    a RecursionError (tomllib recurses once per bracket and overflows near 600 levels)."""
    from smartgym.scenarios.nesting import MAX_DEPTH

    assert MAX_DEPTH == 16
    text = f"deep = {_nested(depth, kind)}\n" + TEXTS["crank-part1"]
    with pytest.raises(ScenarioError, match="nested more than 16 levels deep"):
        parse_scenario(text)
    path = tmp_path / "deep.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError, match=f"^{re.escape(str(path))}: line 1: .*nested more than 16"):
        load_scenario(path)
    base = load_scenario(builtin_path("crank-part1"))
    with pytest.raises(ScenarioError, match=r"^--set user\.a: .*nested more than 16"):
        base.with_overrides([f"user.a={_nested(depth, kind)}"])
    with pytest.raises(ScenarioError, match=r"^user\.a\.a\.\.\.a\.a: .*nested more than 16"):
        parse_scenario({**DOCS["crank-part1"], "user": {"a": _nested_dict(depth)}})
    result = CliRunner().invoke(cli, ["validate", str(path)])
    assert_refused(result, str(path), tmp_path / "out")
    result = CliRunner().invoke(cli, ["validate", "crank-part1", "--set", f"user.a={_nested(depth, kind)}"])
    assert_refused(result, "--set user.a", tmp_path / "out")


def test_nesting_up_to_the_limit_reaches_the_schema():
    """16 levels are not refused for their depth: the schema names the unknown key. Brackets inside strings
    and comments do not nest."""
    for kind in ("array", "table"):
        with pytest.raises(ScenarioError, match="^deep: unknown key"):
            parse_scenario(f"deep = {_nested(16, kind)}\n" + TEXTS["crank-part1"])
    with pytest.raises(ScenarioError, match="^deep: unknown key"):
        parse_scenario({**DOCS["crank-part1"], "deep": _nested_dict(16)})
    brackets = "[" * 40
    text = f'description = "{brackets}" # {brackets}\n' + TEXTS["crank-part1"].replace('description = "', "# ", 1)
    assert parse_scenario(text).description == brackets


def test_deep_dotted_keys_and_cycles_are_refused():
    """Dotted keys nest without brackets (``a.b.c = 1``) and a dict may contain itself: both are refused by
    depth, not by a RecursionError in deepcopy or validation."""
    dotted = "deep." + ".".join(["a"] * 700) + " = 1\n"
    with pytest.raises(ScenarioError, match=r"^deep\.a\.a\.\.\.a\.a: .*nested more than 16"):
        parse_scenario(dotted + TEXTS["crank-part1"])
    cyclic = copy.deepcopy(DOCS["crank-part1"])
    cyclic["user"]["self"] = cyclic["user"]
    with pytest.raises(ScenarioError, match="nested more than 16"):
        parse_scenario(cyclic)


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("a\x00b", "U+0000"),
        ("line\nbreak", "U+000A"),
        ("tab\there", "U+0009"),
        ("escape\x1b[31m", "U+001B"),
        ("del\x7f", "U+007F"),
        ("c1\x85", "U+0085"),
        ("sep\u2028arator", "U+2028"),
        ("bidi\u202eoverride", "U+202E"),
        ("a/b", "'/'"),
        ("..\\up", "'\\\\'"),
        ("..", "parent or itself"),
        (".", "parent or itself"),
        (" \t", "must not be empty"),
        ("x" * 101, "101 characters"),
    ],
)
def test_name_must_be_a_printable_folder_name(name, problem, tmp_path):
    """``name`` titles the figures and the terminal's progress line and becomes a folder (``smartgym-runs/
    <name>``, a reproduction's run folder): control and format characters, path separators, ``.``/``..``
    and names too long for a file name are refused, saying what a valid name is."""
    doc = {**DOCS["crank-part1"], "name": name}
    with pytest.raises(ScenarioError, match=r"^name: .*; give a name of 1 to 100 printable characters") as exc:
        parse_scenario(doc)
    assert problem in str(exc.value)
    import tomli_w

    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    with no_simulation():
        result = CliRunner().invoke(cli, ["run", str(path), "--out", str(tmp_path / "out")])
    assert_refused(result, "name", tmp_path / "out")


def test_printable_names_are_kept():
    """Spaces, punctuation and non-ASCII letters are fine in a name (the CLI's folder name is sanitized)."""
    for name in ("Part I, 30 s (PVFC)", "séance d'essai", "x" * 100, "a.b-c_d"):
        assert parse_scenario({**DOCS["crank-part1"], "name": name}).name == name
