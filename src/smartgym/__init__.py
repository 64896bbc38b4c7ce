"""smartgym: control of smart exercise and rehabilitation machines.

>>> import smartgym
>>> scenario = smartgym.load_scenario(smartgym.builtin_path("crank-part1"))
>>> result = smartgym.simulate(scenario)
>>> result.save("out")

The public names load on first use (PEP 562): ``import smartgym`` takes about 20 ms and loads neither numba,
scipy, pandas nor matplotlib. Loading a scenario loads numba and scipy (the schema checks each periodic
function's extrema with the compiled evaluation), ``simulate`` pandas, saving a run matplotlib.
"""

from __future__ import annotations

import sys as _sys
import types as _types
from typing import TYPE_CHECKING, Any

from smartgym._lazy import lazy_names as _lazy_names

__version__ = "0.1.0"

#: public name -> the module that defines it (imported when the name is first used)
_LAZY: dict[str, str] = {
    "DivergenceError": "smartgym.engine.simulator",
    "Result": "smartgym.results.result",
    "Scenario": "smartgym.scenarios.loader",
    "ScenarioError": "smartgym.scenarios.schema",
    "builtin_names": "smartgym.scenarios.loader",
    "builtin_path": "smartgym.scenarios.loader",
    "load_scenario": "smartgym.scenarios.loader",
    "parse_scenario": "smartgym.scenarios.loader",
    "simulate": "smartgym.simulate",
    "Runtime": "smartgym.runtime",
    "VirtualMachine": "smartgym.runtime",
}

__all__ = sorted(_LAZY)

if TYPE_CHECKING:  # what a type checker sees ("X as X": re-exported)
    from smartgym.engine.simulator import DivergenceError as DivergenceError
    from smartgym.results.result import Result as Result
    from smartgym.runtime import Runtime as Runtime
    from smartgym.runtime import VirtualMachine as VirtualMachine
    from smartgym.scenarios.loader import Scenario as Scenario
    from smartgym.scenarios.loader import builtin_names as builtin_names
    from smartgym.scenarios.loader import builtin_path as builtin_path
    from smartgym.scenarios.loader import load_scenario as load_scenario
    from smartgym.scenarios.loader import parse_scenario as parse_scenario
    from smartgym.scenarios.schema import ScenarioError as ScenarioError
    from smartgym.simulate import simulate as simulate


__getattr__, __dir__ = _lazy_names(globals(), _LAZY)


class _Package(_types.ModuleType):
    """The package's module type. Importing a submodule sets the package's attribute of that name to the
    submodule; ``smartgym.simulate`` is a function *and* a submodule, so whichever imports the submodule first
    (``from smartgym.simulate import run_plan``) would leave the module where the function was expected."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, _types.ModuleType) and _LAZY.get(name) == value.__name__ == f"{__name__}.{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
