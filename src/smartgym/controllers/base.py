"""The protocol every controller design keeps, so that the Simulator (and later a hardware loop) can run it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LoopRecipe:
    """How a family's loops are built, so that they can be built again on another user (a plug-in user,
    :mod:`smartgym.users.plugin.loader`, generates them with its own force in place of the built-in
    dispatch :func:`smartgym.users.kernels.user_force`). The names are kernels of ``module``:

    - ``law`` and ``update``: the engine's law and per-period update (:mod:`smartgym.engine.closed_loop`); the
      continuous loop is :func:`~smartgym.engine.closed_loop.continuous_steps` on ``closed_loop_rhs(law, ...)``
      and the sampled one :func:`~smartgym.engine.closed_loop.sampled_steps` on the law;
    - ``applied``: the sampled loop's per-period kernel on the torque applied (a virtual energy store's
      correction, :mod:`smartgym.engine.closed_loop`); None for a family without one (the engine's
      :func:`~smartgym.engine.period.no_applied`);
    - for a family whose continuous loop is :func:`~smartgym.engine.closed_loop.split_steps` (a linear part in
      closed form): ``stage_law`` (for :func:`smartgym.engine.plant.closed_loop_stage_rhs`), ``advance`` and
      ``n_rk`` (a kernel ``n_rk(cp) -> int``, the length of the part RK4 integrates)."""

    module: str
    law: str
    update: str
    applied: str | None = None
    stage_law: str | None = None
    advance: str | None = None
    n_rk: str | None = None


class DesignError(ValueError):
    """A controller design that breaks an assumption of its paper. ``key`` names the scenario field."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key, self.problem = key, message


class Controller:
    """What the Simulator asks of a controller design (a protocol; the controllers implement it).

    ``rhs``, ``law`` and ``update`` its compiled kernels and ``continuous_loop``, ``sampled_loop`` the engine's
    loops built on them, ``pack()`` its parameters for them,
    ``initial_state(x0, xdot0)`` its continuous state
    z(0), ``output_columns`` the names of its own recorded signals, ``initial_discrete_state()`` its
    discrete state q(0), and, for controllers with events (a supervisor), ``next_event(q)``: the time of
    the next event (``inf`` when none), and ``on_event(t, y, q, measured)``: the transition at that time, which
    may change q and the controller's part of y. It sees only the controller's own state, as on a machine.
    """

    output_columns: tuple[str, ...] = ()
    #: compiled kernels: the closed-loop right-hand side, the law, the per-period update
    #: (see :mod:`smartgym.engine.closed_loop`)
    rhs = None
    law = None
    update = None
    #: the engine's two loops for this family, compiled with its kernels (see closed_loop's docstring)
    continuous_loop = None
    sampled_loop = None
    #: one control period on a measurement, with the family's law and update (:mod:`smartgym.engine.period`), for
    #: :class:`smartgym.runtime.Runtime`
    period = None
    #: scratch the law needs after its outputs in ``out`` (a law may not allocate)
    scratch_size = 0
    #: how its loops are built (:class:`LoopRecipe`), to build them again on a plug-in user; None: it cannot run one
    loop_recipe: LoopRecipe | None = None
    #: kernels whose first compilation may run in parallel, per mode: groups of ``"module:kernel(signature)"``, the
    #: first compiled before the loop, the others in a background process (:mod:`smartgym._ahead`); none by default
    compile_ahead: dict[str, tuple[tuple[str, ...], ...]] = {}

    def initial_discrete_state(self) -> np.ndarray:
        return np.zeros(1)

    def memory_items(self) -> list[tuple[float, str, str, str]]:
        """What the design allocates that grows with its settings, as (bytes, scenario key, what, fix), for the
        run's memory budget checked at loading (:func:`smartgym.build.build`); none by default."""
        return []

    def state_names(self) -> tuple[str, ...]:
        """The names of the continuous state z's entries, in order (``z0``, ``z1``, ... unless the family names
        them)."""
        return tuple(f"z{i}" for i in range(len(self.initial_state(0.0, 0.0))))

    def on_start(self, y: np.ndarray, q: np.ndarray, measured: tuple[float, float]) -> None:
        """Complete the discrete state before the first step, from the controller's initial state in y(0) and
        the first ``measured`` (position, velocity): the supervised sample at t = 0 in the sampled mode, the
        initial state itself in the continuous mode (nothing by default; e.g. a buffer of past samples that
        starts with the sample at t = 0). The plant's part of y is the simulated truth: not to be read."""

    def next_event(self, q: np.ndarray) -> float:
        return math.inf

    def on_event(self, t: float, y: np.ndarray, q: np.ndarray, measured: tuple[float, float]) -> None:
        """An event at t, with the ``measured`` (position, velocity) at t (as :meth:`on_start`); none by
        default."""

    def warm_events(self, y: np.ndarray, q: np.ndarray, measured: tuple[float, float]) -> None:
        """A dry run of the start and the events on the copies ``y``, ``q`` of the initial state, so that what they
        call is compiled (or loaded) before a fixed-rate loop starts (:class:`smartgym.runtime.Runtime`), not at
        its first event. By default the start and the first event; a family whose events take several paths
        exercises each."""
        self.on_start(y, q, measured)
        t_event = self.next_event(q)
        if math.isfinite(t_event):
            self.on_event(max(float(t_event), 0.0), y, q, measured)
