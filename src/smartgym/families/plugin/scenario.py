"""A plug-in controller in a scenario: ``kind = "plugin"`` with the file or module and the class, and the
plug-in's own parameters in [controller.params] (:mod:`smartgym.plugins`)."""

from __future__ import annotations

from smartgym.scenarios import Scenario, ScenarioError
from smartgym.scenarios.schema import OPTIONAL, REQUIRED, Field, FilePath, Kind, NumberMap, String


def plugin_fields(classes: str) -> tuple[Field, ...]:
    """The keys that name a plug-in (a controller's or a user model's): its file or module, its class (one of
    ``classes``, for the reference) and its parameters."""
    return (
        Field("file", FilePath(what="a Python file"), "", "The plug-in's file (or give module).", OPTIONAL),
        Field("module", String(nonempty=True), "", "The plug-in's importable module (or give file).", OPTIONAL),
        Field("class", String(nonempty=True), "", f"The plug-in's class, a {classes}.", REQUIRED),
        Field("params", NumberMap(), "", "Values of the plug-in's parameters (absent: its defaults).", {}),
    )


SCHEMA = {
    "plugin": Kind(
        "A controller of your own, compiled or plain Python (sampled mode only), from a file or a module "
        "(smartgym.plugins: the protocol, and check_family to check it). The safety supervisor and the "
        "passivity layer stay between it and the plant.",
        plugin_fields("smartgym.plugins.CompiledController or PythonController"),
    ),
}


def build(scenario: Scenario, parts):
    """Load, check and compile the plug-in (a Python one: load and probe it, in the sampled mode only); any breach
    of the protocol is one ScenarioError naming it."""
    from smartgym.families.plugin.loader import design, load, python_design
    from smartgym.plugins import PluginError, PythonController

    c = scenario.data["controller"]
    key = "controller.file" if "file" in c else ("controller.module" if "module" in c else "controller.class")
    try:
        plugin = load(c.get("file"), c.get("module"), c["class"])
        if issubclass(plugin.cls, PythonController):
            if scenario.get("simulation.mode") != "sampled":
                raise ScenarioError(
                    "simulation.mode",
                    f"the Python plug-in {plugin.name} runs in the sampled mode only (a Python law cannot sit inside "
                    "the compiled continuous integration)",
                    'give simulation.mode = "sampled", or write it as a smartgym.plugins.CompiledController',
                )
            return python_design(plugin, c.get("params", {}))
        return design(plugin, c.get("params", {}))
    except PluginError as err:
        raise ScenarioError(f"controller.{err.field}" if err.field else key, str(err)) from None
