"""The one place where the compiled engine picks a controller's control law by its kind code.

A new controller adds its kernel and a branch here: ``control_law(cp, q, t, ang, xd, f_meas, y, dy, o,
out, full)`` (``ang = angle(x)``, see :mod:`smartgym.circle.packed`) reads the controller's continuous state
from ``y[o:]``, writes its derivative into ``dy[o:]`` and its outputs into ``out`` (``out[0]`` torque,
``out[1]`` desired velocity, ``out[2]`` the power it dissipates, ``out[3]`` the energy it stores, then,
when ``full``, its own columns). ``f_meas`` is the measured user force, for controllers that use a force
sensor. ``q`` is the controller's discrete state (a supervisor's mode, frozen snapshots): the law only
reads it; it changes at the controller's events, between chunks of the loop (see
:mod:`smartgym.engine.simulator`). The state is addressed by offset, not by slice, because a slice costs
an array header on every call of the hot loop. :func:`control_update` is the per-period discrete update.
Kind codes are unique. The law is inlined into the loops (``inline=True``): a call with this many array
arguments costs as much as the law itself.
"""

from __future__ import annotations

from smartgym._jit import kernel
from smartgym.controllers.self_optimizing_kernels import self_optimizing_control, self_optimizing_update
from smartgym.controllers.velocity_field_kernels import velocity_field_control

#: kind codes, shared with the controller modules that pack them
PVFC = 0
DYNAMIC_DAMPING = 1
SELF_OPTIMIZING = 2


@kernel(inline=True)
def control_law(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """Run the control law of the controller kind packed in cp[0] (see the module docstring)."""
    kind = int(cp[0])
    if kind == PVFC or kind == DYNAMIC_DAMPING:
        velocity_field_control(cp, t, ang, xd, y, dy, o, out, full)
    elif kind == SELF_OPTIMIZING:
        self_optimizing_control(cp, q, t, ang, xd, y, dy, o, out, full)
    else:
        out[0] = 0.0


@kernel
def control_update(cp, q, t, y, o, out):
    """Once per control period, after the step: the controller's discrete update of its own state
    (e.g. restoring the bounds of a projection that the integrator overshot); ``out`` lends its scratch.
    Part I has none."""
    kind = int(cp[0])
    if kind == SELF_OPTIMIZING:
        self_optimizing_update(cp, y, o, out)
