"""The built-in isotonic law (smartgym.families.isotonic.kernels) written again as a compiled plug-in, from the
kernel's docstring: the same work, so that bench_plugin.py measures what the plug-in path costs."""

from smartgym.plugins import CompiledController, kernel


@kernel(inline=True)
def isotonic_law(p, t, x, xd, force, y, o, dy, out):
    """T = -T_0 sat(xd / v_eps); p = [T_0, v_eps]."""
    s = xd / p[1]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    torque = -p[0] * s
    out[0] = torque
    out[1] = xd
    out[2] = -torque * xd
    out[3] = 0.0


class PluginIsotonic(CompiledController):
    """The isotonic load as a plug-in."""

    params = {"torque": 12.0, "v_eps": 0.2}
    law = isotonic_law
