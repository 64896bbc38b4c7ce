"""An example plug-in user model: a person whose strength follows a torque-angle curve, with Hill's hyperbolic
force-velocity law.

The torque at rest (isometric) depends on the crank angle as a measured torque-angle curve does, a mean and one
harmonic, ``T_0(x) = t0 + t1 cos(x - x_peak)`` (N m; keep t0 > |t1|); the torque at speed follows Hill's (1938)
force-velocity hyperbola ``(F + a)(v + b) = (F_0 + a) b`` with ``a = k F_0`` and ``b = k v_max``, i.e.

    F(x, v) = T_0(x) (1 - v / v_max) / (1 + v / (k v_max))          for v >= 0 (shortening),

``v_max`` the speed at which the person can no longer push (rad/s), k the curvature (0.25, the muscle value of
Hill 1938 and OpenSim's Thelen 2003 default ``Af``). Lengthening (v < 0, the crank driven backwards against the
person) continues the hyperbola's tangent at v = 0, ``T_0 (1 - v (1 + k)/(k v_max))``, capped at ``f_len T_0``
(1.4, Thelen 2003's maximum lengthening force): continuous and finite everywhere, where the hyperbola itself
would blow up at v = -k v_max.

Its fastest rate is its slope at rest, ``-dF/dv(0) = T_0 (1 + k)/(k v_max)`` (the hyperbola's slope falls in
magnitude with v, the lengthening branch has this slope or none), declared in ``rates`` for the step check.

Against an isotonic load T_L < T_0 on a crank whose torque-angle curve is flat (t1 = 0), the speed settles where
the person's torque equals the load's, Hill's equation solved for v: ``v* = k v_max (T_0 - T_L)/(k T_0 + T_L)``
(tests/test_user_plugins.py checks it).

Run it with ``smartgym run examples/hill_user.toml``; check it with
``python -c "import smartgym.plugins as p; print(p.check_user('examples/hill_user.py:HillUser'))"``.
"""

import math

from smartgym.plugins import CompiledUser, kernel

T0, T1, X_PEAK, V_MAX, K, F_LEN = range(6)


@kernel(inline=True)
def hill_user_force(p, t, x, xd):
    """F(x, xd) of the module's docstring (N m); p = [t0, t1, x_peak, v_max, k, f_len]. No time dependence."""
    iso = p[T0] + p[T1] * math.cos(x - p[X_PEAK])
    k = p[K]
    v_max = p[V_MAX]
    if xd >= 0.0:
        return iso * (1.0 - xd / v_max) / (1.0 + xd / (k * v_max))
    return iso * min(1.0 - xd * (1.0 + k) / (k * v_max), p[F_LEN])


class HillUser(CompiledUser):
    """A torque-angle curve T_0(x) (N m) times Hill's force-velocity hyperbola (v_max rad/s, curvature k)."""

    params = {"t0": 20.0, "t1": 4.0, "x_peak": 0.5, "v_max": 8.0, "k": 0.25, "f_len": 1.4}
    force = hill_user_force
    doc = "Torque-angle curve times Hill's (1938) hyperbola (F + a)(v + b) = (F_0 + a) b, a = k F_0, b = k v_max."

    @classmethod
    def rates(cls, params):
        peak = params["t0"] + abs(params["t1"])
        return {"damping": peak * (1.0 + params["k"]) / (params["k"] * params["v_max"])}
