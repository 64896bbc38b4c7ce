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
    one evaluation of the control law at time t (s), on the measured position x (rad, a float; the crank's
    angle, unwrapped: it grows with the turns), velocity xd (rad/s) and user force (N m); ``p`` the parameters
    in the order of ``params``; the states at ``y[o + i]`` (i in the order of ``states``), their derivatives
    to be written to ``dy[o + i]``. It writes ``out[0]`` the torque (N m), ``out[1]`` the desired velocity
    (rad/s), ``out[2]`` the power it dissipates (W), ``out[3]`` the energy it stores (J), and ``out[4 + j]``
    its output j. It must not allocate.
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

A **Python plug-in** is the other level: a plain class subclassing :class:`PythonController`, whose law is an
ordinary method (no numba, anything Python can do), named in a scenario the same way (``kind = "plugin"``, file or
module, class). It is slow (measured in :class:`PythonController`'s docstring) and runs in the sampled mode only:
its loop is closed in Python around the same compiled pieces as every sampled controller's (the sample through the
sensors and the supervisor, then the supervisor's torque limits, the passivity tank, the actuator and the plant),
so the supervisor and the passivity layer stay between it and the plant here too
(:mod:`smartgym.families.plugin.python_loop`).
"""

from __future__ import annotations

from smartgym._jit import kernel

__all__ = ["CompiledController", "PluginError", "PythonController", "check_family", "kernel"]


class PluginError(ValueError):
    """A plug-in that breaks the protocol: ``plugin`` names it (``file:Class``), the message says what is wrong;
    ``field`` is the [controller] key at fault when it is not the plug-in's source itself (``"class"``,
    ``"params"``)."""

    def __init__(self, plugin: str, problem: str, field: str | None = None):
        self.plugin, self.problem, self.field = plugin, problem, field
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


class PythonController:
    """The base of a Python plug-in controller: a plain class, run in the sampled mode (``simulation.mode =
    "sampled"``), behind the safety supervisor and the passivity layer.

    Class attributes, as for :class:`CompiledController`: ``params`` (dict name -> default float; the scenario's
    [controller.params] override them, and the instance has each as an attribute, ``self.kd``, and all of them
    as ``self.params``), ``states`` (names of its continuous states z), ``initial`` (name -> z(0), default 0),
    ``outputs`` (names of its own recorded columns), ``doc`` (one line, cite the law's source). Methods:

    ``law(self, t, x, xd, force, z) -> (torque, v_desired, dissipated_power, stored_energy, dz, outputs)``
        the law at time t (s) on the supervised measurement: position x (rad, unwrapped), velocity xd (rad/s),
        user force (N m), and its states ``z`` (a tuple, in the order of ``states``). It returns the torque it asks for
        (N m), its desired velocity (rad/s, recorded as ``v_desired``; 0 if it has none: every output must be
        finite), the power it dissipates (W) and the energy it stores (J) (the ledger of Part I eq. 7),
        ``dz`` the derivatives of its states (a sequence of ``len(states)``; ``()`` without states) and
        ``outputs`` its columns' values (a sequence of ``len(outputs)``). It must not change ``z``.
    ``update(self, t, z, x, xd) -> z`` (optional)
        once per control period, at its end t, on the measured x and xd: a discrete change of its states,
        returning the new z.

    The states are integrated as a compiled law's are: one RK4 step per control period with the measurement
    held (four calls of ``law``, at t, t + dt/2 twice and t + dt; a law without states is called once, the
    three other stages having nothing to integrate). The instance is built once per run (``__init__`` takes no
    argument); keep the law free of hidden state (what changes belongs in z or ``update``).

    Speed (benchmarks/bench_python_plugin.py, 2026-12-17, 2 cores at load 4, sampled at 1 kHz): the speed
    limiter of examples/speed_limit_python.py runs 460,000 control periods per second (2.2 us a period), 4.5x
    the time of its compiled twin (examples/speed_limit.py, 2.1 million a second); a law with two states (four
    calls a period) 85,000 a second (12 us, 24x). So a 1 kHz session of an hour takes seconds to a minute. Write
    it in Python to try an idea; write it as a :class:`CompiledController` to run it long or many times.
    """

    params: dict[str, float] = {}
    states: tuple[str, ...] = ()
    initial: dict[str, float] = {}
    outputs: tuple[str, ...] = ()
    doc: str = ""
    update = None

    def law(self, t: float, x: float, xd: float, force: float, z: tuple) -> tuple:
        raise NotImplementedError("a PythonController defines law(self, t, x, xd, force, z)")


def check_family(plugin, params: dict | None = None, duration: float = 2.0) -> dict:
    """Check a plug-in against the protocol; return what was measured, raise :class:`PluginError`
    naming the first failure.

    ``plugin`` is the class, or ``"path/to/file.py:Class"`` / ``"module:Class"``; ``params`` override its
    defaults. Checks: (1) the law and the update run on arrays of exactly the declared sizes (a write outside
    them is refused), with finite outputs; (2) the compiled law equals its uncompiled source, to round-off, on 64
    random measurements and states; (3) a ``duration`` s run of the law in the engine, on an arm crank with a
    Hill user, closes the energy ledger (user work + motor work = change of kinetic energy, to RK4's accuracy)
    and ends finite. A :class:`PythonController` gets (1), on its law's and update's returns, and (3) in the
    sampled mode."""
    from smartgym.families.plugin.loader import check

    return check(plugin, params or {}, duration)
