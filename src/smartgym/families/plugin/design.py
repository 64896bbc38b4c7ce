"""The engine's controller design for a compiled plug-in (:mod:`smartgym.plugins`): its parameters, its initial
states and the loops generated for it (:mod:`smartgym.families.plugin.loader`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.controllers.base import Controller


@dataclass(frozen=True, eq=False)
class PluginController(Controller):
    """A plug-in as the engine runs it: ``name`` (``file.py:Class``), its parameter vector ``p`` (the class's
    ``params`` order), initial states ``z0``, the class (``plugin_class``) and its generated loops module."""

    name: str
    p: tuple[float, ...]
    z0: tuple[float, ...]
    plugin_class: type
    loops: object

    kind = "plugin"

    @classmethod
    def of(cls, plugin, p: np.ndarray, z0: np.ndarray, loops) -> PluginController:
        return cls(plugin.name, tuple(float(v) for v in p), tuple(float(v) for v in z0), plugin.cls, loops)

    @property
    def output_columns(self) -> tuple[str, ...]:
        return tuple(self.plugin_class.outputs)

    @property
    def rhs(self):
        return self.loops.rhs

    @property
    def law(self):
        return self.loops.law

    @property
    def update(self):
        return self.loops.update

    @property
    def loop_recipe(self):
        from smartgym.controllers.base import LoopRecipe

        return LoopRecipe(self.loops.__name__, "law", "update")

    @property
    def continuous_loop(self):
        return self.loops.continuous_loop

    @property
    def sampled_loop(self):
        return self.loops.sampled_loop

    @property
    def period(self):
        return self.loops.period

    def state_names(self) -> tuple[str, ...]:
        return tuple(self.plugin_class.states)

    @property
    def params(self) -> dict[str, float]:
        return dict(zip(self.plugin_class.params, self.p, strict=True))

    def pack(self) -> np.ndarray:
        return np.array(self.p, dtype=float)

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        return np.array(self.z0, dtype=float)


@dataclass(frozen=True, eq=False)
class PythonPluginController(Controller):
    """A Python plug-in (:class:`smartgym.plugins.PythonController`) as the engine runs it: ``name``, its
    parameters ``p``, initial states ``z0``, the class and its instance (built with the parameters). It has no
    compiled loops: :meth:`run` closes its sampled loop in Python (:mod:`smartgym.families.plugin.python_loop`),
    and :func:`smartgym.simulate.run_plan` hands a plan to a design's ``run`` when it has one."""

    name: str
    p: tuple[float, ...]
    z0: tuple[float, ...]
    plugin_class: type
    instance: object

    kind = "plugin"

    @property
    def output_columns(self) -> tuple[str, ...]:
        return tuple(self.plugin_class.outputs)

    def state_names(self) -> tuple[str, ...]:
        return tuple(self.plugin_class.states)

    @property
    def params(self) -> dict[str, float]:
        return dict(zip(self.plugin_class.params, self.p, strict=True))

    def pack(self) -> np.ndarray:
        return np.array(self.p, dtype=float)

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        return np.array(self.z0, dtype=float)

    def run(self, plan, progress=None):
        """The plan's run, closed in Python: the Trajectory the batch engine would record."""
        from smartgym.families.plugin.python_loop import run

        return run(self, plan, progress)
