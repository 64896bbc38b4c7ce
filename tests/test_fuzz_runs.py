"""Whole drawn scenarios pushed to extremes, run through ``smartgym run`` in process (issue 12, "Done when").

Each case is a scenario of tests/strategies.py (every controller, both modes) with a short duration and up to
three edits that push it where runs used to end in nan or a traceback: gains scaled by up to 1e12 either way,
stiff dampers, odd control rates, substeps and output rates, faults with or without the supervisor, extreme
initial speeds and noise, and recorded users from files with odd bytes. Every case must end in one of:

- exit 0, with an output folder whose time series is finite in every column the engine checks
  (``engine.simulator.CHECKED_COLUMNS``: the plant, the torques, the ledger);
- exit 2, refused at loading: one line ``error: <key>: ...``, no output folder;
- exit 3, the run diverged: one line ``error: simulation: the run diverged: ...``, no output folder;

never a traceback, never another exit status. The outcomes are counted, written to ``$SMARTGYM_FUZZ_COUNTS``
(default ``/tmp/smartgym-fuzz-runs-counts.json``) and printed at the end of the module (docs/reliability.md).

Cases: the hypothesis profile's (``ci``: 20, ``deep``: 5,000), or ``SMARTGYM_FUZZ_RUNS`` (e.g. 5000). The figures
cost seconds a case (a run of 0.1 s takes milliseconds): a drawn share of the cases (about a third, hypothesis
favouring the first choice) draws them, the others save every file but the PNGs (``SMARTGYM_FUZZ_FIGURES=all`` or ``none`` to change that).
"""

from __future__ import annotations

import collections
import contextlib
import itertools
import json
import math
import os
import shutil
from pathlib import Path
from unittest import mock

import pandas as pd
import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartgym.cli import cli
from smartgym.engine.simulator import CHECKED_COLUMNS
from strategies import CONTROLLERS

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
CASES = int(os.environ.get("SMARTGYM_FUZZ_RUNS", "0")) or {"ci": 20, "deep": 5000}.get(PROFILE, 20)
COUNTS_FILE = Path(os.environ.get("SMARTGYM_FUZZ_COUNTS", "/tmp/smartgym-fuzz-runs-counts.json"))
FIGURES = os.environ.get("SMARTGYM_FUZZ_FIGURES", "some")
COUNTS: collections.Counter = collections.Counter()
EDITS: collections.Counter = collections.Counter()
_serial = itertools.count()

#: a few hundredths of a second to a third: a case is a few ms of simulation (compiled) plus its save
DURATIONS = (0.02, 0.05, 0.1, 0.3)
FACTORS = (1e-12, 1e-6, 1e-3, 0.1, 10.0, 1e3, 1e6, 1e12)
RATES = (1.0, 50.0, 333.0, 1000.0, 2000.0, 3000.0, 1e5)
SUBSTEPS = (1, 2, 3, 7, 64, 10**4, 10**9)


@pytest.fixture(scope="module", autouse=True)
def report_counts(request):
    yield
    cases = sum(n for k, n in COUNTS.items() if not k.endswith("with figures"))
    data = {"hypothesis_profile": PROFILE, "cases": cases, "outcomes": dict(COUNTS),
            "edits": dict(EDITS)}  # fmt: skip
    COUNTS_FILE.write_text(json.dumps(data, indent=2) + "\n")
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(f"\nfuzzed runs: {dict(COUNTS)} (profile {PROFILE}; details in {COUNTS_FILE})")


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-runs")


def _numeric_leaves(node, path=()):
    """Paths of the numbers in a table (bools and the kinds excluded)."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        if isinstance(v, bool):
            continue
        if isinstance(v, int | float):
            yield (*path, k)
        else:
            yield from _numeric_leaves(v, (*path, k))


def _set(node, path, value):
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value


def _get(node, path):
    for part in path:
        node = node[part]
    return node


# the bytes a recorded file may be spoiled with: the separators, quotes, nan, blanks, a BOM, Latin-1
ODD_BYTES = ["\x0c", "\x0b", "\u2028", "\u0085", "\r", '"', "'", ",", "nan", "inf", "1e999", " ", "\t", "#", "\ufeff",
             "\x00", "1_0", "0x1", "-", ".", "e", "\n", "\n\n", "t,F\n"]  # fmt: skip


@st.composite
def recording(draw) -> tuple[bytes, float]:
    """A recorded file: rows of a rate that may or may not sit on the step grid, covering some span, with up to
    three insertions of odd bytes; and how much of the run it covers (the caller sets the duration)."""
    rate = draw(st.sampled_from([100.0, 1000.0, 2000.0, 3000.0, 1234.5]))
    offset = draw(st.sampled_from([0.0, 0.0, -0.5 / rate, 1e-7, 0.01]))
    span = draw(st.sampled_from([0.01, 0.05, 0.3, 1.0]))
    amp = draw(st.sampled_from([0.0, 1.0, 20.0, 1e6]))
    n = max(2, int(span * rate) + 1)
    lines = [f"{offset + i / rate:.9g},{amp * math.sin(7.0 * i / rate):.6g}" for i in range(n)]
    text = ("t,F\n" if draw(st.booleans()) else "") + draw(st.sampled_from(["\n", "\r\n"])).join(lines) + "\n"
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.sampled_from(ODD_BYTES)) + text[at:]
    data = text.encode("utf-8")
    if draw(st.integers(0, 9)) == 0:
        data = data.replace(b"0", b"\xe9", 1)  # not UTF-8
    return data, span


@st.composite
def extreme_scenario(draw, folder: Path) -> dict:
    """A drawn scenario of any controller, short, with up to three extreme edits."""
    family = draw(st.sampled_from(sorted(CONTROLLERS)))
    mode = draw(st.sampled_from(["sampled", "continuous"]))
    d = draw(CONTROLLERS[family](mode=mode, passivity=draw(st.sampled_from(["tank", "off"]))))
    sim = d["simulation"]
    rate = sim["control_rate"]
    sim["duration"] = max(1, round(draw(st.sampled_from(DURATIONS)) * rate)) / rate
    edits = draw(st.lists(st.sampled_from(["gain", "damper", "rate", "substeps", "output_rate", "faults",
                                           "faults_without_safety", "initial", "noise", "recorded", "effort"]),
                          max_size=3))  # fmt: skip
    for edit in edits:
        EDITS[edit] += 1
        if edit == "gain":
            leaves = sorted(_numeric_leaves(d["controller"]), key=repr)
            if leaves:
                path = draw(st.sampled_from(leaves))
                _set(d["controller"], path, _get(d["controller"], path) * draw(st.sampled_from(FACTORS)))
        elif edit == "damper" and family != "icl":
            if "hill" not in d["controller"] and d["user"]["kind"] == "hill" and family == "part1":
                d["controller"]["hill"] = {"kind": "hill", "a": d["user"]["a"], "b": d["user"]["b"]}
            d["user"] = {"kind": "damper", "c": draw(st.sampled_from([1e-3, 1.0, 50.0, 200.0, 1e3, 1e4, 1e7]))}
        elif edit == "rate":
            sim["control_rate"] = draw(st.sampled_from(RATES))
            sim["duration"] = max(1, round(sim["duration"] * sim["control_rate"])) / sim["control_rate"]
        elif edit == "substeps":
            sim["substeps"] = draw(st.sampled_from(SUBSTEPS))
        elif edit == "output_rate":
            sim["output_rate"] = sim["control_rate"] / draw(st.sampled_from([1, 2, 7, 10, 1000, 0.5]))
        elif edit in ("faults", "faults_without_safety"):
            sim["mode"] = "sampled"
            fault = {
                "kind": draw(st.sampled_from(["nan", "dropout", "stale", "spike", "bias", "delay", "quantization",
                                              "torque_saturation"])),
                "signal": draw(st.sampled_from(["position", "velocity", "force", "all"])),
                "start": draw(st.sampled_from([0.0, 0.5 * sim["duration"], sim["duration"], 1e6])),
                "size": draw(st.sampled_from([0.0, 1e-3, 1.0, 1e3, 1e6, -1.0])),
            }  # fmt: skip
            if fault["kind"] == "torque_saturation":
                fault["signal"] = "torque"
            if draw(st.booleans()):
                fault["duration"] = draw(st.sampled_from([1e-4, 0.01, 1e6]))
            d["faults"] = [*d.get("faults", []), fault]
            if edit == "faults_without_safety":
                d.pop("safety", None)
        elif edit == "initial":
            d["machine"]["xdot0"] = draw(st.sampled_from([-1e3, 1e-300, 50.0, 1e6]))
        elif edit == "noise":
            sim["torque_noise"] = draw(st.sampled_from([1e-3, 10.0, 1e6]))
        elif edit == "recorded" and family != "icl":
            data, _span = draw(recording())
            path = folder / f"force-{next(_serial)}.csv"
            path.write_bytes(data)
            if "hill" not in d["controller"] and d["user"]["kind"] == "hill" and family == "part1":
                d["controller"]["hill"] = {"kind": "hill", "a": d["user"]["a"], "b": d["user"]["b"]}
            d["user"] = {"kind": "recorded", "file": str(path)}
            after = draw(st.sampled_from([None, "refuse", "hold", "zero", "repeat"]))
            if after is not None:
                d["user"]["after_end"] = after
        elif edit == "effort" and d["user"]["kind"] == "hill":
            d["user"]["effort"] = {"kind": "step", "at": 0.0, "factor": draw(st.sampled_from([0.0, 10.0, 1e6]))}
    return d


def _check(result, out: Path) -> str:
    """The outcome of one case (see the module's doc), or an assertion error."""
    assert "Traceback" not in result.output, result.output
    if result.exit_code == 0:
        assert out.is_dir(), result.output
        df = pd.read_parquet(out / "timeseries.parquet")
        for name in CHECKED_COLUMNS:
            if name in df:
                col = df[name].to_numpy(dtype=float)
                assert (col == col).all() and (abs(col) < math.inf).all(), (name, result.output)
        json.loads((out / "summary.json").read_text())
        shutil.rmtree(out)
        return "ran (exit 0, finite)"
    assert not out.exists(), "a failed run must leave no output folder"
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, (result.exit_code, result.stderr, result.exception)
    if result.exit_code == 2:
        assert lines[0].startswith("error: ") and ": " in lines[0][len("error: ") :], lines[0]
        return "refused (exit 2)"
    assert result.exit_code == 3, (result.exit_code, result.output, result.exception)
    assert lines[0].startswith("error: simulation: the run diverged: "), lines[0]
    return "diverged (exit 3)"


@settings(max_examples=CASES, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_extreme_scenarios_end_finite_or_with_one_line(scratch, data):
    """Every drawn case: exit 0 and finite, exit 2 refused, or exit 3 diverged; one line, no traceback, no
    folder left by a failure."""
    d = data.draw(extreme_scenario(scratch))
    path, out = scratch / "case.toml", scratch / "case-out"
    shutil.rmtree(out, ignore_errors=True)
    try:
        path.write_text(tomli_w.dumps(d), encoding="utf-8")
    except (TypeError, ValueError):  # not writable as TOML
        COUNTS["not writable as TOML"] += 1
        return
    figures = FIGURES == "all" or (FIGURES == "some" and data.draw(st.integers(0, 9)) == 0)
    with contextlib.ExitStack() as stack:
        if not figures:
            stack.enter_context(mock.patch("smartgym.results.save.render_pngs", lambda result, dpi: {}))
        result = CliRunner().invoke(cli, ["run", str(path), "--out", str(out)])
    outcome = _check(result, out)
    COUNTS[outcome] += 1
    COUNTS[f"{outcome}, with figures"] += figures
