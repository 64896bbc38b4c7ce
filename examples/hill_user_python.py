"""The example plug-in user of examples/hill_user.py written as a plain Python class (no numba):
:class:`smartgym.plugins.PythonUser`.

The same person: a torque-angle curve ``T_0(x) = t0 + t1 cos(x - x_peak)`` (N m) times Hill's (1938) force-velocity
hyperbola ``(F + a)(v + b) = (F_0 + a) b``, ``a = k F_0``, ``b = k v_max``, continued for v < 0 by its tangent at
v = 0 capped at ``f_len T_0`` (examples/hill_user.py's docstring gives the model and its sources). Against an
isotonic load T_L < T_0 with t1 = 0 it settles at ``v* = k v_max (T_0 - T_L)/(k T_0 + T_L)``.

A Python user runs everywhere a compiled one does (every crank family, both modes, the runtime's virtual machine):
the engine's compiled loops call its ``force`` through numba's object mode at every RK4 stage, which costs about a
microsecond a call (docs/plugins.md, "The Python level", measures it). Run it with
``smartgym run examples/hill_user_python.toml``.
"""

import math

from smartgym.plugins import PythonUser


class HillUserPython(PythonUser):
    """A torque-angle curve T_0(x) (N m) times Hill's force-velocity hyperbola (v_max rad/s, curvature k)."""

    params = {"t0": 20.0, "t1": 4.0, "x_peak": 0.5, "v_max": 8.0, "k": 0.25, "f_len": 1.4}
    doc = "Torque-angle curve times Hill's (1938) hyperbola (F + a)(v + b) = (F_0 + a) b, a = k F_0, b = k v_max."

    def force(self, t, x, xd):
        """The person's torque on the crank (N m) at time t (s), angle x (rad), velocity xd (rad/s)."""
        iso = self.t0 + self.t1 * math.cos(x - self.x_peak)
        if xd >= 0.0:
            return iso * (1.0 - xd / self.v_max) / (1.0 + xd / (self.k * self.v_max))
        return iso * min(1.0 - xd * (1.0 + self.k) / (self.k * self.v_max), self.f_len)

    @classmethod
    def rates(cls, params):
        """Its slope at rest, T_0 (1 + k)/(k v_max) (N m s/rad), the steepest it has, for the step check."""
        peak = params["t0"] + abs(params["t1"])
        return {"damping": peak * (1.0 + params["k"]) / (params["k"] * params["v_max"])}
