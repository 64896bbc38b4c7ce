"""Scenarios: TOML files that describe one simulated exercise session.

:func:`load_scenario` / :func:`parse_scenario` validate a file against :data:`schema.SCHEMA` and return a
resolved :class:`Scenario`; every problem is a one-line :class:`ScenarioError` naming the key. The
reference documentation is :func:`render_markdown`.
"""

from smartgym.scenarios.loader import (
    Scenario,
    builtin_description,
    builtin_names,
    builtin_path,
    load_scenario,
    parse_scenario,
)
from smartgym.scenarios.schema import SCHEMA, ScenarioError, render_markdown

__all__ = [
    "SCHEMA",
    "Scenario",
    "ScenarioError",
    "builtin_description",
    "builtin_names",
    "builtin_path",
    "load_scenario",
    "parse_scenario",
    "render_markdown",
]
