"""Compiled periodic bases Psi(x) for the linear parameterization a(x) = Psi(x) theta_a, b(x) = Psi(x) theta_b.

Li & Horowitz, Part II, Sec. II-B (eqs. 5-10) parameterize the Hill functions through a symmetric kernel
with a finite eigen-expansion; Sec. III (eq. 21) keeps the estimates in a convex set by a projection. The
Python side is :mod:`smartgym.circle.basis`; this module holds the kernels the hot loop calls.

Packed layout ``bp`` at offset ``o`` (float64):

- Fourier (kind 0): ``bp[o] = 0, bp[o+1] = N, bp[o+2] = G`` (projection grid points), ``bp[o+3] = h^2/8``
  with ``h = 2 pi / G`` (the margin factor, see :func:`fourier_margin`), then the table ``Psi(x_j)`` of the
  basis on the grid ``x_j = 2 pi j / G``, row j at ``o + 4 + j N``, then the same table column by column (psi_i on
  the grid, column i at ``o + 4 + G N + i G``). Size ``4 + 2 G N``. The basis is
  ``[1/sqrt(2 pi), cos x/sqrt(pi), sin x/sqrt(pi), cos 2x/sqrt(pi), ...]`` truncated at N functions; on the
  grid it is a table look-up, trig-free, and a grid value of ``Psi theta`` is one contiguous dot product
  (the projection evaluates all 2 G facets at every step where a bound is near).
- Periodic uniform cubic B-splines (kind 1): ``bp[o] = 1, bp[o+1] = N, bp[o+2] = N / (2 pi)`` (the
  reciprocal knot spacing). Size 3. ``psi_i(x) = beta3((x - 2 pi i / N) / Delta)`` wrapped on the circle,
  ``Delta = 2 pi / N``, with beta3 the centred cubic B-spline (support [-2, 2]). On the knot cell
  ``[t_j, t_{j+1})`` with ``t = (x - t_j)/Delta`` the four non-zero functions are, for i = j-1, j, j+1, j+2
  (mod N): ``(1-t)^3/6, (3t^3 - 6t^2 + 4)/6, (-3t^3 + 3t^2 + 3t + 1)/6, t^3/6``.

Every kernel takes the point as ``ang = angle(x) = (x, cos x, sin x)`` (:mod:`smartgym.circle.packed`), reads
``theta[to:to+N]`` and writes only into the arrays it is given: none allocates (``_nrt=False``).

The projection set (what :func:`project_update` and :func:`restore_bounds` maintain) is convex and contained
in ``{theta : lo <= Psi(x) theta <= hi for all x}``:

- B-splines: the box ``lo <= theta_i <= hi``. Since psi_i >= 0 and sum_i psi_i = 1, ``Psi(x) theta`` is a
  convex combination of the coefficients, so the box implies the bound everywhere. The projection onto
  the box's tangent cone is exact (componentwise).
- Fourier: ``min_j f(x_j) - m(theta) >= lo`` and ``max_j f(x_j) + m(theta) <= hi`` on the grid
  ``x_j = 2 pi j / G`` with the margin ``m(theta)`` of :func:`fourier_margin`. Derivation: let x* be a global
  minimizer of f = Psi theta and x_j the grid point nearest to it, ``|x_j - x*| <= h/2``. Since f'(x*) = 0,
  Taylor gives ``f(x_j) = f(x*) + f''(xi) (x_j - x*)^2 / 2 <= f(x*) + (h^2/8) ||f''||_inf``, so
  ``min_x f >= min_j f(x_j) - (h^2/8) ||f''||_inf``, and symmetrically for the maximum. Bernstein's
  inequality for a trigonometric polynomial of degree K (``||g'||_inf <= K ||g||_inf``) applied twice to
  ``g = f - mean`` (f'' does not see the constant) gives ``||f''||_inf <= K^2 ||f - mean||_inf <= K^2 sum_{i>=1}
  |theta_i| / sqrt(pi)`` (basis scale 1/sqrt(pi)). We use the sharper, equally rigorous form obtained by
  applying it harmonic by harmonic (where Bernstein is an equality) and the triangle inequality:
  ``||f''||_inf <= sum_{i>=1} k_i^2 |theta_i| / sqrt(pi)``, k_i = ceil(i/2) the harmonic of function i. Hence
  ``m(theta) = (h^2/8) sum_{i>=1} k_i^2 |theta_i| / sqrt(pi)``. m is a weighted l1 norm (convex) that ignores
  theta_0, so each grid constraint is concave/convex in theta and the set is convex. The bound is tight to
  leading order: ``f = cos(K (x - h/2))`` has grid minimum ``-cos(K h / 2) = -1 + K^2 h^2 / 8 + O(h^4)``.
  Cost: ``m <= (h^2/8) K^2 r`` with ``r = sum_{i>=1} |theta_i| / sqrt(pi) >= ||f - mean||_inf``; with the
  smallest allowed grid G = 4N and K = N/2, ``(h^2/8) K^2 = pi^2/128``, so at most 7.7 % of r, and 1.9 % with
  the default G = 8N. The set is an inner approximation: the truth must satisfy the bounds with that slack.

Geometrically the Fourier set is an intersection of 2G convex pieces ("facets", one per grid point and
side); :func:`project_update` projects onto the tangent cone of all facets on the boundary (within a
round-off layer) at once, and :func:`restore_bounds` puts a theta that a discrete step moved outside back
*on* the boundary by the Euclidean projection onto the set, so that the next projection sees the facet as
active and the discrete method keeps the fixed points of the continuous law.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.packed import angle

FOURIER_BASIS = 0
BSPLINE_BASIS = 1
TWO_PI = 2.0 * math.pi
SQRT_2PI = math.sqrt(TWO_PI)
INV_SQRT_2PI = 1.0 / math.sqrt(TWO_PI)
INV_SQRT_PI = 1.0 / math.sqrt(math.pi)
FOURIER_HEADER = 4
PASSIVE = 2.0  # flag of a facet in the NNLS's passive set
BSPLINE_HEADER = 3


@kernel(inline=True)
def basis_packed_size(bp, o):
    """Number of slots of the basis packed at offset ``o``."""
    if int(bp[o]) == FOURIER_BASIS:
        return FOURIER_HEADER + 2 * int(bp[o + 1]) * int(bp[o + 2])
    return BSPLINE_HEADER


# -- evaluation ------------------------------------------------------------------------------------------
@kernel(inline=True)
def _bspline_cell(bp, o, x):
    """Knot cell j in [0, N] (N only by round-off, equal to 0 mod N) and local coordinate t in [0, 1]."""
    u = (x % TWO_PI) * bp[o + 2]
    j = int(u)
    return j, u - j


@kernel(inline=True)
def basis_values(bp, o, ang, out, oo):
    """Psi(x) into ``out[oo:oo+N]``."""
    n = int(bp[o + 1])
    if int(bp[o]) == FOURIER_BASIS:
        out[oo] = INV_SQRT_2PI
        c1 = ang[1]
        s1 = ang[2]
        ck = 1.0
        sk = 0.0
        i = 1
        while i < n:
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            out[oo + i] = INV_SQRT_PI * ck
            if i + 1 < n:
                out[oo + i + 1] = INV_SQRT_PI * sk
            i += 2
        return
    for i in range(n):
        out[oo + i] = 0.0
    j, t = _bspline_cell(bp, o, ang[0])
    u = 1.0 - t
    t2 = t * t
    t3 = t2 * t
    out[oo + (j + n - 1) % n] = u * u * u / 6.0
    out[oo + j % n] = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0
    out[oo + (j + 1) % n] = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0
    out[oo + (j + 2) % n] = t3 / 6.0


@kernel(inline=True)
def basis_harmonics(bp, o, ang, tab, too):
    """The Fourier basis's harmonics at x, ``cos x, sin x, cos 2x, sin 2x, .., cos Kx, sin Kx`` (K = N/2 rounded
    down, plus one for N even: N values), the recursion of :func:`basis_combination`, into ``tab[too:too+N]``;
    nothing for B-splines. A caller that evaluates several combinations at one x
    (:func:`basis_combination_tab`, :func:`basis_values_tab`) runs the recursion once: each then costs a dot
    product, with the recursion's values, so bit for bit the same results."""
    if int(bp[o]) != FOURIER_BASIS:
        return
    n = int(bp[o + 1])
    c1 = ang[1]
    s1 = ang[2]
    ck = 1.0
    sk = 0.0
    i = 1
    while i < n:
        ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
        tab[too + i - 1] = ck
        tab[too + i] = sk
        i += 2


@kernel(inline=True)
def _harmonic_terms(theta, to, n, i, k, ck, sk, v, dv):
    """Harmonic k of a Fourier combination (functions i and i + 1, cos kx and sin kx, when both exist) added to
    the running sums (v, dv) of the value and the slope, both without the 1/sqrt(pi) scale: the one loop body of
    :func:`basis_combination` and :func:`basis_combination_tab`, which differ only in where cos kx and sin kx
    come from."""
    a = theta[to + i]
    v += a * ck
    dv -= k * a * sk
    if i + 1 < n:
        b = theta[to + i + 1]
        v += b * sk
        dv += k * b * ck
    return v, dv


@kernel(inline=True)
def basis_values_tab(bp, o, ang, tab, too, out, oo):
    """:func:`basis_values` from the harmonics of :func:`basis_harmonics` at the same x (bit for bit the same)."""
    n = int(bp[o + 1])
    if int(bp[o]) != FOURIER_BASIS:
        basis_values(bp, o, ang, out, oo)
        return
    out[oo] = INV_SQRT_2PI
    for i in range(1, n):
        out[oo + i] = INV_SQRT_PI * tab[too + i - 1]


@kernel
def basis_combination_tab(bp, o, ang, tab, too, theta, to):
    """:func:`basis_combination` from the harmonics of :func:`basis_harmonics` at the same x: the same sums in
    the same order, so bit for bit the same value and slope, without the recursion."""
    n = int(bp[o + 1])
    if int(bp[o]) != FOURIER_BASIS:
        return basis_combination(bp, o, ang, theta, to)
    v = 0.0
    dv = 0.0
    i = 1
    k = 1.0
    while i < n:
        v, dv = _harmonic_terms(theta, to, n, i, k, tab[too + i - 1], tab[too + i], v, dv)
        i += 2
        k += 1.0
    return theta[to] * INV_SQRT_2PI + INV_SQRT_PI * v, INV_SQRT_PI * dv


@kernel
def basis_combination_pair_tab(bp, o, ang, tab, too, theta, to, to2):
    """:func:`basis_combination_tab` of two coefficient sets at the same x, ``theta[to:]`` and ``theta[to2:]`` (a Hill
    surface's a and b): ``(v, dv, v2, dv2)``, each bit for bit what its own call gives (the same sums in the same
    order), in one call whose two chains of additions overlap."""
    n = int(bp[o + 1])
    if int(bp[o]) != FOURIER_BASIS:
        v, dv = basis_combination(bp, o, ang, theta, to)
        v2, dv2 = basis_combination(bp, o, ang, theta, to2)
        return v, dv, v2, dv2
    v = 0.0
    dv = 0.0
    v2 = 0.0
    dv2 = 0.0
    i = 1
    k = 1.0
    while i < n:
        ck = tab[too + i - 1]
        sk = tab[too + i]
        v, dv = _harmonic_terms(theta, to, n, i, k, ck, sk, v, dv)
        v2, dv2 = _harmonic_terms(theta, to2, n, i, k, ck, sk, v2, dv2)
        i += 2
        k += 1.0
    return (
        theta[to] * INV_SQRT_2PI + INV_SQRT_PI * v,
        INV_SQRT_PI * dv,
        theta[to2] * INV_SQRT_2PI + INV_SQRT_PI * v2,
        INV_SQRT_PI * dv2,
    )


@kernel(inline=True)
def basis_values_and_slopes(bp, o, ang, out, oo, dout, do):
    """Psi(x) into ``out[oo:oo+N]`` and dPsi/dx into ``dout[do:do+N]``."""
    n = int(bp[o + 1])
    if int(bp[o]) == FOURIER_BASIS:
        out[oo] = INV_SQRT_2PI
        dout[do] = 0.0
        c1 = ang[1]
        s1 = ang[2]
        ck = 1.0
        sk = 0.0
        i = 1
        k = 1.0
        while i < n:
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            out[oo + i] = INV_SQRT_PI * ck
            dout[do + i] = -INV_SQRT_PI * k * sk
            if i + 1 < n:
                out[oo + i + 1] = INV_SQRT_PI * sk
                dout[do + i + 1] = INV_SQRT_PI * k * ck
            i += 2
            k += 1.0
        return
    for i in range(n):
        out[oo + i] = 0.0
        dout[do + i] = 0.0
    j, t = _bspline_cell(bp, o, ang[0])
    u = 1.0 - t
    t2 = t * t
    t3 = t2 * t
    r = bp[o + 2]  # dt/dx
    i0 = (j + n - 1) % n
    i1 = j % n
    i2 = (j + 1) % n
    i3 = (j + 2) % n
    out[oo + i0] = u * u * u / 6.0
    out[oo + i1] = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0
    out[oo + i2] = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0
    out[oo + i3] = t3 / 6.0
    dout[do + i0] = -0.5 * u * u * r
    dout[do + i1] = (1.5 * t2 - 2.0 * t) * r
    dout[do + i2] = (-1.5 * t2 + t + 0.5) * r
    dout[do + i3] = 0.5 * t2 * r


@kernel(inline=True)
def basis_combination(bp, o, ang, theta, to):
    """(value, d/dx) of ``Psi(x) theta[to:to+N]``, writing no array."""
    n = int(bp[o + 1])
    if int(bp[o]) == FOURIER_BASIS:
        c1 = ang[1]
        s1 = ang[2]
        ck = 1.0
        sk = 0.0
        v = 0.0
        dv = 0.0
        i = 1
        k = 1.0
        while i < n:
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            v, dv = _harmonic_terms(theta, to, n, i, k, ck, sk, v, dv)
            i += 2
            k += 1.0
        return theta[to] * INV_SQRT_2PI + INV_SQRT_PI * v, INV_SQRT_PI * dv
    j, t = _bspline_cell(bp, o, ang[0])
    u = 1.0 - t
    t2 = t * t
    t3 = t2 * t
    p0 = theta[to + (j + n - 1) % n]
    p1 = theta[to + j % n]
    p2 = theta[to + (j + 1) % n]
    p3 = theta[to + (j + 2) % n]
    v = (
        p0 * u * u * u + p1 * (3.0 * t3 - 6.0 * t2 + 4.0) + p2 * (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) + p3 * t3
    ) / 6.0
    dv = (-0.5 * p0 * u * u + p1 * (1.5 * t2 - 2.0 * t) + p2 * (-1.5 * t2 + t + 0.5) + 0.5 * p3 * t2) * bp[o + 2]
    return v, dv


# -- the Fourier projection grid -------------------------------------------------------------------------
@kernel(inline=True)
def fourier_margin(bp, o, theta, to):
    """(m, r): the grid margin ``m = (h^2/8) sum_{i>=1} k_i^2 |theta_i| / sqrt(pi)`` (an upper bound of
    ``(h^2/8) ||f''||_inf``) and ``r = sum_{i>=1} |theta_i| / sqrt(pi)`` (an upper bound of ``||f - mean||_inf``)."""
    n = int(bp[o + 1])
    m = 0.0
    r = 0.0
    for i in range(1, n):
        k = (i + 1) // 2
        a = abs(theta[to + i])
        m += k * k * a
        r += a
    return bp[o + 3] * INV_SQRT_PI * m, INV_SQRT_PI * r


@kernel(inline=True)
def fourier_amplitude(bp, o, theta, to):
    """``sum_k sqrt(theta_{2k-1}^2 + theta_{2k}^2) / sqrt(pi)``: the sum of the harmonics' amplitudes, the exact
    bound of ``||f - mean||_inf`` when one harmonic dominates and never above the ``r`` of :func:`fourier_margin`."""
    n = int(bp[o + 1])
    r = 0.0
    i = 1
    while i < n:
        a = theta[to + i]
        b = theta[to + i + 1] if i + 1 < n else 0.0
        # sqrt(a a + b b), correctly rounded like hypot up to an ulp (far inside the boundary layer the test
        # leaves) and a few times cheaper (hypot is a libm call: measured 4% of Part II's run); where the
        # squares could underflow to 0 (|a|, |b| < 1e-145), |a| + |b|, still an upper bound
        ss = a * a + b * b
        r += math.sqrt(ss) if ss > 1e-290 else abs(a) + abs(b)
        i += 2
    return INV_SQRT_PI * r


@kernel
def fourier_grid_extremes(bp, o, theta, to):
    """(f_min, j_min, f_max, j_max) of ``f = Psi theta`` over the packed grid ``x_j = 2 pi j / G``."""
    g = int(bp[o + 2])
    fmin = math.inf
    fmax = -math.inf
    jmin = 0
    jmax = 0
    for j in range(g):
        f = _grid_value(bp, o, theta, to, j)
        if f < fmin:
            fmin = f
            jmin = j
        if f > fmax:
            fmax = f
            jmax = j
    return fmin, jmin, fmax, jmax


@kernel(inline=True)
def _grid_psi(bp, o, j, i):
    """psi_i(x_j) at the grid point x_j = 2 pi j / G (table look-up)."""
    return bp[o + FOURIER_HEADER + j * int(bp[o + 1]) + i]


@kernel(inline=True)
def _grid_value(bp, o, theta, to, j):
    """``(Psi theta)(x_j)`` at the grid point x_j = 2 pi j / G."""
    n = int(bp[o + 1])
    row = bp[o + FOURIER_HEADER + j * n : o + FOURIER_HEADER + (j + 1) * n]
    th = theta[to : to + n]
    acc = 0.0
    for i in range(n):
        acc += row[i] * th[i]
    return acc


@kernel
def _margin_gradient(bp, o, theta, to, i):
    """d m / d theta_i (a subgradient: 0 where theta_i = 0)."""
    if i == 0:
        return 0.0
    a = theta[to + i]
    if a == 0.0:
        return 0.0
    k = (i + 1) // 2
    w = bp[o + 3] * INV_SQRT_PI * k * k
    return w if a > 0.0 else -w


# -- constraint set ----------------------------------------------------------------------------------------
@kernel
def constraint_slack(bp, o, theta, to, lo, hi):
    """Distance-like slack of ``theta[to:to+N]`` in the projection set: >= 0 inside, < 0 outside.

    Fourier: ``min(min_j f(x_j) - m - lo, hi - max_j f(x_j) - m)``; B-splines: ``min(min_i theta_i - lo,
    hi - max_i theta_i)``. A non-negative slack certifies ``lo <= Psi(x) theta <= hi`` for every x."""
    n = int(bp[o + 1])
    if int(bp[o]) == FOURIER_BASIS:
        m, _r = fourier_margin(bp, o, theta, to)
        fmin, _jmin, fmax, _jmax = fourier_grid_extremes(bp, o, theta, to)
        return min(fmin - m - lo, hi - fmax - m)
    tmin = math.inf
    tmax = -math.inf
    for i in range(n):
        tmin = min(tmin, theta[to + i])
        tmax = max(tmax, theta[to + i])
    return min(tmin - lo, hi - tmax)


@kernel(inline=True)
def _boundary_layer(c, r):
    """Round-off width of the Fourier boundary: a slack within +-layer counts as *on* the boundary."""
    return 1e-12 * (abs(c) + r) + 1e-300


@kernel(inline=True)
def _mean_band(bp, o, theta, to):
    """(low, high, layer, c): f = Psi theta lies within [low, high] = c -+ (harmonic amplitudes + grid margin),
    c its mean; ``layer`` the boundary's round-off width. The cheap test of the projections: a band well inside
    [lo, hi] means no facet is near, and the O(G N) grid scan is skipped."""
    c = theta[to] * INV_SQRT_2PI
    m, r = fourier_margin(bp, o, theta, to)
    amp = fourier_amplitude(bp, o, theta, to)
    return c - amp - m, c + amp + m, _boundary_layer(c, r), c


@kernel
def projection_work_size(bp, o):
    """Length of the scratch array that :func:`project_update` and :func:`restore_bounds` need for the basis
    at ``o`` (1 for B-splines, which need none).

    Fourier: the 2 G facet slacks; the NNLS residual and right-hand side (2 R, R = N + 1 rows); for at most
    R facets with a positive multiplier (linearly independent columns) their ids, b, u, z, y (5 R); the Gram
    matrix and its Cholesky factor (2 R^2); the facets' normals, computed at most once per NNLS (2 G R),
    whether each is computed yet (2 G), the margin's gradient they share (R), and the ids of the facets the
    NNLS's scan visits (2 G). The warm-start memory is separate: :func:`projection_memory_size`."""
    if int(bp[o]) != FOURIER_BASIS:
        return 1
    p = int(bp[o + 1]) + 1
    return 2 * int(bp[o + 2]) + 8 * p + 2 * p * p + 2 * int(bp[o + 2]) * p + 4 * int(bp[o + 2])


@kernel
def projection_memory_size(bp, o):
    """Length of one warm-start memory of :func:`project_update` or :func:`restore_bounds` (the argument
    ``mem``): the passive sets the last two NNLS of that memory ended with, each a count and up to R = N + 1
    ids. A caller keeps one per recurring problem (a parameter block at an RK4 stage, its per-period restore):
    the next problem of the same kind starts from one of them (:func:`_warm_start`)."""
    return 2 * (int(bp[o + 1]) + 2)


@kernel
def _fourier_slacks(bp, o, theta, to, lo, hi, work, slk):
    """Facet slacks into ``work[slk:slk+2G]`` (lo facets ``f(x_j) - m - lo``, then hi facets ``hi - f(x_j) - m``);
    returns the smallest. The grid values are accumulated column by column (psi_i on the grid, contiguous): the
    same sums, in the same order, as one dot product per grid point (:func:`_grid_value`), but they vectorize
    across the grid (measured: the row-wise scan was a third of a projection near the bound)."""
    g = int(bp[o + 2])
    n = int(bp[o + 1])
    m, _r = fourier_margin(bp, o, theta, to)
    f = work[slk : slk + g]
    for j in range(g):
        f[j] = 0.0
    co = o + FOURIER_HEADER + g * n
    for i in range(n):
        col = bp[co + i * g : co + (i + 1) * g]
        ti = theta[to + i]
        for j in range(g):
            f[j] += col[j] * ti
    # the smallest slack from f's extremes, exactly: fl(fl(f - m) - lo) rises with f and fl(fl(hi - f) - m)
    # falls, rounding being monotonic. Four chains each: one chain of min over both slacks was a serial
    # dependency, most of this function (measured)
    fmin0 = fmin1 = fmin2 = fmin3 = math.inf
    fmax0 = fmax1 = fmax2 = fmax3 = -math.inf
    j = 0
    while j + 4 <= g:
        fmin0 = min(fmin0, f[j])
        fmax0 = max(fmax0, f[j])
        fmin1 = min(fmin1, f[j + 1])
        fmax1 = max(fmax1, f[j + 1])
        fmin2 = min(fmin2, f[j + 2])
        fmax2 = max(fmax2, f[j + 2])
        fmin3 = min(fmin3, f[j + 3])
        fmax3 = max(fmax3, f[j + 3])
        j += 4
    while j < g:
        fmin0 = min(fmin0, f[j])
        fmax0 = max(fmax0, f[j])
        j += 1
    fmin = min(min(fmin0, fmin1), min(fmin2, fmin3))
    fmax = max(max(fmax0, fmax1), max(fmax2, fmax3))
    up = work[slk + g : slk + 2 * g]
    for j in range(g):
        fj = f[j]
        f[j] = fj - m - lo
        up[j] = hi - fj - m
    return min(fmin - m - lo, hi - fmax - m)


@kernel(inline=True)
def _nnls_layout(bp, o, slk):
    """Offsets of the NNLS's scratch from the facet slacks at ``slk`` (:func:`projection_work_size`): residual,
    right-hand side, passive ids, b, u, z, y, the Gram matrix, its Cholesky factor, the facets' normals (row a
    at ``tb + a R``), their flags, the margin's gradient (N), and the scan's facet ids (2 G)."""
    g = int(bp[o + 2])
    pmax = int(bp[o + 1]) + 1
    res = slk + 2 * g
    fv = res + pmax
    pj = fv + pmax
    bb = pj + pmax
    al = bb + pmax
    z = al + pmax
    y = z + pmax
    q = y + pmax
    mm = q + pmax * pmax
    tb = mm + pmax * pmax
    fl = tb + 2 * g * pmax
    gm = fl + 2 * g
    sc = gm + pmax
    return res, fv, pj, bb, al, z, y, q, mm, tb, fl, gm, sc


@kernel(inline=True)
def _nnls_views(bp, o, work, slk):
    """The NNLS's regions that its loops index (:func:`_nnls_layout`) as views from 0: the facet slacks and flags
    (2 G each), the passive ids, b, u, z (R each) and the Gram matrix (R^2). An index the compiler knows is
    non-negative needs no wraparound code (seen in the object code: with offsets from work's start, clearing the
    flags and the Cholesky solve compiled to scatters and gathers)."""
    g = int(bp[o + 2])
    pmax = int(bp[o + 1]) + 1
    _res, _fv, pj, bb, al, z, _y, q, _mm, _tb, fl, _gm, _sc = _nnls_layout(bp, o, slk)
    return (
        work[slk : slk + 2 * g],
        work[fl : fl + 2 * g],
        work[pj : pj + pmax],
        work[bb : bb + pmax],
        work[al : al + pmax],
        work[z : z + pmax],
        work[q : q + pmax * pmax],
    )


@kernel(inline=True)
def _margin_gradients(bp, o, theta, to, work, gm):
    """``grad m`` (:func:`_margin_gradient`) into ``work[gm:gm+N]``: every facet's normal shares it, so it is
    computed once per NNLS, theta being fixed during one."""
    for i in range(int(bp[o + 1])):
        work[gm + i] = _margin_gradient(bp, o, theta, to, i)


@kernel(inline=True)
def _store_normal(bp, o, work, tb, gm, a):
    """The outward normal of facet a into row a of the normals table: a < G is ``g = lo - f(x_a) + m`` (normal
    ``-Psi(x_a) + grad m``), a >= G is ``g = f(x_{a-G}) + m - hi`` (normal ``Psi(x_{a-G}) + grad m``)."""
    g = int(bp[o + 2])
    n = int(bp[o + 1])
    pmax = n + 1
    row = work[tb + a * pmax : tb + a * pmax + n]
    grad = work[gm : gm + n]
    j = a if a < g else a - g
    psi = bp[o + FOURIER_HEADER + j * n : o + FOURIER_HEADER + (j + 1) * n]
    if a < g:
        for i in range(n):
            row[i] = grad[i] - psi[i]
    else:
        for i in range(n):
            row[i] = grad[i] + psi[i]


@kernel(inline=True)
def _column_dot(work, tb, pmax, slk, a, vec, n, ldp):
    """``column_a . work[vec:vec+rows]`` for the NNLS column of facet a: the outward normal n_a (tangent-cone
    projection, rows = N), or for the least-distance problem of :func:`restore_bounds` ``(-n_a, -slack_a)``
    (rows = N + 1; Lawson & Hanson, Solving Least Squares Problems, Ch. 23: LDP ``min |x|, G x >= h`` is NNLS on
    ``E = [G^T; h^T]``, ``f = e_{N+1}``). The negations are exact, so this is the sum of the column's products
    in order, bit for bit."""
    row = work[tb + a * pmax : tb + a * pmax + n]
    v = work[vec : vec + n]
    acc = 0.0
    for i in range(n):
        acc += row[i] * v[i]
    if ldp:
        return -acc - work[slk + a] * work[vec + n]
    return acc


@kernel(inline=True)
def _column_gram(work, tb, pmax, slk, a, b, n, ldp):
    """``column_a . column_b`` (:func:`_column_dot`)."""
    ra = work[tb + a * pmax : tb + a * pmax + n]
    rb = work[tb + b * pmax : tb + b * pmax + n]
    acc = 0.0
    for i in range(n):
        acc += ra[i] * rb[i]
    if ldp:
        acc += work[slk + a] * work[slk + b]
    return acc


@kernel(inline=True)
def _residual(work, tb, pmax, slk, fv, res, al, pj, npas, n, ldp):
    """``f - sum_k u_k column_{pj_k}`` into ``work[res:res+rows]``, facet by facet (contiguous rows); per entry the
    same terms in the same order as entry by entry."""
    r = work[res : res + n]
    pjv = work[pj : pj + npas]
    alv = work[al : al + npas]
    f = work[fv : fv + n]
    for i in range(n):
        r[i] = f[i]
    if ldp:
        work[res + n] = work[fv + n]
    for k2 in range(npas):
        a = int(pjv[k2])
        c = alv[k2]
        row = work[tb + a * pmax : tb + a * pmax + n]
        if ldp:
            for i in range(n):
                r[i] += c * row[i]
            work[res + n] += c * work[slk + a]
        else:
            for i in range(n):
                r[i] -= c * row[i]


@kernel
def _cholesky_solve(work, q, mm, rhs, z, y, stride, p, reg):
    """Solve ``(Q + reg I) z = rhs`` for the leading p x p block of Q (row stride ``stride``) by Cholesky."""
    # views from 0: indices the compiler knows are non-negative need no wraparound code (measured: with offsets
    # from work's start these loops of at most N + 1 compiled to gathers and scatters)
    qv = work[q : q + p * stride]
    lv = work[mm : mm + p * stride]
    bv = work[rhs : rhs + p]
    zv = work[z : z + p]
    yv = work[y : y + p]
    for u in range(p):
        for v in range(u + 1):
            acc = qv[u * stride + v]
            if u == v:
                acc += reg
            for e in range(v):
                acc -= lv[u * stride + e] * lv[v * stride + e]
            if u == v:
                lv[u * stride + u] = math.sqrt(acc) if acc > reg else math.sqrt(reg)
            else:
                lv[u * stride + v] = acc / lv[v * stride + v]
    for u in range(p):
        acc = bv[u]
        for e in range(u):
            acc -= lv[u * stride + e] * yv[e]
        yv[u] = acc / lv[u * stride + u]
    for u in range(p - 1, -1, -1):
        acc = yv[u]
        for e in range(u + 1, p):
            acc -= lv[e * stride + u] * zv[e]
        zv[u] = acc / lv[u * stride + u]


@kernel(reassociate=True)
def _facet_nnls(bp, o, theta, to, work, wo, ldp, layer, mem):
    """Lawson-Hanson NNLS ``min_{u >= 0} |f - sum_a u_a column_a|`` over the facet columns of :func:`_column_dot`.

    The caller has written the facet slacks (``work[wo:wo+2G]``) and ``f`` (``work[fv:fv+rows]``, rows = N, or
    N + 1 for the LDP). Candidates: the facets on or beyond the boundary (slack <= layer) for the tangent cone,
    every facet for the LDP. Leaves the residual ``f - E u`` in ``work[res:res+rows]`` and returns the number
    of facets with u > 0. Finite in exact arithmetic; the iteration caps only guard round-off. With ``mem >= 0``
    it starts from, and leaves, the passive set stored at ``work[mem]`` (:func:`_warm_start`)."""
    n = int(bp[o + 1])
    g = int(bp[o + 2])
    rows = n + 1 if ldp else n
    pmax = n + 1
    slk = wo
    res, fv, pj, bb, al, z, y, q, mm, tb, fl, gm, sc = _nnls_layout(bp, o, slk)
    # every column entry is read many times (Gram, dual gradient, residual): a facet's normal is computed
    # once, the first time the scan below reaches it; the LDP's scan reaches only the facets its current
    # correction can reach, usually a few, not all 2 G. The flags after the table: 0 not computed yet,
    # 1 computed, PASSIVE in the passive set (so that the scan skips it without searching the set)
    _margin_gradients(bp, o, theta, to, work, gm)
    slacks, flags, pjv, bbv, alv, zv, qv = _nnls_views(bp, o, work, slk)
    yv = work[y : y + pmax]
    mmv = work[mm : mm + pmax * pmax]
    resv = work[res : res + rows]
    fvv = work[fv : fv + rows]
    scan = work[sc : sc + 2 * g]
    nscan = -1
    for a in range(2 * g):
        flags[a] = 0.0
    fnorm = 0.0
    for i in range(rows):
        resv[i] = fvv[i]
        fnorm += fvv[i] * fvv[i]
    tol = 1e-13 * math.sqrt(fnorm) * (1.0 + math.sqrt(n))
    # |n_a| <= |Psi(x_j)| + |grad m| <= sqrt(N / 2 pi) + (h^2/8) K^2 sqrt(N) / sqrt(pi): for the LDP, a facet
    # with slack > |n_a| |Delta| cannot be reached by the current correction Delta and is skipped unscanned
    k = n // 2
    nmax = math.sqrt(n / TWO_PI) + bp[o + 3] * k * k * math.sqrt(n) * INV_SQRT_PI
    npas = _warm_start(bp, o, work, slk, ldp, layer, mem) if mem >= 0 else 0
    for _outer in range(4 * pmax):
        reach = math.inf
        if ldp and work[res + n] > 0.0:
            dnorm = 0.0
            for i in range(n):
                dnorm += resv[i] * resv[i]
            reach = nmax * math.sqrt(dnorm) / work[res + n] * (1.0 + 1e-9) + layer
        # the facets the scan visits, in increasing order: the tangent cone's candidates (slack within the
        # layer, the same at every iteration), the LDP's within reach (which changes with the residual). Listed
        # without a branch per facet: the branchy scan of all 2 G was a third of a projection (measured)
        if ldp or nscan < 0:
            thr = reach if ldp else layer
            nscan = 0
            for a in range(2 * g):
                scan[nscan] = a
                nscan += 1 if slacks[a] <= thr else 0
        # the candidate with the largest dual gradient column_a . residual
        best = -1
        wbest = tol
        for e in range(nscan):
            a = int(scan[e])
            fa = flags[a]
            if fa == PASSIVE:
                continue
            if fa == 0.0:
                _store_normal(bp, o, work, tb, gm, a)
                flags[a] = 1.0
            w = _column_dot(work, tb, pmax, slk, a, res, n, ldp)
            if w > wbest:
                wbest = w
                best = a
        if best < 0 or npas == pmax:
            break
        k = npas
        pjv[k] = best
        flags[best] = PASSIVE
        bbv[k] = _column_dot(work, tb, pmax, slk, best, fv, n, ldp)
        alv[k] = 0.0
        for k2 in range(k + 1):
            v = _column_gram(work, tb, pmax, slk, best, int(pjv[k2]), n, ldp)
            qv[k * pmax + k2] = v
            qv[k2 * pmax + k] = v
        npas += 1
        added_kept = True
        for _inner in range(4 * pmax):
            reg = 0.0
            for k2 in range(npas):
                reg = max(reg, qv[k2 * pmax + k2])
            _cholesky_solve(work, q, mm, bb, z, y, pmax, npas, 1e-14 * reg)
            positive = True
            for k2 in range(npas):
                if zv[k2] <= 0.0:
                    positive = False
            if positive:
                for k2 in range(npas):
                    alv[k2] = zv[k2]
                break
            # step from u towards z until a multiplier reaches 0; drop those, rebuild the Gram block. The
            # multiplier that sets the step is dropped by index, not by the sign of its new value: in floating
            # point u + beta (z - u) lands on +-1e-17, not on 0, and a kept near-zero multiplier made this loop
            # shrink it for its whole iteration cap and return a non-optimal projection
            beta = 1.0
            hit = -1
            for k2 in range(npas):
                if zv[k2] <= 0.0:
                    den = alv[k2] - zv[k2]
                    ratio = alv[k2] / den if den > 0.0 else 0.0
                    if ratio < beta or hit < 0 and ratio <= beta:
                        beta = ratio
                        hit = k2
            keep = 0
            for k2 in range(npas):
                u = alv[k2] + beta * (zv[k2] - alv[k2])
                if k2 != hit and u > 0.0:
                    pjv[keep] = pjv[k2]
                    bbv[keep] = bbv[k2]
                    alv[keep] = u
                    yv[keep] = k2  # where the kept one was, for the Gram block below
                    keep += 1
                else:
                    flags[int(pjv[k2])] = 1.0  # dropped: a candidate again
                    if int(pjv[k2]) == best:
                        added_kept = False
            npas = keep
            # the Gram block of the kept facets is a sub-block of the old one: gather it (through the Cholesky
            # factor's space, rebuilt at the next solve anyway) instead of recomputing its inner products
            for k2 in range(npas):
                for k3 in range(npas):
                    mmv[k2 * pmax + k3] = qv[int(yv[k2]) * pmax + int(yv[k3])]
            for k2 in range(npas):
                for k3 in range(npas):
                    qv[k2 * pmax + k3] = mmv[k2 * pmax + k3]
            if npas == 0:
                break
        _residual(work, tb, pmax, slk, fv, res, al, pj, npas, n, ldp)
        if not added_kept:
            break  # round-off: the most outward facet cannot enter; what is left is below tolerance
    if mem >= 0:
        # the newest set first; the one before it moves to the second slot
        for e in range(pmax + 1):
            work[mem + pmax + 1 + e] = work[mem + e]
        work[mem] = npas
        for k2 in range(npas):
            work[mem + 1 + k2] = pjv[k2]
    return npas


@kernel(reassociate=True)
def _warm_start(bp, o, work, slk, ldp, layer, mem):
    """Start :func:`_facet_nnls` from a passive set one of its last two calls of the same kind ended with
    (stored at ``work[mem]``, two slots of a count then the facet ids): returns the number of facets put in
    the passive set, with their multipliers ``u > 0``, the Gram block and the residual ``f - E u`` in place,
    as Lawson-Hanson's loop expects them after an iteration.

    Along a run the set changes little from one control period to the next: the cold start re-adds it one
    facet per iteration, a Cholesky solve each (measured: 9 solves per projection while b_hat rides its
    bound). Two sets are kept because the discrete projected flow settles into a period-2 alternation
    while it presses on a bound (the contact region of an inner RK4 stage moves between two groups of facets
    every other period, measured): the slot with more facets on or beyond the boundary now is taken, usually
    the one of two periods ago. Any set whose least-squares multipliers are all positive is a feasible start
    of Lawson-Hanson's method, which then ends at the same optimum (the projection is unique), so the
    memory is only a hint: facets no longer candidates (the tangent cone's facets off the boundary) are
    left out, and while a multiplier is not positive the facets with non-positive ones are dropped and
    the rest solved again (empty: the cold start). The margin's gradient is in place (:func:`_facet_nnls`)."""
    n = int(bp[o + 1])
    g = int(bp[o + 2])
    pmax = n + 1
    res, fv, pj, bb, al, z, y, q, mm, tb, fl, gm, sc = _nnls_layout(bp, o, slk)
    slacks, flags, pjv, bbv, alv, zv, qv = _nnls_views(bp, o, work, slk)
    best = -1
    score = 0
    for slot in range(2):
        ms = mem + slot * (pmax + 1)
        if not 0.0 < work[ms] <= pmax:  # nothing stored (a memory starts as zeros)
            continue
        c = 0
        for e in range(int(work[ms])):
            fa = work[ms + 1 + e]
            # compared as a float, so that a memory of another basis or NaN is refused
            if 0.0 <= fa < 2 * g and slacks[int(fa)] <= layer:
                c += 1
        if c > score:
            score = c
            best = ms
    if best < 0:
        return 0
    npas = 0
    for e in range(int(work[best])):
        fa = work[best + 1 + e]
        if not 0.0 <= fa < 2 * g:
            continue
        a = int(fa)
        if flags[a] == PASSIVE or (not ldp and slacks[a] > layer):
            continue
        _store_normal(bp, o, work, tb, gm, a)
        flags[a] = PASSIVE
        pjv[npas] = a
        npas += 1
    while npas > 0:
        for k2 in range(npas):
            a = int(pjv[k2])
            bbv[k2] = _column_dot(work, tb, pmax, slk, a, fv, n, ldp)
            for k3 in range(k2 + 1):
                v = _column_gram(work, tb, pmax, slk, a, int(pjv[k3]), n, ldp)
                qv[k2 * pmax + k3] = v
                qv[k3 * pmax + k2] = v
        reg = 0.0
        for k2 in range(npas):
            reg = max(reg, qv[k2 * pmax + k2])
        _cholesky_solve(work, q, mm, bb, z, y, pmax, npas, 1e-14 * reg)
        keep = 0
        for k2 in range(npas):
            if zv[k2] > 0.0:
                pjv[keep] = pjv[k2]
                keep += 1
            else:
                flags[int(pjv[k2])] = 1.0  # a candidate again, its normal computed
        if keep == npas:
            break
        npas = keep
    for k2 in range(npas):
        alv[k2] = zv[k2]
    _residual(work, tb, pmax, slk, fv, res, al, pj, npas, n, ldp)
    return npas


@kernel(inline=True)
def _tangent_cone_projection(bp, o, theta, to, s, so, work, wo, layer, mem):
    """``s[so:so+N]`` projected onto the tangent cone of the candidate facets, those whose slack in
    ``work[wo:wo+2G]`` is within ``layer`` (Lawson-Hanson NNLS, :func:`_facet_nnls`); True if s changed."""
    n = int(bp[o + 1])
    res = wo + 2 * int(bp[o + 2])
    fv = res + n + 1
    for i in range(n):
        work[fv + i] = s[so + i]
    if _facet_nnls(bp, o, theta, to, work, wo, False, layer, mem) == 0:
        return False
    for i in range(n):
        s[so + i] = work[res + i]
    return True


@kernel
def project_update(bp, o, theta, to, s, so, lo, hi, work, wo, mem):
    """Projection operator of Part II eq. 21 for one parameter block, in place on ``s[so:so+N]``.

    Standard projection (Ioannou & Sun, Robust Adaptive Control, Sec. 4.6, unit gain): where theta is on
    (or beyond) the boundary of a constraint ``g(theta) <= 0`` and s points out of it (``grad g . s > 0``),
    remove the outward component, ``s - grad g grad g^T s / |grad g|^2``; in the interior s is untouched.
    With several active constraints, s is projected onto the tangent cone ``{d : grad g_a . d <= 0}`` of all
    of them: ``s_new = s - sum_a u_a grad g_a`` with the multipliers ``u >= 0`` of the least-distance
    problem, solved exactly by Lawson-Hanson NNLS; for one active constraint this is the formula above.
    Returns True if s changed. ``hi`` may be +inf, ``lo`` -inf.

    - B-splines (box): constraints ``lo - theta_i`` and ``theta_i - hi``, gradients ``-e_i``, ``e_i``: zero
      s_i where ``theta_i <= lo, s_i < 0`` or ``theta_i >= hi, s_i > 0``. Exact; ``work`` is not used.
    - Fourier: one constraint (facet) per grid point and side, ``g = lo - f(x_j) + m(theta)`` (normal
      ``-Psi(x_j) + grad m``) and ``g = f(x_j) + m(theta) - hi`` (normal ``Psi(x_j) + grad m``), see the
      module docstring. Near an extremum of f several neighbouring facets are active together; projecting
      out only the worst one lets the others drift outwards step after step (measured: the violation then
      grows linearly in time), so every facet whose slack is within the round-off layer ``1e-12 (|c| + r)``
      of the boundary, or beyond it, is a candidate. ``work[wo:wo + projection_work_size(bp, o)]`` is
      scratch. A cheap test (``|f - mean| <= r``) skips the O(G N) grid scan when theta is well inside.
      ``mem`` is the offset in ``work``, outside that scratch, of a warm-start memory of
      :func:`projection_memory_size` floats (zeros at first), or -1 for none: the NNLS starts from the facets
      it ended with there last time (the same projection up to round-off, in fewer iterations).

    The removed part is orthogonal to the result (KKT), so ``s_new . s = |s_new|^2``: the inner product with
    s is kept or reduced, never reversed. Every removed normal points out of a convex set containing the
    truth, so ``(theta_hat - theta) . (s_new - s) <= 0``: the Lyapunov argument of Appendix I goes through.
    """
    n = int(bp[o + 1])
    if int(bp[o]) != FOURIER_BASIS:
        changed = False
        for i in range(n):
            th = theta[to + i]
            si = s[so + i]
            if (th <= lo and si < 0.0) or (th >= hi and si > 0.0):
                s[so + i] = 0.0
                changed = True
        return changed
    # well inside: f stays within the harmonics' amplitudes of its mean, so no facet is near (the common
    # case, which skips the O(G N) scan)
    low, high, layer, _c = _mean_band(bp, o, theta, to)
    if low > lo + layer and high < hi - layer:
        return False
    if _fourier_slacks(bp, o, theta, to, lo, hi, work, wo) > layer:
        return False
    return _tangent_cone_projection(bp, o, theta, to, s, so, work, wo, layer, mem)


@kernel
def stage_candidates_size(bp, o):
    """Length of the candidate memory of :func:`project_update_staged`: a count and up to 2 G facet ids (1 for
    B-splines)."""
    if int(bp[o]) != FOURIER_BASIS:
        return 1
    return 1 + 2 * int(bp[o + 2])


@kernel(inline=True)
def project_update_staged(bp, o, theta, to, s, so, lo, hi, work, wo, mem, cm, st):
    """:func:`project_update` for the stages of one RK4 step, with the facets that are candidates (on or beyond
    the boundary) taken at the step's start: stage ``st == 0`` finds them from theta's slacks and keeps their ids
    in ``work[cm:cm + stage_candidates_size]``; stages 1-3 project on those same facets, their normals at the
    stage's theta, without scanning the grid again.

    Why: a stage state ``theta_n + c h k`` moves along the facets stage 0 projected on, and whether each of them
    is still within the round-off layer of the boundary there is decided by round-off. Re-deciding it at every
    stage made Lawson-Hanson add and drop nearly collinear facets (measured: 7-9 Cholesky solves per projection
    at stages 1 and 3 against 2 at stage 0). With the set fixed over the step, every stage's direction lies in the
    tangent cone of the same facets, and so does RK4's positive combination of them. A facet that becomes active
    within a step is projected on from the next step, and :func:`restore_bounds`, once per control period, puts
    back any overshoot, as it does for a facet met between periods: the bounds hold at every period, as before.
    B-splines (a box, exact and cheap): :func:`project_update` at every stage."""
    # the common cases are decided here, in the caller's code (the call alone cost more than these tests, at
    # every stage of the steady state: measured): no candidate at the step's start, nothing to project on at
    # this stage; at the step's start, theta well inside (the test of project_update), no candidate
    if int(bp[o]) == FOURIER_BASIS:
        if st > 0:
            if work[cm] == 0.0:
                return False
        else:
            low, high, layer, _c = _mean_band(bp, o, theta, to)
            if low > lo + layer and high < hi - layer:
                work[cm] = 0.0
                return False
    return _project_update_staged(bp, o, theta, to, s, so, lo, hi, work, wo, mem, cm, st)


@kernel
def _project_update_staged(bp, o, theta, to, s, so, lo, hi, work, wo, mem, cm, st):
    """:func:`project_update_staged` past its inline test."""
    if int(bp[o]) != FOURIER_BASIS:
        return project_update(bp, o, theta, to, s, so, lo, hi, work, wo, mem)
    g = int(bp[o + 2])
    low, high, layer, _c = _mean_band(bp, o, theta, to)
    if st <= 0:
        work[cm] = 0.0
        if low > lo + layer and high < hi - layer:
            return False
        if _fourier_slacks(bp, o, theta, to, lo, hi, work, wo) > layer:
            return False
        # views from 0, as in _facet_nnls: no wraparound code in these scans
        slacks = work[wo : wo + 2 * g]
        ids = work[cm + 1 : cm + 1 + 2 * g]
        count = 0
        for a in range(2 * g):
            if slacks[a] <= layer:
                ids[count] = a
                count += 1
        work[cm] = count
    else:
        count = int(work[cm])  # at least one: project_update_staged returns before the call when there is none
        slacks = work[wo : wo + 2 * g]
        ids = work[cm + 1 : cm + 1 + 2 * g]
        for a in range(2 * g):
            slacks[a] = math.inf
        for e in range(count):
            slacks[int(ids[e])] = 0.0
    return _tangent_cone_projection(bp, o, theta, to, s, so, work, wo, layer, mem)


@kernel(inline=True)
def restore_bounds(bp, o, theta, to, lo, hi, work, wo, mem):
    """Move ``theta[to:to+N]`` back into the projection set after a discrete step; True if it changed.

    The continuous projection keeps theta in the set; a discrete step (Euler, RK4) can leave it slightly
    (RK4's inner stages, a facet of the Fourier set that becomes active within a step). This is the
    discrete correction, applied after the step: the Euclidean projection onto the set, so that the
    integrator is a projected method whose fixed points are exactly those of the continuous law.

    - B-splines: clip every coefficient to [lo, hi] (the Euclidean projection onto the box).
    - Fourier: the least-distance problem ``min |Delta|`` subject to every facet linearized at theta,
      ``g_a(theta) + grad g_a . Delta <= 0``, solved exactly by NNLS (Lawson & Hanson Ch. 23, see
      :func:`_column`); the facets are linear in theta except for the kinks of m where a coefficient changes
      sign, so the correction is repeated (at most 4 times) until no facet is violated beyond round-off.
      The linearization contains the set (g convex), so the step never moves theta away from any point of
      the set, the truth included. For what is left below the NNLS tolerance (violations of ~1e-13, or
      round-off after theta changed scale), the fallback is the smallest uniform change of f: with
      ``f = c + u`` (c = theta_0 / sqrt(2 pi)), ``u_min = min_j u(x_j) - m``, ``u_max = max_j u(x_j) + m``,
      move c to the nearest point of ``[lo - u_min, hi - u_max]``, or if that interval is empty (band
      narrower than f's shape) also scale the harmonics by ``(hi - lo) / (u_max - u_min)``. (Restoring by
      the constant alone, the simpler choice, is an oblique projection: at an edge of the set, where two
      facets meet, the projected Euler step then zig-zags and settles measurably away from the continuous
      equilibrium, by an amount that does not shrink with dt; test_basis measures it.)
      theta is put *on* the boundary, not inside, so that the next :func:`project_update` sees the facet
      as active. ``work`` is the scratch of :func:`projection_work_size`; ``mem`` a warm-start memory as for
      :func:`project_update` (keep a separate one for the restore: its problem is another).
    """
    # theta well inside, the common case, is decided here, in the caller's code (measured: the call alone cost
    # more than the test, once per block and control period)
    if int(bp[o]) == FOURIER_BASIS:
        low, high, layer, _c = _mean_band(bp, o, theta, to)
        if low >= lo - layer and high <= hi + layer:
            return False
    return _restore_bounds(bp, o, theta, to, lo, hi, work, wo, mem)


@kernel
def _restore_bounds(bp, o, theta, to, lo, hi, work, wo, mem):
    """:func:`restore_bounds` past its inline test."""
    n = int(bp[o + 1])
    if int(bp[o]) != FOURIER_BASIS:
        changed = False
        for i in range(n):
            th = theta[to + i]
            if th < lo:
                theta[to + i] = lo
                changed = True
            elif th > hi:
                theta[to + i] = hi
                changed = True
        return changed
    g = int(bp[o + 2])
    res = wo + 2 * g
    fv = res + n + 1
    changed = False
    for attempt in range(6):
        low, high, layer, c = _mean_band(bp, o, theta, to)
        if low >= lo - layer and high <= hi + layer:
            return changed
        if _fourier_slacks(bp, o, theta, to, lo, hi, work, wo) >= -layer:
            return changed
        changed = True
        if attempt < 4:
            for i in range(n):
                work[fv + i] = 0.0
            work[fv + n] = 1.0
            npas = _facet_nnls(bp, o, theta, to, work, wo, True, layer, mem)
            rn = work[res + n]
            if npas > 0 and rn > 1e-14:
                for i in range(n):
                    theta[to + i] -= work[res + i] / rn
                continue
        # fallback (violations below the NNLS tolerance, round-off after a change of scale): the smallest
        # uniform change of f, from the facet slacks s_lo = c + u_min - lo and s_hi = hi - c - u_max
        s_lo = math.inf
        s_hi = math.inf
        for j in range(g):
            s_lo = min(s_lo, work[wo + j])
            s_hi = min(s_hi, work[wo + g + j])
        if s_lo + s_hi >= 0.0:
            shift = -s_lo if s_lo < 0.0 else s_hi
            theta[to] += shift * SQRT_2PI
        else:
            umin = s_lo + lo - c
            umax = hi - s_hi - c
            lam = (hi - lo) / (umax - umin) if hi > lo else 0.0
            for i in range(1, n):
                theta[to + i] *= lam
            theta[to] = (lo - lam * umin) * SQRT_2PI
    return changed


# -- many points (Python-side helpers, one compiled call) -------------------------------------------------
@kernel
def basis_values_many(bp, o, xs, out, dout):
    """Psi and dPsi/dx at every angle of ``xs`` into the flat arrays ``out``, ``dout`` (row i at i N)."""
    n = int(bp[o + 1])
    for i in range(xs.shape[0]):
        basis_values_and_slopes(bp, o, angle(xs[i]), out, i * n, dout, i * n)


@kernel
def basis_combination_many(bp, o, xs, theta, to, v, dv):
    """:func:`basis_combination` at every angle of ``xs`` into ``v``, ``dv``."""
    for i in range(xs.shape[0]):
        v[i], dv[i] = basis_combination(bp, o, angle(xs[i]), theta, to)
