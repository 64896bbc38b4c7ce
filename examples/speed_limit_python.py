"""The example plug-in controller of examples/speed_limit.py written as a plain Python class (no numba).

The same speed limiter, ``T = -k_d max(xd - v_max, 0)``: free below v_max (rad/s), a viscous brake of k_d
(N m s/rad) above it, settling where the user's torque meets the brake's, ``v = (a + k_d v_max)/(b + k_d)``
(examples/speed_limit.py's docstring). A Python plug-in runs in the sampled mode only: run it with
``smartgym run examples/speed_limit_python.toml``.
"""

from smartgym.plugins import PythonController


class SpeedLimitPython(PythonController):
    """A speed limiter: free below v_max (rad/s), a viscous brake of k_d (N m s/rad) above it."""

    params = {"kd": 8.0, "v_max": 3.0}
    outputs = ("excess_speed",)
    doc = "Speed limiter T = -k_d max(xd - v_max, 0), in plain Python: free below v_max, a viscous brake above it."

    def law(self, t, x, xd, force, z):
        """Returns (torque N m, desired velocity rad/s, dissipated power W, stored energy J, dz, outputs)."""
        excess = xd - self.v_max
        torque = -self.kd * excess if excess > 0.0 else 0.0
        # the power the brake takes from the machine; it stores nothing and has no state
        return torque, self.v_max, -torque * xd, 0.0, (), (excess if excess > 0.0 else 0.0,)
