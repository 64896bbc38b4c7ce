"""Sums of sinusoids ``sum_i w_i sin(2 pi f_i t + phi_i)`` packed in ``up`` (frequencies at ``up[o:]``, phases at
``up[o + n:]``, weights at ``up[o + 2 n:]``): a fluctuating effort's and a random user's, in one order of addition."""

from __future__ import annotations

import math

from smartgym._jit import kernel


@kernel(inline=True)
def sine_sum(up, o, n, t):
    """``sum_i w_i sin(2 pi f_i t + phi_i)`` of the n sinusoids at offset o, at time t."""
    f = 0.0
    for i in range(n):
        f += up[o + 2 * n + i] * math.sin(2.0 * math.pi * up[o + i] * t + up[o + n + i])
    return f


@kernel(inline=True)
def sine_sum_given(up, o, n, sines):
    """:func:`sine_sum` from the values ``sines[i] = sin(2 pi f_i t + phi_i)``: the same sum, in the same order."""
    f = 0.0
    for i in range(n):
        f += up[o + 2 * n + i] * sines[i]
    return f


#: samples between two exact evaluations of a rotated sinusoid (:func:`sine_sums`)
RESYNC = 1000


@kernel
def sine_sums(up, o, n, t, out):
    """:func:`sine_sum` at every time of ``t`` into ``out``: a record's samples, judged after the run. Along a stretch
    of t with one spacing d, each sinusoid is turned by its phase step instead of a libm sine per sample (300,000
    samples of 16 sinusoids cost 50 ms with the sines), evaluated exactly again every RESYNC samples and wherever
    the spacing changes, so the rotations' round-off stays near 1e-13 of the weights, as in the loop that ran the
    user (:func:`smartgym.engine.closed_loop.split_steps`). Four samples are turned at once, each by 4 d: four
    independent chains of multiplications instead of one. The sinusoids are added in :func:`sine_sum`'s order."""
    m = t.shape[0]
    for k in range(m):
        out[k] = 0.0
    k = 0
    while k < m:
        # the stretch [k, end) whose times are t[k] + j d up to 1e-12 (1 + |t|) (a record's k dt: round-off), so that
        # the rotations' phases drift by no more than that times 2 pi f, whatever the spacing does within it
        d = t[k + 1] - t[k] if k + 1 < m else 0.0
        end = k + 1
        while end < m and end < k + RESYNC and abs(t[end] - (t[k] + (end - k) * d)) <= 1e-12 * (1.0 + abs(t[end])):
            end += 1
        for i in range(n):
            om = 2.0 * math.pi * up[o + i]
            ph = up[o + n + i]
            w = up[o + 2 * n + i]
            j = k
            if end - k >= 8:
                cr = math.cos(4.0 * om * d)
                sr = math.sin(4.0 * om * d)
                c0 = math.cos(om * t[j] + ph)
                s0 = math.sin(om * t[j] + ph)
                c1 = math.cos(om * t[j + 1] + ph)
                s1 = math.sin(om * t[j + 1] + ph)
                c2 = math.cos(om * t[j + 2] + ph)
                s2 = math.sin(om * t[j + 2] + ph)
                c3 = math.cos(om * t[j + 3] + ph)
                s3 = math.sin(om * t[j + 3] + ph)
                while j + 3 < end:
                    out[j] += w * s0
                    out[j + 1] += w * s1
                    out[j + 2] += w * s2
                    out[j + 3] += w * s3
                    c0, s0 = c0 * cr - s0 * sr, s0 * cr + c0 * sr
                    c1, s1 = c1 * cr - s1 * sr, s1 * cr + c1 * sr
                    c2, s2 = c2 * cr - s2 * sr, s2 * cr + c2 * sr
                    c3, s3 = c3 * cr - s3 * sr, s3 * cr + c3 * sr
                    j += 4
            while j < end:
                out[j] += w * math.sin(om * t[j] + ph)
                j += 1
        k = end
