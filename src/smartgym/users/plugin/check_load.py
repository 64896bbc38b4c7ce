"""The load :func:`smartgym.plugins.check_user` runs a plug-in user against: a viscous brake ``T = -c xd``
(c = 2 N m s/rad), a compiled plug-in controller of this family, so that the check names no other family. Passive
(``T xd = -c xd^2 <= 0``), and it dissipates exactly the power it takes, which the ledger books."""

from smartgym.plugins import CompiledController, kernel


@kernel(inline=True)
def brake_law(p, t, x, xd, force, y, o, dy, out):
    """T = -c xd; p = [c]. No state."""
    torque = -p[0] * xd
    out[0], out[1], out[2], out[3] = torque, 0.0, -torque * xd, 0.0


class Brake(CompiledController):
    """A viscous brake of c (N m s/rad)."""

    params = {"c": 2.0}
    law = brake_law
    doc = "Viscous brake T = -c xd."
