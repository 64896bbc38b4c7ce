"""Compiled evaluation of periodic functions stored in a flat float64 array.

A periodic function lives at an offset ``o`` of a parameter array ``p``:

- Fourier series (kind 0): ``p[o] = 0, p[o+1] = N``, then ``c0 .. cN`` and ``s1 .. sN``; the value is
  ``c0 + sum_k c_k cos(k x) + s_k sin(k x)``. A constant is the series with N = 0.
- Periodic cubic spline (kind 1): ``p[o] = 1, p[o+1] = n`` intervals, then the ``n + 1`` knots
  ``x_0 < ... < x_n = x_0 + 2 pi`` and ``4 n`` coefficients; on interval i, with ``s = x - x_i``,
  the value is ``c_i0 + c_i1 s + c_i2 s^2 + c_i3 s^3``.

Functions are evaluated at an *angle* ``ang = (x, cos x, sin x)`` (:func:`angle`): one right-hand side
evaluates several functions at the same x (inertia, Hill parameters, velocity field), and the cosine and
sine, the dearest part of a Fourier evaluation, are computed once for all of them.

:func:`packed_size` tells how many slots a function takes, so that models can pack several in a row.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel

FOURIER = 0
SPLINE = 1
TWO_PI = 2.0 * math.pi


@kernel(inline=True)
def angle(x):
    """The point x on the circle as ``(x, cos x, sin x)``, the form every periodic kernel takes."""
    return (x, math.cos(x), math.sin(x))


@kernel(inline=True)
def packed_size(p, o):
    """Number of array slots used by the periodic function stored at offset ``o``."""
    n = int(p[o + 1])
    if int(p[o]) == FOURIER:
        return 2 + 2 * n + 1
    return 2 + (n + 1) + 4 * n


@kernel(inline=True)
def periodic_eval(p, o, ang):
    """Value and derivative d/dx of the periodic function stored at offset ``o``, at ``ang = angle(x)``."""
    kind = int(p[o])
    n = int(p[o + 1])
    if kind == FOURIER:
        v = p[o + 2]
        dv = 0.0
        if n > 0:
            # cos(kx), sin(kx) by the angle-addition recurrence from cos x, sin x: no further trig calls.
            c1 = ang[1]
            s1 = ang[2]
            a = p[o + 3]
            b = p[o + 3 + n]
            v += a * c1 + b * s1
            dv += b * c1 - a * s1
            ck = c1
            sk = s1
            for k in range(2, n + 1):
                ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
                a = p[o + 2 + k]
                b = p[o + 2 + n + k]
                v += a * ck + b * sk
                dv += k * (b * ck - a * sk)
        return v, dv
    # Periodic spline: wrap into [x_0, x_0 + 2 pi), then locate the interval by bisection.
    k0 = o + 2
    x0 = p[k0]
    xw = x0 + ((ang[0] - x0) % TWO_PI)
    lo = 0
    hi = n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if p[k0 + mid] <= xw:
            lo = mid
        else:
            hi = mid
    s = xw - p[k0 + lo]
    c = k0 + n + 1 + 4 * lo
    v = p[c] + s * (p[c + 1] + s * (p[c + 2] + s * p[c + 3]))
    dv = p[c + 1] + s * (2.0 * p[c + 2] + s * 3.0 * p[c + 3])
    return v, dv


@kernel
def periodic_eval_many(p, o, xs, v, dv):
    """:func:`periodic_eval` at every angle of ``xs``, into ``v`` and ``dv`` (one compiled call)."""
    for i in range(xs.shape[0]):
        v[i], dv[i] = periodic_eval(p, o, angle(xs[i]))
