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

A **plug-in user model** is named the same way in the [user] table (``kind = "plugin"``, ``file`` or ``module``,
``class``, [user.params]): a :class:`CompiledUser` with a compiled ``force(p, t, x, xd)`` kernel, the person's
torque on the crank. smartgym generates the loops of the scenario's controller family on it (every crank family,
the plug-in controllers' too, in both modes, and :class:`smartgym.runtime.VirtualMachine`:
:mod:`smartgym.users.plugin.loader`), cached and recompiled on an edit as a plug-in controller's are.
:func:`check_user` checks it. A :class:`PythonUser` (a plain ``force`` method) runs in the same places, slower: its
force is called through numba's object mode from the same generated loops.
"""

from __future__ import annotations

from smartgym._jit import kernel

__all__ = [
    "CompiledController",
    "CompiledUser",
    "PluginError",
    "PythonController",
    "PythonUser",
    "check_family",
    "check_user",
    "kernel",
]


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


class CompiledUser:
    """The base of a compiled plug-in user model: the person (or load) on the crank, as the engine simulates them.

    ``[user] kind = "plugin"`` with ``file`` (or ``module``) and ``class`` names it in a scenario; [user.params]
    override its defaults. Class attributes:

    ``params``
        dict name -> default float: its parameters, packed in this order as the array ``p`` its force reads.
    ``force``
        a module-level function of its file decorated with :func:`kernel` (or its name): ``force(p, t, x, xd)``
        returns the torque (N m) the person applies to the crank at time t (s), crank angle x (rad, unwrapped: it
        grows with the turns; take ``math.cos(x)`` or reduce it yourself for a periodic profile) and angular
        velocity xd (rad/s), positive in the direction of xd > 0. The engine's RK4 evaluates it at every stage
        (four times a step, on the stage's t, x and xd; in the sampled mode at each substep's stages too), so it
        must be a function of (t, x, xd) alone: no hidden state, no allocation, finite everywhere the run goes.
        Decorate it ``@kernel(inline=True)`` to inline it into the loops (faster per step, longer to compile).
    ``rates(params) -> dict`` (a classmethod, optional)
        its fastest dynamics, for the step-resolution check at loading (the engine cannot know them):
        ``"damping"``, the largest ``-dF/dxd`` it reaches (N m s/rad; the rate ``damping / M_min`` is checked
        against the plant's step as a Hill user's slope b is), and ``"bandwidth_hz"``, the highest frequency of
        its force in time (Hz; ``2 pi f`` is checked). Absent, both are 0: nothing is checked for it.
    ``doc``
        one line, citing the model's source.

    A plug-in user pushes a crank (``machine.kind`` rotary or constant_inertia); the elbow's stimulated muscle
    (``fes_muscle``) is not a force of (t, x, xd) and has no plug-in form. Controllers never read the user: a
    family that assumes a Hill surface (dynamic damping, the optimal field) takes it from its own [controller]
    keys, as for any non-Hill user."""

    params: dict[str, float] = {}
    force = None
    doc: str = ""

    @classmethod
    def rates(cls, params: dict) -> dict:
        """Its fastest dynamics at these parameters (see the class's docstring): none declared by default."""
        return {}


class PythonUser:
    """The Python level of a plug-in user: a plain class whose ``force(self, t, x, xd) -> float`` method is the
    person's torque on the crank (N m), with the meaning, units and rules of :class:`CompiledUser`'s force (a
    function of (t, x, xd) alone, finite everywhere the run goes), named in a scenario the same way.

    Class attributes: ``params`` (dict name -> default float; the scenario's [user.params] override them, and the
    instance has each as an attribute, ``self.t0``, and all of them as ``self.params``), ``doc``, and the
    classmethod ``rates(params)`` as for :class:`CompiledUser`. The instance is built once per scenario
    (``__init__`` takes no argument) and probed at loading as a compiled force is.

    It runs everywhere a :class:`CompiledUser` runs (every crank family, both modes, the plug-in controllers,
    :class:`smartgym.runtime.VirtualMachine`): the loops generated on a plug-in user are compiled, and a Python
    user's force in them is one call into Python through numba's object mode at every RK4 stage
    (:mod:`smartgym.users.plugin.python_force`). An exception inside ``force`` during a run ends it with one
    error naming the plug-in and the time (exit 2 from the CLI); a non-finite force is the engine's divergence.

    Speed (benchmarks/bench_python_user.py, 2026-12-17, 2 cores at load 2): examples/hill_user_python.py runs a
    30 s session at 1 kHz in 0.42 s continuous and 0.32 s sampled, 31x its compiled twin (examples/hill_user.py),
    2-3.5 us a force call (four a step in the continuous mode). Write it in Python to try a model; write it as a
    :class:`CompiledUser` to run it long or many times."""

    params: dict[str, float] = {}
    doc: str = ""

    def force(self, t: float, x: float, xd: float) -> float:
        raise NotImplementedError("a PythonUser defines force(self, t, x, xd)")

    @classmethod
    def rates(cls, params: dict) -> dict:
        """Its fastest dynamics at these parameters (:class:`CompiledUser`'s): none declared by default."""
        return {}


def check_user(plugin, params: dict | None = None, duration: float = 2.0) -> dict:
    """Check a plug-in user against the protocol; return what was measured, raise :class:`PluginError` naming the
    first failure.

    ``plugin`` is the class, or ``"path/to/file.py:Class"`` / ``"module:Class"``; ``params`` override its
    defaults. Checks: (1) the force runs on a parameter array of exactly the declared size, uncompiled, at a few
    points, and returns a finite number (a read outside it, a wrong signature, an exception are refused);
    (2) the compiled force equals its uncompiled source, to round-off, on 256 random (t, x, xd) with
    t in [0, 100] s, x in [0, 4 pi] rad, xd in [-10, 10] rad/s, and is finite there; (3) its declared
    ``rates`` are numbers >= 0, and ``damping`` bounds the slope ``-dF/dxd`` measured at those points (by a
    central difference); (4) a ``duration`` s run of a viscous brake (T = -2 xd,
    :mod:`smartgym.users.plugin.check_load`) on an arm crank with this user closes the energy ledger (user work
    + motor work = change of kinetic energy, to RK4's accuracy) and ends finite."""
    from smartgym.users.plugin.loader import check

    return check(plugin, params or {}, duration)
