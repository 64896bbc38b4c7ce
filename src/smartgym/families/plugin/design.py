"""The engine's controller designs for a plug-in (:mod:`smartgym.plugins`): its parameters, its initial states and,
compiled, the loops generated for it (:mod:`smartgym.families.plugin.loader`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.controllers.base import Controller


class _FromLoops:
    """A design's kernel or loop that is the generated loops module's attribute of the same name."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, design, owner=None):
        return self if design is None else getattr(design.loops, self.name)


@dataclass(frozen=True, eq=False)
class _PluginDesign(Controller):
    """What both plug-in levels share: ``name`` (``file.py:Class``), the parameter vector ``p`` (the class's
    ``params`` order), initial states ``z0`` and the class (``plugin_class``), which declares the columns and the
    states' names."""

    name: str
    p: tuple[float, ...]
    z0: tuple[float, ...]
    plugin_class: type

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


@dataclass(frozen=True, eq=False)
class PluginController(_PluginDesign):
    """A compiled plug-in as the engine runs it: the shared fields and its generated loops module (``loops``), whose
    kernels and loops are the design's."""

    loops: object

    rhs = _FromLoops()
    law = _FromLoops()
    update = _FromLoops()
    continuous_loop = _FromLoops()
    sampled_loop = _FromLoops()
    period = _FromLoops()

    @property
    def loop_recipe(self):
        from smartgym.controllers.base import LoopRecipe

        return LoopRecipe(self.loops.__name__, "law", "update")

    @classmethod
    def of(cls, plugin, p: np.ndarray, z0: np.ndarray, loops) -> PluginController:
        return cls(plugin.name, tuple(float(v) for v in p), tuple(float(v) for v in z0), plugin.cls, loops)


@dataclass(frozen=True, eq=False)
class PythonPluginController(_PluginDesign):
    """A Python plug-in (:class:`smartgym.plugins.PythonController`) as the engine runs it: the shared fields and
    the class's instance (built with the parameters). It has no compiled loops: :meth:`run` closes its sampled
    loop in Python (:mod:`smartgym.families.plugin.python_loop`), and :func:`smartgym.simulate.run_plan` hands a
    plan to a design's ``run`` when it has one."""

    instance: object

    def run(self, plan, progress=None):
        """The plan's run, closed in Python: the Trajectory the batch engine would record."""
        from smartgym.families.plugin.python_loop import run

        return run(self, plan, progress)
