"""smartgym: control of smart exercise and rehabilitation machines.

>>> import smartgym
>>> scenario = smartgym.load_scenario(smartgym.builtin_path("crank-part1"))
>>> result = smartgym.simulate(scenario)
>>> result.save("out")
"""

from smartgym.engine import DivergenceError
from smartgym.results import Result
from smartgym.scenarios import (
    Scenario,
    ScenarioError,
    builtin_names,
    builtin_path,
    load_scenario,
    parse_scenario,
)
from smartgym.simulate import simulate

__version__ = "0.1.0"

__all__ = [
    "DivergenceError",
    "Result",
    "Runtime",
    "Scenario",
    "ScenarioError",
    "builtin_names",
    "builtin_path",
    "load_scenario",
    "parse_scenario",
    "simulate",
    "VirtualMachine",
]


def __getattr__(name: str):
    """``Runtime`` and ``VirtualMachine`` (:mod:`smartgym.runtime`), imported when first asked for."""
    if name in ("Runtime", "VirtualMachine"):
        from smartgym import runtime

        return getattr(runtime, name)
    raise AttributeError(f"module 'smartgym' has no attribute {name!r}")
