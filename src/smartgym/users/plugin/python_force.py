"""The force of a Python plug-in user (:class:`smartgym.plugins.PythonUser`) as a compiled kernel: one call into
Python through numba's object mode.

The engine's loops take a user as compiled functions (:mod:`smartgym.users.plugin.loader`); a PythonUser's generated
user module is a CompiledUser's with :func:`python_force` as its force. Its parameter vector is one number, the
instance's slot in a process-wide table (:func:`register`; the instance holds its parameters, built once per
scenario), so every Python user shares one generated module and one compiled loop per family, cached like any other
(numba caches a function with an object-mode block: the block calls :func:`_call`, a module-level function found
again by name). An exception inside the user's force is raised out of the loop as one
:class:`~smartgym.scenarios.ScenarioError` naming the plug-in and the time; a non-finite force is returned as it is,
for the engine's divergence check.
"""

from __future__ import annotations

import warnings

import numba
from numba.core.errors import NumbaWarning

from smartgym._jit import kernel

# the object-mode block takes the GIL for its call; the loops' nogil is about other threads, which none of ours are
warnings.filterwarnings("ignore", message="Code running in object mode won't allow parallel", category=NumbaWarning)

#: slot -> (the instance's bound force, the plug-in's name ``file.py:Class``)
_USERS: dict[int, tuple] = {}


def register(instance, name: str) -> int:
    """The slot of a built instance (its parameter vector is ``[slot]``)."""
    slot = len(_USERS)
    _USERS[slot] = (instance.force, name)
    return slot


def _call(slot: float, t: float, x: float, xd: float) -> float:
    force, name = _USERS[int(slot)]
    try:
        return float(force(t, x, xd))
    except Exception as exc:
        from smartgym.families.plugin.loader import _first_line
        from smartgym.scenarios import ScenarioError

        raise ScenarioError(
            "user.class",
            f"plug-in {name}: its force raised {type(exc).__name__} at t = {t:.6g} s (x = {x:.6g}, xd = {xd:.6g}): "
            f"{_first_line(exc)}",
            "fix the plug-in (its force must return a finite number for every t, x, xd the run reaches)",
        ) from None


@kernel
def python_force(p, t, x, xd):
    """The user's torque (N m) at (t, x, xd): ``force(self, t, x, xd)`` of the instance in slot ``p[0]``."""
    with numba.objmode(r="float64"):
        r = _call(p[0], t, x, xd)
    return r


__all__ = ["python_force", "register"]
