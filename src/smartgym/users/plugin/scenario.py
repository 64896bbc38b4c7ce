"""The plug-in user in a scenario: its [user] table, its build (loaded, probed, compiled) and the rates it declares
(smartgym.build's step rule cannot know a plug-in's dynamics otherwise)."""

from __future__ import annotations

import math
from pathlib import Path

from smartgym.families.plugin.scenario import plugin_fields
from smartgym.scenarios.schema import Kind

SCHEMA = {
    "plugin": Kind(
        "A user model of your own, from a file or a module: compiled (smartgym.plugins.CompiledUser: a force "
        "kernel force(p, t, x, xd) in N m) or plain Python (smartgym.plugins.PythonUser: a method force(self, t, "
        "x, xd), slower); check_user to check it. For a crank (machine.kind rotary or constant_inertia).",
        plugin_fields("smartgym.plugins.CompiledUser or PythonUser"),
    ),
}


def build(d: dict, seed: int, base_dir: Path):
    """A plug-in user (:class:`smartgym.plugins.CompiledUser` or ``PythonUser``): loaded, probed, compiled; any
    breach of the protocol is one ScenarioError naming it and the [user] key at fault."""
    from smartgym.plugins import PluginError
    from smartgym.scenarios import ScenarioError
    from smartgym.users.plugin.loader import build_user

    key = "user.file" if "file" in d else ("user.module" if "module" in d else "user.class")
    try:
        return build_user(d, base_dir)
    except PluginError as err:
        raise ScenarioError(f"user.{err.field}" if err.field else key, str(err)) from None


def rates(d: dict, user, least_inertia: float) -> list[tuple[str, float, str]]:
    """What the class's ``rates(params)`` declares: its damping over the least inertia, and its bandwidth."""
    r = user.rates()
    m = least_inertia
    out = []
    if r["damping"] > 0.0:
        out.append(
            ("user.class", r["damping"] / m, f"the damping its rates() declare / M_min = {r['damping']:.4g} / {m:.4g}")
        )
    if r["bandwidth_hz"] > 0.0:
        f = r["bandwidth_hz"]
        out.append(("user.class", 2.0 * math.pi * f, f"the bandwidth its rates() declare, {f:.4g} Hz"))
    return out
