"""An example plug-in controller: a speed limiter, the simplest resistive exercise law.

Above the limit speed v_max it resists in proportion to the excess, ``T = -k_d max(xd - v_max, 0)``, and below it
the user turns freely: ``T xd <= 0`` whenever ``xd >= 0`` (a viscous brake that engages at v_max, the
``linear-resistance'' mode of a braked ergometer). At a constant inertia and a user ``F = a - b v`` stronger than
needed, the speed settles where the user's torque equals the brake's, ``a - b v = k_d (v - v_max)``:
``v = (a + k_d v_max)/(b + k_d)``.

Run it with ``smartgym run examples/speed_limit.toml``; check it with
``python -c "import smartgym.plugins as p; print(p.check_family('examples/speed_limit.py:SpeedLimit'))"``.
"""

from smartgym.plugins import CompiledController, kernel


@kernel(inline=True)
def speed_limit_law(p, t, x, xd, force, y, o, dy, out):
    """The law (see the module's docstring); p = [kd, v_max]. No state."""
    excess = xd - p[1]
    torque = -p[0] * excess if excess > 0.0 else 0.0
    out[0], out[1], out[2], out[3] = torque, p[1], -torque * xd, 0.0  # torque, V_d, P_diss, E_stored
    out[4] = max(excess, 0.0)


class SpeedLimit(CompiledController):
    """A speed limiter: free below v_max (rad/s), a viscous brake of k_d (N m s/rad) above it."""

    params = {"kd": 8.0, "v_max": 3.0}
    outputs = ("excess_speed",)
    law = speed_limit_law
    doc = "Speed limiter T = -k_d max(xd - v_max, 0): free below v_max, a viscous brake above it."
