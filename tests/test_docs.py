"""Documentation stays true: the scenario reference is generated, every public object has a docstring."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from pathlib import Path

import smartgym
from smartgym.scenarios import render_markdown

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_reference_is_the_schema():
    """docs/scenarios.md is render_markdown() verbatim; regenerate it when the schema changes."""
    assert (ROOT / "docs" / "scenarios.md").read_text() == render_markdown()


def test_every_public_module_class_and_function_has_a_docstring():
    missing = []
    for info in pkgutil.walk_packages(smartgym.__path__, "smartgym."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        if not (mod.__doc__ or "").strip():
            missing.append(info.name)
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isclass(obj) or inspect.isfunction(obj) or hasattr(obj, "py_func"):
                if not (inspect.getdoc(obj) or "").strip():
                    missing.append(f"{info.name}.{name}")
    assert not missing, f"undocumented: {missing}"
