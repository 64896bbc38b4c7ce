"""Compiled online Brent minimization: golden section plus successive parabolic interpolation, resumable.

The algorithm is R. P. Brent's ``localmin`` (*Algorithms for Minimization without Derivatives*,
Prentice-Hall 1973, ch. 5), in the variant of scipy's ``fminbound`` /
``minimize_scalar(method="bounded")`` (``scipy.optimize._optimize._minimize_scalar_bounded``): for the
same function, interval and tolerance the sequence of evaluated points is the same. The set-point search
of Kapadia, Tatlicioglu & Dawson (Sec. V) runs it on f = -power, where every evaluation is an experiment
on the running machine (hold a set-point, let the tracking settle, average the measured power). The loop
of ``localmin`` is therefore cut at its single call of f: :func:`brent_point` is the point to try,
:func:`brent_report` takes the measured value and runs the loop on to the next call of f (or to the end).
All the loop's variables live in a state array, so the search can sit inside a compiled control loop
for as many time steps as an experiment lasts.

State ``s`` (float64, length :data:`BRENT_STATE_SIZE`), in Brent's notation:

- ``s[BRACKET_LO], s[BRACKET_HI]``: a <= b, the interval known to hold the (local) minimum;
- ``s[X_BEST], s[F_BEST]``: x, the point with the least value so far, and f(x);
- ``s[X_W], s[F_W]``: w, the point with the next least value, and f(w);
- ``s[X_V], s[F_V]``: v, the previous value of w, and f(v);
- ``s[STEP]``: d, the step that produced the current trial point (scipy's ``rat``);
- ``s[STEP_BEFORE]``: e, the step before it (the parabola must move by less than half of it);
- ``s[POINT]``: u, the point to evaluate now; once done, x (the set-point to hold);
- ``s[XATOL]``: the absolute tolerance t (scipy's ``xatol``);
- ``s[EVALUATIONS]``, ``s[MAX_EVALUATIONS]``: values reported so far, and the budget;
- ``s[PHASE]``: :data:`AWAIT_FIRST`, :data:`AWAIT_TRIAL`, or one of the done phases :data:`CONVERGED`,
  :data:`EXHAUSTED`, :data:`INVALID`.

Tolerance (scipy's rule): ``tol1 = RTOL |x| + t / 3`` with ``RTOL = sqrt(2.2e-16)``; the search stops when
``max(x - a, b - x) <= 2 tol1``, and two evaluated points are never closer than tol1. Brent's guarantee
(ch. 5) for a unimodal f, computed values unimodal at that spacing: x is within ``3 RTOL |x| + t`` of
the minimizer.

Where the two sources differ in a tie, scipy is followed (the point is to reproduce its sequence): a step
of exactly 0 becomes +tol1 (Brent: -tol1), and a parabolic point too close to an end steps by tol1
towards the midpoint m, upwards when x == m (Brent: downwards). Additions for the online use:

- a budget of evaluations: done (:data:`EXHAUSTED`) once ``max_evaluations`` values are reported. scipy's
  ``maxiter`` = N also evaluates N points, except N = 1, where scipy evaluates a second one;
- a NaN measurement (a failed experiment) counts as +inf, the worst value, so the search moves away from it;
  scipy's comparisons would instead treat every later point as worse than a NaN best point.

No kernel allocates (``_nrt=False``); all work on the state array they are given.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel

# slots of the state array
BRACKET_LO = 0
BRACKET_HI = 1
X_BEST = 2
F_BEST = 3
X_W = 4
F_W = 5
X_V = 6
F_V = 7
STEP = 8
STEP_BEFORE = 9
POINT = 10
XATOL = 11
EVALUATIONS = 12
MAX_EVALUATIONS = 13
PHASE = 14
BRENT_STATE_SIZE = 15

# phases
AWAIT_FIRST = 0
AWAIT_TRIAL = 1
CONVERGED = 2
EXHAUSTED = 3
INVALID = 4

# (3 - sqrt 5) / 2: the golden section, the fraction of the larger part a golden step moves into.
GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))
# scipy's relative tolerance: the square root of 2.2e-16 as written there, not of the exact machine epsilon
# 2.220446e-16, since tol1 sets the smallest steps and the stopping test and so the sequence of points.
RTOL = math.sqrt(2.2e-16)


@kernel(inline=True)
def _away_from_zero(v):
    """+1 for v >= 0, else -1: the direction of a step that must not be zero (scipy's sign(v) + (v == 0))."""
    return 1.0 if v >= 0.0 else -1.0


@kernel
def brent_start(s, lo, hi, tol, max_evaluations):
    """Start a search of [lo, hi] with absolute tolerance tol and a budget of max_evaluations values.

    The first point is the golden section point ``lo + GOLDEN (hi - lo)`` (Brent, scipy). Returns False,
    and leaves the search done in phase :data:`INVALID` with a NaN point, unless lo <= hi are finite,
    tol >= 0 is finite and max_evaluations >= 1."""
    for i in range(BRENT_STATE_SIZE):
        s[i] = 0.0
    # written as negations so that NaN arguments fail the checks too
    if not (lo <= hi) or not (abs(lo) < math.inf) or not (abs(hi) < math.inf):
        s[PHASE] = INVALID
    elif not (tol >= 0.0) or not (tol < math.inf) or not (max_evaluations >= 1):
        s[PHASE] = INVALID
    if s[PHASE] == INVALID:
        s[POINT] = math.nan
        s[X_BEST] = math.nan
        s[F_BEST] = math.nan
        return False
    s[BRACKET_LO] = lo
    s[BRACKET_HI] = hi
    s[XATOL] = tol
    s[MAX_EVALUATIONS] = max_evaluations
    s[POINT] = lo + GOLDEN * (hi - lo)
    s[X_BEST] = s[POINT]
    s[F_BEST] = math.inf
    s[PHASE] = AWAIT_FIRST
    return True


@kernel(inline=True)
def brent_point(s):
    """The point to evaluate now; once the search is done, the best point (the set-point to hold)."""
    return s[POINT]


@kernel(inline=True)
def brent_done(s):
    """True once the search has converged, spent its budget, or was started with invalid arguments."""
    return s[PHASE] >= CONVERGED


@kernel(inline=True)
def brent_converged(s):
    """True if the search stopped on its tolerance (not on its budget)."""
    return s[PHASE] == CONVERGED


@kernel(inline=True)
def brent_best(s):
    """(x, f(x)): the point with the least reported value so far, and that value (+inf for NaN reports)."""
    return s[X_BEST], s[F_BEST]


@kernel(inline=True)
def brent_evaluations(s):
    """Number of values reported so far."""
    return int(s[EVALUATIONS])


@kernel(inline=True)
def _tolerance(s):
    """tol1 = RTOL |x| + t/3 at the current best point: the least spacing of evaluated points."""
    return RTOL * abs(s[X_BEST]) + s[XATOL] / 3.0


@kernel(inline=True)
def _take(s, fu):
    """Brent's update with the value fu at the trial point u: shrink [a, b], and re-rank x, w, v."""
    u = s[POINT]
    x = s[X_BEST]
    fx = s[F_BEST]
    if fu <= fx:
        # u is the new best: the side of x away from u cannot hold the minimum
        if u >= x:
            s[BRACKET_LO] = x
        else:
            s[BRACKET_HI] = x
        s[X_V] = s[X_W]
        s[F_V] = s[F_W]
        s[X_W] = x
        s[F_W] = fx
        s[X_BEST] = u
        s[F_BEST] = fu
        return
    # x stays the best: u becomes an end of the bracket, and w or v if it beats them (or they coincide with x
    # or each other, which would make the next parabola degenerate)
    if u < x:
        s[BRACKET_LO] = u
    else:
        s[BRACKET_HI] = u
    if fu <= s[F_W] or s[X_W] == x:
        s[X_V] = s[X_W]
        s[F_V] = s[F_W]
        s[X_W] = u
        s[F_W] = fu
    elif fu <= s[F_V] or s[X_V] == x or s[X_V] == s[X_W]:
        s[X_V] = u
        s[F_V] = fu


@kernel(inline=True)
def _next_point(s):
    """The body of Brent's loop up to its call of f: a parabolic step if acceptable, else a golden one."""
    a = s[BRACKET_LO]
    b = s[BRACKET_HI]
    x = s[X_BEST]
    fx = s[F_BEST]
    m = 0.5 * (a + b)
    tol1 = _tolerance(s)
    tol2 = 2.0 * tol1
    d = s[STEP]
    e = s[STEP_BEFORE]
    golden = True
    # a parabola only after steps larger than tol1: with smaller ones it would be ill-conditioned
    if abs(e) > tol1:
        w = s[X_W]
        v = s[X_V]
        # the minimum of the parabola through (x, fx), (w, fw), (v, fv) is x + p/q
        r = (x - w) * (fx - s[F_V])
        q = (x - v) * (fx - s[F_W])
        p = (x - v) * q - (x - w) * r
        q = 2.0 * (q - r)
        if q > 0.0:
            p = -p
        q = abs(q)
        e_old = e
        e = d
        # accept it if it moves by less than half the step before last (so that steps shrink at least
        # geometrically, else golden section is as fast) and stays inside (a, b); written without dividing
        if abs(p) < abs(0.5 * q * e_old) and p > q * (a - x) and p < q * (b - x):
            d = p / q
            u = x + d
            # f is never evaluated within tol2 of an end: step by tol1 towards the middle instead
            if (u - a) < tol2 or (b - u) < tol2:
                d = tol1 * _away_from_zero(m - x)
            golden = False
    if golden:
        # golden section of the larger of [a, x] and [x, b]
        e = (a - x) if x >= m else (b - x)
        d = GOLDEN * e
    s[STEP] = d
    s[STEP_BEFORE] = e
    # never closer than tol1 to x: the values of f there would not be told apart from round-off
    s[POINT] = x + _away_from_zero(d) * max(abs(d), tol1)


@kernel
def brent_report(s, fx):
    """Report the measured value f(brent_point(s)) and move the search to its next point, or to done.

    Ignored once the search is done. A NaN value counts as +inf (a failed experiment is the worst)."""
    phase = s[PHASE]
    if phase >= CONVERGED:
        return
    if math.isnan(fx):
        fx = math.inf
    if phase == AWAIT_FIRST:
        # x = w = v = the golden section point; no steps yet, so the first trial is a golden step
        x = s[POINT]
        s[X_BEST] = x
        s[F_BEST] = fx
        s[X_W] = x
        s[F_W] = fx
        s[X_V] = x
        s[F_V] = fx
        s[STEP] = 0.0
        s[STEP_BEFORE] = 0.0
        s[PHASE] = AWAIT_TRIAL
    else:
        _take(s, fx)
    s[EVALUATIONS] += 1.0
    # Brent's stopping test, max(x - a, b - x) <= 2 tol1, written as |x - m| <= 2 tol1 - (b - a)/2
    a = s[BRACKET_LO]
    b = s[BRACKET_HI]
    if abs(s[X_BEST] - 0.5 * (a + b)) <= 2.0 * _tolerance(s) - 0.5 * (b - a):
        s[PHASE] = CONVERGED
    elif s[EVALUATIONS] >= s[MAX_EVALUATIONS]:
        s[PHASE] = EXHAUSTED
    if s[PHASE] >= CONVERGED:
        s[POINT] = s[X_BEST]
        return
    _next_point(s)
