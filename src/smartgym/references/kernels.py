"""Compiled desired velocity fields V_d(x, t), read from a packed array ``rp``.

Layout: ``rp[0]`` kind; constant: ``rp[1]`` value; field: ``rp[1:]`` a packed periodic function;
ratio: ``rp[1]`` a gain k and two packed functions a, b with ``V = k a(x) / b(x)`` (the closed-form
optimal field of Part I eq. 6 for an affine Hill surface, kept exact with its derivative); modulated:
``rp[1:3] = (eps, omega)`` and a packed v with ``V = v(x) (1 + eps sin(omega t))``, a field that varies
in time, so that the S_a term of Part I eq. 18 is exercised.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import angle, packed_size, periodic_eval

CONSTANT = 0
FIELD = 1
RATIO = 2
MODULATED = 3


@kernel
def reference_eval(rp, o, t, ang):
    """V_d, dV_d/dx and dV_d/dt (rad/s, 1/s, rad/s^2) of the field stored at offset ``o``, at
    ``ang = angle(x)``."""
    kind = int(rp[o])
    if kind == CONSTANT:
        return rp[o + 1], 0.0, 0.0
    if kind == FIELD:
        v, dv = periodic_eval(rp, o + 1, ang)
        return v, dv, 0.0
    if kind == MODULATED:
        eps = rp[o + 1]
        omega = rp[o + 2]
        v, dv = periodic_eval(rp, o + 3, ang)
        s = 1.0 + eps * math.sin(omega * t)
        return v * s, dv * s, v * eps * omega * math.cos(omega * t)
    gain = rp[o + 1]
    a, da = periodic_eval(rp, o + 2, ang)
    b, db = periodic_eval(rp, o + 2 + packed_size(rp, o + 2), ang)
    ib = 1.0 / b
    return gain * a * ib, gain * (da * b - a * db) * ib * ib, 0.0


@kernel
def reference_eval_many(rp, o, t, xs, out):
    """:func:`reference_eval` at every angle of ``xs``: ``out[:, i] = (V_d, dV_d/dx, dV_d/dt)``."""
    for i in range(xs.shape[0]):
        out[0, i], out[1, i], out[2, i] = reference_eval(rp, o, t, angle(xs[i]))
