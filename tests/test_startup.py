"""A newcomer's first minutes (issue 13, item 5): what ``import smartgym`` and ``smartgym --help`` load, the
notice before numba compiles a loop, the ETA without the compilation, progress in a log, and a reproduction's
checks as they come. What is measured in seconds is in benchmarks/bench_startup.py and bench_first_demo.py;
these tests check what is loaded and printed, not how fast."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import pytest

import smartgym
from smartgym import _compiling
from smartgym._jit import PURE_PYTHON
from smartgym.cli import ProgressBar, _compile_notice
from smartgym.reproductions import common

#: what a run needs and neither an import nor the help should load
HEAVY = ("numba", "llvmlite", "pandas", "matplotlib", "scipy")


def _modules_after(code: str) -> set[str]:
    """The top-level packages a fresh interpreter holds after running ``code`` (which may exit)."""
    script = textwrap.dedent(
        """
        import json, sys
        try:
        {code}
        except SystemExit:
            pass
        sys.__stdout__.write("\\n" + json.dumps(sorted({{m.split(".")[0] for m in sys.modules}})))
        """
    ).format(code=textwrap.indent(textwrap.dedent(code), "    "))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


def test_import_smartgym_loads_nothing_heavy():
    """``import smartgym`` used to load numba, pandas, scipy and matplotlib (2 s); the names load on use."""
    loaded = _modules_after("import smartgym")
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_the_public_names_still_resolve():
    for name in smartgym.__all__:
        assert getattr(smartgym, name) is not None, name
    assert set(smartgym.__all__) <= set(dir(smartgym))
    assert smartgym.Result.__name__ == "Result" and issubclass(smartgym.ScenarioError, ValueError)
    assert callable(smartgym.simulate) and smartgym.simulate.__module__ == "smartgym.simulate"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        smartgym.nope  # noqa: B018


def test_simulate_stays_the_function_when_its_module_is_imported_first():
    """Importing the submodule smartgym.simulate sets the package's attribute to the module; the function
    must win, whichever is imported first."""
    code = """
        from smartgym.simulate import run_plan
        import smartgym, smartgym.simulate
        assert callable(smartgym.simulate) and smartgym.simulate is sys.modules["smartgym.simulate"].simulate
    """
    _modules_after(code)


def test_loading_a_scenario_needs_no_pandas_nor_matplotlib():
    loaded = _modules_after('import smartgym; smartgym.load_scenario(smartgym.builtin_path("crank-part2"))')
    assert not loaded & {"pandas", "matplotlib"}, loaded


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["list"]])
def test_help_and_list_load_nothing_heavy(argv):
    """``smartgym --help`` used to import the whole package (2 s): cli.py imports click, the commands the rest."""
    loaded = _modules_after(f"import sys; from smartgym.cli import main; main({argv!r})")
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_results_package_does_not_load_the_figures():
    loaded = _modules_after("import smartgym.results, smartgym.results.summary")
    assert "matplotlib" not in loaded and "pandas" not in loaded


def test_the_registry_holds_every_familys_figures_when_read():
    from smartgym.results import figures

    names = figures.registry()
    # one figure of each family module (figures_part2, figures_rise, figures_icl) besides the base ones
    assert {"torques", "hill_parameters", "rise_user_torque", "icl_energy"} <= set(names)


# -- progress -----------------------------------------------------------------------------------------
class TTY(io.StringIO):
    def isatty(self):
        return True


def test_progress_in_a_log_is_a_line_every_ten_percent():
    stream, now = io.StringIO(), [0.0]
    with ProgressBar("simulating x", stream=stream, delay=1.0, clock=lambda: now[0]) as bar:
        for k in range(1, 101):
            now[0] = 0.1 * k  # 10 s in all, 1% per 0.1 s
            bar(k / 100)
    lines = stream.getvalue().splitlines()
    # silent for the first second (10%), then one line per 10% step, the ETA at the run's own pace
    assert lines[0] == "simulating x: 10%, 9 s left"
    assert [ln.split(":")[1].split(",")[0].strip() for ln in lines] == [f"{10 * k}%" for k in range(1, 11)]
    assert lines[4] == "simulating x: 50%, 5 s left" and lines[-1] == "simulating x: 100%"


def test_the_eta_leaves_the_compilation_out():
    """A 100 s compilation, then 6 s for numba to write its cache, in the first 1% chunk; then 1 s per 10%:
    at 50% the ETA is 5 s (the run's own pace), not the 106 s the old bar extrapolated from the start."""
    stream, now = TTY(), [0.0]
    with ProgressBar("simulating", stream=stream, delay=1.0, width=10, clock=lambda: now[0]) as bar:
        now[0] = 100.0
        bar.restart()  # what the compile notice calls when numba is done
        now[0] = 106.0
        bar(0.01)  # the first chunk's report: the origin of the rate
        now[0] = 106.0 + 4.9
        bar(0.5)
        assert stream.getvalue().endswith(" 50%  5 s left"), stream.getvalue()
        now[0] += 20.0
        bar.exclude(20.0)  # a kernel of the run's first event compiled (a compile notice's listener says so)
        now[0] += 1.0
        bar(0.6)
        assert stream.getvalue().endswith(" 60%  4 s left"), stream.getvalue()


# -- the compile notice -------------------------------------------------------------------------------
@pytest.mark.skipif(PURE_PYTHON, reason="the notice is numba's")
def test_a_compiled_loop_is_announced_once_and_timed(tmp_path, monkeypatch):
    """The notice comes when numba starts compiling an engine loop (a controller's ``sampled_loop``), never for
    a loop numba already has, nor for other kernels; the time is kept for the next estimate."""
    import numba

    from smartgym.controllers.base import Controller

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))

    @numba.njit(cache=False)
    def helper(x):
        return 2.0 * x

    @numba.njit(cache=False)
    def probe_sampled(x):
        return helper(x) + 1.0

    class Probe(Controller):
        sampled_loop = staticmethod(probe_sampled)

    stream = io.StringIO()
    with ProgressBar("simulating probe", stream=stream) as bar, _compile_notice(bar):
        helper(1.0)  # not a loop: no notice, but its time is left out of the ETA
        assert stream.getvalue() == "" and bar.excluded > 0.0
        assert Probe.sampled_loop(1.0) == 3.0
        probe_sampled(2.0)  # compiled already: no second notice
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith("compiling the probe_sampled loop, once (numba keeps it")
    assert lines[1].startswith("compiled in ") and lines[1].endswith(" s")
    measured = json.loads(_compiling.timings_file().read_text())
    assert list(measured) == [f"{__name__}.{probe_sampled.py_func.__qualname__}"]
    # the next compilation of that loop (after an edit: a new cache) is announced with this time
    assert _compiling.describe(probe_sampled) == ("the probe_sampled loop", list(measured.values())[0])


def test_a_generated_loop_of_a_plugin_is_announced(tmp_path, monkeypatch):
    """The loops generated for a plug-in (a plug-in controller's, a family's on a plug-in user) are no class's
    attribute; they are announced too, by their generated module's prefix (before, they compiled in silence)."""
    import numba

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))

    def sampled_loop(x):
        return x + 1.0

    sampled_loop.__module__ = "smartgym_user_loops_0123456789abcdef"
    loop = numba.njit(cache=False)(sampled_loop)
    stream = io.StringIO()
    with ProgressBar("simulating probe", stream=stream) as bar, _compile_notice(bar):
        assert loop(1.0) == 2.0
    lines = stream.getvalue().splitlines()
    assert lines and lines[0].startswith("compiling the loop on the plug-in user, once"), lines


def test_the_estimate_is_the_table_until_measured(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    loop = SimpleNamespace(py_func=SimpleNamespace(__name__="self_optimizing_continuous", __module__="m",
                                                   __qualname__="self_optimizing_continuous"))  # fmt: skip
    label, seconds = _compiling.describe(loop)
    assert (label, seconds) == _compiling.estimates()["self_optimizing_continuous"]
    assert _compiling.about(seconds).startswith(", about ") and _compiling.about(None) == ""
    assert _compiling.about(87.0) == ", about 90 s" and _compiling.about(7.4) == ", about 7 s"


def test_a_family_declares_its_loops_estimates(tmp_path, monkeypatch):
    """The estimate before any measurement is the one the loop's family declares (``Family.compiles``), so that a
    family added in its own folder (or by a plug-in package) is announced by name without an edit of _compiling."""
    from smartgym.families import registry

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    probe = registry.Family(
        name="compile-probe",
        kinds=("compile_probe",),
        schema="smartgym.families.isotonic.scenario:SCHEMA",
        build="smartgym.families.isotonic.scenario:build",
        summarize="smartgym.families.isotonic.summary:summarize",
        compiles={"compile_probe_sampled": ("the probe's loop", 12.0)},
    )
    loop = SimpleNamespace(py_func=SimpleNamespace(__name__="compile_probe_sampled", __module__="m",
                                                   __qualname__="compile_probe_sampled"))  # fmt: skip
    registry.register(probe)
    try:
        assert _compiling.describe(loop) == ("the probe's loop", 12.0)
    finally:
        registry.unregister("compile-probe")
    assert _compiling.describe(loop) == ("the compile_probe_sampled loop", None)
    # the built-ins declare theirs in their folders: each family's two loops are named
    declared = _compiling.estimates()
    for name in ("velocity_field", "rise", "icl", "self_optimizing"):
        assert {f"{name}_continuous", f"{name}_sampled"} <= set(declared), name


# -- a reproduction's checks as they come -------------------------------------------------------------
def test_each_check_is_reported_before_the_next_run(monkeypatch):
    """run_all simulates a run when a check first asks for it, and check() reports each check at once, so a
    reproduction written as "run, then check" shows each check as soon as its run is done (the old run_all
    ran everything first, and nothing was reported before the end)."""
    events = []

    def fake_simulate(scenario, progress=None):
        events.append(("run", scenario.name))
        if progress is not None:
            progress(1.0)
        return SimpleNamespace(name=scenario.name, summary={"ok": True})

    monkeypatch.setattr(common, "simulate", fake_simulate)
    fractions = []
    by = common.run_all([SimpleNamespace(name="a"), SimpleNamespace(name="b")], fractions.append)
    with common.reporting(lambda c: events.append(("check", c["name"]))):
        checks = [common.check(r.name, r.summary["ok"], "") for r in by.values()]
    assert events == [("run", "a"), ("check", "a"), ("run", "b"), ("check", "b")]
    assert [c["name"] for c in checks] == ["a", "b"] and fractions == [0.5, 1.0]
    assert by["a"] is by["a"] and len(events) == 4  # each run once


# -- what the first run compiles ----------------------------------------------------------------------
def _cached_signatures(pattern: str) -> list[tuple]:
    """The argument types of every overload numba cached for the kernels whose index files match ``pattern``
    in this source tree's cache folder (an index is a pickled format version, then the pickled overloads)."""
    import pickle
    from pathlib import Path

    from numba import config

    found = []
    for path in Path(config.CACHE_DIR).glob(pattern):
        with path.open("rb") as f:
            pickle.load(f)
            _stamp, overloads = pickle.loads(f.read())
        found += [key[0] for key in overloads]
    return found


@pytest.mark.skipif(PURE_PYTHON, reason="numba's specializations")
def test_a_continuous_loop_compiles_its_right_hand_side_once():
    """The continuous loops call the family's right-hand side at every step and once more for the run's last
    sample. That last call passed literals (True; Part II's stage index 0), and numba compiles a call with
    literal arguments as a specialization of its own: the whole right-hand side again, a quarter of Part II's
    first compilation (benchmarks/README.md). No cached overload of a right-hand side has a literal argument."""
    from numba.core import types

    smartgym.simulate(smartgym.load_scenario(smartgym.builtin_path("crank-part1"), ["simulation.duration=0.01"]))
    signatures = _cached_signatures("velocity_field_*/kernels.velocity_field_rhs-*.nbi")
    # Part II's, when the CLI tests have run its demo scenario with this tree (its compilation takes minutes)
    signatures += _cached_signatures("self_optimizing_*/kernels.self_optimizing_stage_rhs-*.nbi")
    assert signatures, "the loop's right-hand side is not in numba's cache"
    literal = [s for s in signatures if any(isinstance(t, types.Literal) for t in s)]
    assert not literal, literal
