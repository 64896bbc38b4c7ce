"""Every built-in scenario and reproduction keeps the output contract (shared/tools/check_output.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import smartgym
from smartgym.reproductions import REPRODUCTIONS

CHECK = Path(__file__).resolve().parents[2] / "shared" / "tools" / "check_output.py"


def check_output(*folders: Path) -> None:
    if not CHECK.is_file():
        pytest.skip(f"{CHECK} is not on this machine")
    out = subprocess.run([sys.executable, str(CHECK), *map(str, folders)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.parametrize("name", smartgym.builtin_names())
def test_builtin_scenario_keeps_the_output_contract(name, tmp_path):
    scenario = smartgym.load_scenario(smartgym.builtin_path(name)).with_overrides(["simulation.duration=3"])
    folder = smartgym.simulate(scenario).save(tmp_path / name)
    check_output(folder)
    assert json.loads((folder / "summary.json").read_text())["passivity"]["passive"]


@pytest.mark.slow
def test_part1_reproduction_passes_its_checks_and_keeps_the_contract(tmp_path):
    """The reproduction's claims (Theorems 1, 2, passivity, Sec. IV realization) all hold."""
    summary = REPRODUCTIONS["li-horowitz-part1"].run(tmp_path / "rep")
    failed = [c for c in summary["checks"] if not c["passed"]]
    assert not failed, failed
    assert len(summary["checks"]) == 7
    check_output(*[p for p in (tmp_path / "rep").iterdir() if p.is_dir()])
    assert (tmp_path / "rep" / "index.html").is_file() and (tmp_path / "rep" / "realization.png").is_file()
