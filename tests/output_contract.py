"""The output contract's checker, ``shared/tools/check_output.py`` beside the repository (``../shared``), for every
test that saves an output folder. One place that finds it: a path written for one machine (``/work/shared``) is
absent on another, and a check guarded by ``is_file()`` there passes without checking anything."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

CHECK = Path(__file__).resolve().parents[2] / "shared" / "tools" / "check_output.py"


def check_output(*folders: Path) -> None:
    """Run the checker on ``folders``; a test skips, saying so, where the checker is not beside the repository."""
    if not CHECK.is_file():
        pytest.skip(f"{CHECK} is not on this machine")
    out = subprocess.run([sys.executable, str(CHECK), *map(str, folders)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
