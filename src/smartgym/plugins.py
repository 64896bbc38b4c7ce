"""Controllers from outside the package: what a plug-in author writes, and the checker to run in their own CI.

A compiled plug-in is a class in a file (or an importable module) of the author's, named in a scenario::

    [controller]
    kind = "plugin"
    file = "speed_limit.py"     # or module = "acme.laws"
    class = "SpeedLimit"
    [controller.params]
    kd = 8.0

The class subclasses :class:`CompiledController` and declares, as class attributes, its parameters (``params``:
name -> default, floats), its continuous states (``states``: names; ``initial``: name -> value, default 0), its own
recorded columns (``outputs``) and its kernels, module-level functions decorated with :func:`kernel`:

``law(p, t, x, xd, force, y, o, dy, out)``
    one evaluation of the control law at time t (s), on the measured position x (rad; on a crank its angle in
    [0, 2 pi)), velocity xd (rad/s) and user force (N m); ``p`` the parameters in the order of ``params``; the
    states at ``y[o + i]`` (i in the order of ``states``), their derivatives to be written to ``dy[o + i]``.
    It writes ``out[0]`` the torque (N m), ``out[1]`` the desired velocity (rad/s), ``out[2]`` the power it
    dissipates (W), ``out[3]`` the energy it stores (J), and ``out[4 + j]`` its output j. It must not allocate.
``update(p, t, y, o, x, xd)`` (optional)
    once per control period, at its end t, on the measured x and xd: a discrete change of its states.

The engine integrates the states (the law returns derivatives, never integrates itself), and the safety
supervisor and the passivity layer stay between the plug-in and the plant as for every family. smartgym writes,
beside its compiled cache, a module that names the plug-in's kernels as globals and builds the engine's loops on
them (:mod:`smartgym.families.plugin.loader`), so a plug-in is compiled and cached like a built-in family, and
an edit of the plug-in's source (its hash names the generated module) recompiles it.

:func:`check_family` checks the protocol (as Gymnasium's ``check_env`` checks an environment): the compiled law
equals its uncompiled source, it writes only the outputs and states it declares, and a short run's energy ledger
closes.
"""

from __future__ import annotations

from smartgym._jit import kernel

__all__ = ["CompiledController", "PluginError", "check_family", "kernel"]


class PluginError(ValueError):
    """A plug-in that breaks the protocol: ``plugin`` names it (``file:Class``), the message says what is wrong."""

    def __init__(self, plugin: str, problem: str):
        self.plugin, self.problem = plugin, problem
        super().__init__(f"plug-in {plugin}: {problem}")


class CompiledController:
    """The base of a compiled plug-in controller (see the module's docstring for the protocol).

    Class attributes: ``params`` (dict name -> default float), ``states`` (tuple of names), ``initial`` (dict
    name -> initial value, default 0), ``outputs`` (tuple of column names), ``law`` and ``update`` (the kernels, or
    their names in the class's module), ``doc`` (one line, cite the law's source)."""

    params: dict[str, float] = {}
    states: tuple[str, ...] = ()
    initial: dict[str, float] = {}
    outputs: tuple[str, ...] = ()
    law = None
    update = None
    doc: str = ""


def check_family(plugin, params: dict | None = None, duration: float = 2.0) -> dict:
    """Check a compiled plug-in against the protocol; return what was measured, raise :class:`PluginError`
    naming the first failure.

    ``plugin`` is the class, or ``"path/to/file.py:Class"`` / ``"module:Class"``; ``params`` override its
    defaults. Checks: (1) the law and the update run on arrays of exactly the declared sizes (a write outside
    them is refused), with finite outputs; (2) the compiled law equals its uncompiled source, to round-off, on 64
    random measurements and states; (3) a ``duration`` s run of the law in the engine, on an arm crank with a
    Hill user, closes the energy ledger (user work + motor work = change of kinetic energy, to RK4's accuracy)
    and ends finite."""
    from smartgym.families.plugin.loader import check

    return check(plugin, params or {}, duration)
