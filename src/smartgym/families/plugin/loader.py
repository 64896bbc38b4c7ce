"""Loading a compiled plug-in controller (:mod:`smartgym.plugins`): find its class, check it against the protocol
on arrays of exactly its declared sizes, and generate the module of its engine loops.

The engine's loops must *name* the law they inline as a module global to be cached (a loop that took it as an
argument would recompile in every process: :mod:`smartgym.engine.closed_loop`). So for each plug-in a small
module is written beside the compiled cache (:func:`smartgym._jit.cache_folder`), named by a hash of the
plug-in's source: it imports the plug-in's kernels and defines the adapter to the engine's law signature and
the two loops. The same source gives the same module, whose compiled loops the next process finds in the cache;
an edited source gives a new one, compiled afresh.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import os
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartgym.plugins import CompiledController, PluginError, PythonController

#: bumped when the generated module changes, so that an old generated file is never reused
GENERATOR_VERSION = 5
#: the two levels of a plug-in: compiled kernels, or a plain Python class
BASES = (CompiledController, PythonController)
#: the engine's plant slots before a controller's states (smartgym.engine.plant.N_PLANT)
N_PLANT = 5


@dataclass(frozen=True)
class LoadedPlugin:
    """A plug-in class, found and checked: its name for messages (``file.py:Class``), the class, its kernels'
    module and the hash of that module's source."""

    name: str
    cls: type
    module: object
    digest: str


def load(file: str | None, module: str | None, class_name: str, bases: tuple = BASES, section: str = "controller"
         ) -> LoadedPlugin:  # fmt: skip
    """The plug-in class ``class_name`` of ``file`` (a path) or ``module`` (an importable name), a subclass of one
    of ``bases`` (those of a controller, or of a user: :mod:`smartgym.users.plugin.loader`), named in the
    scenario's table ``section``."""
    where = Path(file).name if file else module
    name = f"{where}:{class_name}"
    if (file is None) == (module is None):
        raise PluginError(name, f"give exactly one of {section}.file and {section}.module")
    if file is not None:
        path = Path(file)
        source = path.read_bytes()
        digest = hashlib.sha256(source).hexdigest()[:16]
        mod_name = f"smartgym_plugin_{_identifier(path.stem)}_{digest}"
        mod = sys.modules.get(mod_name)
        if mod is None:
            spec = importlib.util.spec_from_file_location(mod_name, path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[mod_name] = mod  # the generated module imports it by this name
            try:
                spec.loader.exec_module(mod)
            except Exception as exc:
                del sys.modules[mod_name]
                raise PluginError(name, f"importing {path} failed: {type(exc).__name__}: {_first_line(exc)}") from None
    else:
        try:
            mod = importlib.import_module(module)
        except Exception as exc:
            raise PluginError(name, f"importing {module} failed: {type(exc).__name__}: {_first_line(exc)}") from None
        src = getattr(mod, "__file__", None)
        digest = hashlib.sha256(Path(src).read_bytes() if src else module.encode()).hexdigest()[:16]
    cls = getattr(mod, class_name, None)
    if cls is None:
        found = sorted(n for n, v in vars(mod).items() if isinstance(v, type) and issubclass(v, bases)
                       and v not in bases)  # fmt: skip
        it_has = f" (it has {', '.join(found)})" if found else ""
        raise PluginError(name, f"no class {class_name!r} in it{it_has}", "class")
    if not (isinstance(cls, type) and issubclass(cls, bases)):
        names = " or ".join(b.__name__ for b in bases)
        raise PluginError(name, f"is not a subclass of smartgym.plugins.{names}", "class")
    return LoadedPlugin(name, cls, mod, digest)


def _identifier(text: str) -> str:
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in text)
    return out if out and not out[0].isdigit() else f"p_{out}"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def kernels(plugin: LoadedPlugin):
    """The plug-in's law and update (None), as module-level functions of its module: a law named as a string is
    looked up there."""
    out = []
    for attr in ("law", "update"):
        k = getattr(plugin.cls, attr, None)
        if isinstance(k, str):
            k = getattr(plugin.module, k, None)
            if k is None:
                named = getattr(plugin.cls, attr)
                raise PluginError(plugin.name, f"{attr} = {named!r} names no function of its module")
        if k is None:
            if attr == "law":
                raise PluginError(plugin.name, "declares no law (law = a @smartgym.plugins.kernel function)")
            out.append(None)
            continue
        if isinstance(k, staticmethod):
            k = k.__func__
        func = getattr(k, "py_func", k)
        if not callable(func):
            raise PluginError(plugin.name, f"its {attr} is not a function")
        if getattr(plugin.module, func.__name__, None) is not k:
            raise PluginError(plugin.name, f"its {attr} {func.__name__!r} must be a module-level function of its file")
        from smartgym._jit import PURE_PYTHON

        if not PURE_PYTHON and not hasattr(k, "py_func"):
            raise PluginError(plugin.name, f"its {attr} {func.__name__!r} is not compiled: decorate it with "
                              "@smartgym.plugins.kernel")  # fmt: skip
        out.append(k)
    return tuple(out)


def parameters(plugin: LoadedPlugin, given: dict) -> np.ndarray:
    """The parameter vector: the class's defaults in their order, overridden by ``given`` (the scenario's
    [controller.params]); an unknown name is refused."""
    declared = dict(plugin.cls.params)
    for key, value in given.items():
        if key not in declared:
            names = ", ".join(declared) or "none"
            raise PluginError(plugin.name, f"has no parameter {key!r} (its parameters: {names})", "params")
        declared[key] = float(value)
    p = np.array([float(v) for v in declared.values()], dtype=float)
    if not np.all(np.isfinite(p)):
        raise PluginError(plugin.name, "a parameter is not finite")
    return p


def initial_states(plugin: LoadedPlugin) -> np.ndarray:
    """z(0): the class's ``initial`` values in the order of its ``states`` (0 where absent); a name that is not a
    state is refused."""
    states = tuple(plugin.cls.states)
    unknown = [k for k in plugin.cls.initial if k not in states]
    if unknown:
        raise PluginError(plugin.name, f"initial names {unknown[0]!r}, which is not one of its states {states}")
    return np.array([float(plugin.cls.initial.get(s, 0.0)) for s in states], dtype=float)


def probe(plugin: LoadedPlugin, law, update, p: np.ndarray, x: float = 0.0, xd: float = 1.0, force: float = 0.0):
    """Run the law (and the update) once, uncompiled, on arrays of exactly the declared sizes: a read or write
    outside them, an exception inside, or a non-finite output is refused with what went wrong. Returns out."""
    n_s, n_o = len(plugin.cls.states), len(plugin.cls.outputs)
    y = np.zeros(N_PLANT + n_s)
    y[N_PLANT:] = initial_states(plugin)
    dy, out = np.zeros_like(y), np.zeros(4 + n_o)
    sizes = f"(it declares {n_s} states, {n_o} outputs and {len(p)} parameters)"
    for name, func, args in (
        ("law", law, (p, 0.0, x, xd, force, y, N_PLANT, dy, out)),
        ("update", update, (p, 0.0, y, N_PLANT, x, xd)),
    ):
        if func is None:
            continue
        py = getattr(func, "py_func", func)
        try:
            py(*args)
        except IndexError as exc:
            raise PluginError(plugin.name, f"its {name} reads or writes outside its arrays {sizes}: "
                              f"{_first_line(exc)}") from None  # fmt: skip
        except TypeError as exc:
            raise PluginError(plugin.name, f"its {name} has the wrong signature or types: {_first_line(exc)} "
                              f"(the protocol: {PROTOCOL[name]})") from None  # fmt: skip
        except Exception as exc:
            raise PluginError(plugin.name, f"its {name} raised {type(exc).__name__}: {_first_line(exc)}") from None
    bad = [i for i in range(len(out)) if not math.isfinite(out[i])]
    if bad:
        labels = ("torque", "desired velocity", "dissipated power", "stored energy") + tuple(plugin.cls.outputs)
        label = labels[bad[0]]
        raise PluginError(plugin.name, f"its law gives a non-finite {label} (out[{bad[0]}] = {out[bad[0]]}) at x = "
                          f"{x:g}, xd = {xd:g}, force = {force:g}")  # fmt: skip
    if not np.all(np.isfinite(dy)):
        raise PluginError(plugin.name, "its law gives a non-finite state derivative")
    return out


PROTOCOL = {
    "law": "law(p, t, x, xd, force, y, o, dy, out)",
    "update": "update(p, t, y, o, x, xd)",
}


def compile_check(plugin: LoadedPlugin, law, update, p: np.ndarray) -> None:
    """Compile the kernels for the engine's types now (numba compiles on the first call), so that a plug-in that
    does not compile is refused at loading with its reason, not midway through a run."""
    if not hasattr(law, "py_func"):
        return
    n_s, n_o = len(plugin.cls.states), len(plugin.cls.outputs)
    y = np.zeros(N_PLANT + n_s)
    dy, out = np.zeros_like(y), np.zeros(4 + n_o)
    for name, func, args in (
        ("law", law, (p, 0.0, 0.0, 1.0, 0.0, y, N_PLANT, dy, out)),
        ("update", update, (p, 0.0, y, N_PLANT, 0.0, 1.0)),
    ):
        if func is None:
            continue
        try:
            func(*args)
        except Exception as exc:
            text = " ".join(str(exc).split())
            raise PluginError(plugin.name, f"its {name} does not compile: {text[:300]}") from None


def generated(plugin: LoadedPlugin, law, update):
    """The module of the plug-in's engine loops (written once per source hash, then imported)."""
    law_name = getattr(law, "py_func", law).__name__
    upd_name = getattr(update, "py_func", update).__name__ if update is not None else None
    key = hashlib.sha256(
        f"{GENERATOR_VERSION}:{plugin.module.__name__}:{plugin.digest}:{law_name}:{upd_name}".encode()
    ).hexdigest()[:16]
    return generated_module(f"smartgym_plugin_loops_{key}", _source(plugin, law_name, upd_name))


def generated_module(mod_name: str, text: str):
    """The generated module ``mod_name`` of source ``text``, written beside the compiled cache once and
    imported: the same name finds the same file, whose compiled loops the next process finds in the cache."""
    from smartgym._jit import cache_folder

    if mod_name in sys.modules:
        return sys.modules[mod_name]
    folder = cache_folder() / "plugins"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{mod_name}.py"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".tmp-{os.getpid()}-{secrets.token_hex(4)}")
        tmp.write_text(text)
        tmp.replace(path)  # atomic: a concurrent process reads the old file or the new, never half of one
    spec = importlib.util.spec_from_file_location(mod_name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = mod
    spec.loader.exec_module(mod)
    return mod


def _source(plugin: LoadedPlugin, law_name: str, upd_name: str | None) -> str:
    update_import = f"from {plugin.module.__name__} import {upd_name} as PLUGIN_UPDATE\n" if upd_name else ""
    update_body = "    PLUGIN_UPDATE(cp, t, y, o, x, xd)\n" if upd_name else "    return\n"
    return f'''"""Generated by smartgym for the plug-in {plugin.name} (source {plugin.digest}); do not edit."""

from smartgym._jit import kernel
from smartgym.engine.closed_loop import _plant_rhs, continuous_steps, sampled_steps
from smartgym.engine.period import crank_period, no_applied
from smartgym.engine.plant import closed_loop_rhs
from smartgym.users.kernels import user_force
from {plugin.module.__name__} import {law_name} as PLUGIN_LAW
{update_import}

@kernel(inline=True)
def law(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    PLUGIN_LAW(cp, t, ang[0], xd, f_meas, y, o, dy, out)


@kernel
def update(cp, q, t, y, o, out, x, xd):
{update_body}

@kernel
def rhs(t, y, dy, mp, up, cp, q, out, full):
    return closed_loop_rhs(law, user_force, t, y, dy, mp, up, cp, q, out, full)


@kernel
def continuous_loop(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    continuous_steps(rhs, update, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)


@kernel
def sampled_loop(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    sampled_steps(
        law, update, no_applied, user_force, _plant_rhs, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io,
        final,
    )


@kernel
def period(phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    return crank_period(law, update, no_applied, phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc)
'''


def design(plugin: LoadedPlugin, given: dict):
    """The engine's controller design for the plug-in with the scenario's parameters (checked, compiled)."""
    from smartgym.families.plugin.design import PluginController

    law, update = kernels(plugin)
    p = parameters(plugin, given)
    probe(plugin, law, update, p)
    compile_check(plugin, law, update, p)
    loops = generated(plugin, law, update)
    return PluginController.of(plugin, p, initial_states(plugin), loops)


def check(spec, params: dict, duration: float) -> dict:
    """:func:`smartgym.plugins.check_family`."""
    plugin = _from_spec(spec)
    if issubclass(plugin.cls, PythonController):
        # the Python level: the probe at loading, and (3) the ledger of a short run (no compiled twin to compare)
        python_design(plugin, params)
        return _ledger_report(plugin, params, duration, {"plugin": plugin.name})
    law, update = kernels(plugin)
    p = parameters(plugin, params)
    probe(plugin, law, update, p)
    compile_check(plugin, law, update, p)
    report: dict = {"plugin": plugin.name}
    # (2) compiled == uncompiled on random measurements and states
    if hasattr(law, "py_func"):
        rng = np.random.default_rng(0)
        n_s, n_o = len(plugin.cls.states), len(plugin.cls.outputs)
        worst = 0.0
        for _ in range(64):
            x, xd, force = rng.uniform(0.0, 2 * math.pi), rng.uniform(-10.0, 10.0), rng.uniform(-50.0, 50.0)
            t = rng.uniform(0.0, 100.0)
            y = np.zeros(N_PLANT + n_s)
            y[N_PLANT:] = rng.normal(size=n_s)
            outs = []
            for func in (law, law.py_func):
                dy, out = np.zeros_like(y), np.zeros(4 + n_o)
                func(p, t, x, xd, force, y.copy(), N_PLANT, dy, out)
                outs.append(np.concatenate([out, dy[N_PLANT:]]))
            if not np.all(np.isfinite(outs[0])) and np.array_equal(np.isfinite(outs[0]), np.isfinite(outs[1])):
                continue
            scale = np.maximum(np.abs(outs[1]), 1.0)
            worst = max(worst, float(np.max(np.abs(outs[0] - outs[1]) / scale)))
        if worst > 1e-9:
            raise PluginError(plugin.name, f"its compiled law differs from its source by {worst:.3g} (relative)")
        report["compiled_vs_source"] = worst
    return _ledger_report(plugin, params, duration, report)


def _ledger_report(plugin: LoadedPlugin, params: dict, duration: float, report: dict) -> dict:
    """(3) of :func:`smartgym.plugins.check_family`: the ledger of a short run closes."""
    result = _short_run(plugin, params, duration)
    ledger = result.summary["ledger"]
    residual = abs(ledger.get("residual_max", ledger.get("residual", 0.0)))
    # continuous (a compiled plug-in): RK4's error. Sampled (a Python one): the law books its dissipation at the
    # sample's power while the plant's varies over the period, an error first order in dt: 1% of the motor's work
    # (at 1 kHz) tells that apart from a dissipated power that is not the power the law takes
    tol = 1e-6 + (1e-2 * abs(ledger["motor_work"]) if issubclass(plugin.cls, PythonController) else 0.0)
    if not math.isfinite(residual) or residual > tol:
        raise PluginError(plugin.name, f"the energy ledger of a {duration:g} s run does not close (residual "
                          f"{residual:.3g} J, more than {tol:.3g} J)")  # fmt: skip
    report["ledger_residual"] = residual
    report["ledger_tolerance"] = tol
    report["passivity_margin"] = result.summary["passivity"]["margin"]
    return report


def _from_spec(spec) -> LoadedPlugin:
    if isinstance(spec, type):
        mod = sys.modules[spec.__module__]
        src = getattr(mod, "__file__", None)
        digest = hashlib.sha256(Path(src).read_bytes() if src else b"").hexdigest()[:16]
        name = f"{Path(src).name if src else spec.__module__}:{spec.__name__}"
        if not issubclass(spec, BASES):
            raise PluginError(
                name, "is not a subclass of smartgym.plugins.CompiledController or PythonController", "class"
            )
        return LoadedPlugin(name, spec, mod, digest)
    where, _, cls = str(spec).rpartition(":")
    if where.endswith(".py"):
        return load(where, None, cls)
    return load(None, where, cls)


def _short_run(plugin: LoadedPlugin, params: dict, duration: float):
    from smartgym.scenarios import parse_scenario
    from smartgym.simulate import simulate

    src = getattr(plugin.module, "__file__", None)
    controller = {"kind": "plugin", "class": plugin.cls.__name__, "params": dict(params)}
    if src and plugin.module.__name__.startswith("smartgym_plugin_"):
        controller["file"] = src
    else:
        controller["module"] = plugin.module.__name__
    data = {
        "name": "check-family",
        "simulation": {"duration": float(duration), "control_rate": 1000.0}
        | ({"mode": "sampled"} if issubclass(plugin.cls, PythonController) else {}),
        "machine": {"kind": "rotary", "inertia": {"cos": [0.5, 0.08], "sin": [0.03]}, "xdot0": 1.0},
        "user": {"kind": "hill", "a": {"cos": [20.0, 4.0]}, "b": 4.0},
        "controller": controller,
    }
    return simulate(parse_scenario(data))


# -- the Python level ------------------------------------------------------------------------------------------
PYTHON_PROTOCOL = {
    "law": "law(self, t, x, xd, force, z) -> (torque, v_desired, dissipated_power, stored_energy, dz, outputs)",
    "update": "update(self, t, z, x, xd) -> z",
}


def python_instance(plugin: LoadedPlugin, p: np.ndarray, reserved: set[str]) -> tuple[object, dict[str, float]]:
    """The Python plug-in's instance (its class called with no argument) holding its parameters, each as an
    attribute and all of them as ``params``; a parameter whose name is not an identifier, or is one of the
    protocol's ``reserved`` names, is refused. Returns the instance and the parameters by name."""
    cls = plugin.cls
    clash = [k for k in cls.params if k in reserved or not str(k).isidentifier()]
    if clash:
        raise PluginError(plugin.name, f"parameter name {clash[0]!r} is not an identifier free for it (not one of "
                          f"{', '.join(sorted(reserved))})")  # fmt: skip
    try:
        inst = cls()
    except Exception as exc:
        raise PluginError(plugin.name, f"building it (ClassName()) raised {type(exc).__name__}: "
                          f"{_first_line(exc)}") from None  # fmt: skip
    values = dict(zip(cls.params, (float(v) for v in p), strict=True))
    inst.params = values
    for k, v in values.items():
        setattr(inst, k, v)
    return inst, values


def python_design(plugin: LoadedPlugin, given: dict):
    """The engine's design for a Python plug-in (:class:`smartgym.plugins.PythonController`): its parameters, an
    instance holding them, and one probe of its law (and update) at loading, so that a plug-in that breaks the
    protocol is refused before any run, with what is wrong."""
    import inspect

    from smartgym.families.plugin.design import PythonPluginController

    cls = plugin.cls
    p = parameters(plugin, given)
    z0 = initial_states(plugin)
    inst, values = python_instance(plugin, p, {"law", "update", "params", "states", "initial", "outputs", "doc"})
    n_s, n_o = len(cls.states), len(cls.outputs)
    z = tuple(float(v) for v in z0)
    x, xd, force = 0.0, 1.0, 0.0
    for name, args, check in (
        ("law", (0.0, x, xd, force, z), _check_law_result),
        ("update", (0.0, z, x, xd), _check_update_result),
    ):
        func = getattr(inst, name, None)
        if func is None:
            continue
        if not callable(func):
            raise PluginError(plugin.name, f"its {name} is not a method")
        try:
            inspect.signature(func).bind(*args)
        except TypeError as exc:
            raise PluginError(plugin.name, f"its {name} has the wrong signature ({exc}; the protocol: "
                              f"{PYTHON_PROTOCOL[name]})") from None  # fmt: skip
        except ValueError:
            pass  # no signature to inspect (a builtin): the call below tells
        try:
            result = func(*args)
        except Exception as exc:
            raise PluginError(plugin.name, f"its {name} raised {type(exc).__name__} at the probe (t = 0, x = {x:g},"
                              f" xd = {xd:g}, force = {force:g}): {_first_line(exc)}") from None  # fmt: skip
        problem = check(result, n_s, n_o, tuple(cls.outputs))
        if problem:
            raise PluginError(plugin.name, f"its {name} {problem} at the probe (t = 0, x = {x:g}, xd = {xd:g}, "
                              f"force = {force:g}; the protocol: {PYTHON_PROTOCOL[name]})")  # fmt: skip
    return PythonPluginController(plugin.name, tuple(float(v) for v in p), z, cls, inst)


def _numbers(seq, n: int, what: str) -> str:
    try:
        values = [float(v) for v in seq]
    except TypeError:
        return f"returns {what} that is not a sequence of {n} numbers"
    except ValueError as exc:
        return f"returns {what} that holds a non-number ({_first_line(exc)})"
    if len(values) != n:
        return f"returns {len(values)} {what} (it declares {n})"
    bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
    return f"returns a non-finite {what}[{bad[0]}] = {values[bad[0]]}" if bad else ""


def _check_law_result(result, n_s: int, n_o: int, names: tuple) -> str:
    if not isinstance(result, (tuple, list)) or len(result) != 6:
        got = f"{len(result)} values" if isinstance(result, (tuple, list)) else type(result).__name__
        return f"returns {got}, not the 6 of the protocol"
    labels = ("torque", "desired velocity", "dissipated power", "stored energy")
    problem = _numbers(result[:4], 4, "head")
    if problem:
        try:
            j = next(i for i, v in enumerate(result[:4]) if not math.isfinite(float(v)))
            return f"returns a non-finite {labels[j]} ({result[j]})"
        except (TypeError, ValueError, StopIteration):
            return f"returns a {', '.join(labels)} that are not all numbers"
    problem = _numbers(result[4], n_s, "state derivatives dz")
    if problem:
        return problem
    problem = _numbers(result[5], n_o, "outputs")
    if problem:
        return problem + (f" ({', '.join(names)})" if names else "")
    return ""


def _check_update_result(result, n_s: int, n_o: int, names: tuple) -> str:
    return _numbers(result, n_s, "states z")
