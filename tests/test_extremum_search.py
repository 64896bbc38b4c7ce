"""Online Brent minimization (Brent 1973 ch. 5; Kapadia, Tatlicioglu & Dawson Sec. V) as a state machine.

Every reference value names its source: scipy's ``minimize_scalar(method="bounded")`` as the oracle (its
calls of f recorded by a wrapper; the state machine is meant to evaluate the same points), an analytic
minimizer derived in the test's docstring, or Brent's accuracy guarantee quoted in the test.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from smartgym._jit import kernel
from smartgym.references import extremum_kernels as ek
from smartgym.references.extremum_search import OnlineBrent

RTOL = math.sqrt(2.2e-16)  # scipy's relative tolerance in _minimize_scalar_bounded


def scipy_points(f, lo, hi, tol, maxiter=500):
    """The points scipy's bounded Brent evaluates, in order, and its result."""
    calls = []

    def recorded(x):
        calls.append(float(x))
        return f(float(x))

    with np.errstate(all="ignore"):  # inf - inf in its parabola for the infinite values of some tests
        res = minimize_scalar(recorded, bounds=(lo, hi), method="bounded", options={"xatol": tol, "maxiter": maxiter})
    return calls, res


def online_points(f, lo, hi, tol, max_evaluations=500):
    """Drive the state machine the way the controller does: ask, measure, report."""
    search = OnlineBrent(lo, hi, tol, max_evaluations)
    while not search.done:
        search.report(f(search.point()))
    return [x for x, _ in search.evaluations], search


def replay(values):
    """A "function" whose k-th call returns values[k] (cyclically), wherever it is called."""
    calls = itertools.count()
    return lambda _x: values[next(calls) % len(values)]


def hill_power(a, b):
    """Minus the power of an exponential Hill user tau = b exp(-a qd), at velocity qd."""
    return lambda qd: -b * qd * math.exp(-a * qd)


# (name, f, lo, hi, tol)
STATIC_CASES = [
    ("quadratic inside", lambda x: (x - 0.3) ** 2, 0.0, 1.0, 1e-5),
    ("quadratic inside, tight tol", lambda x: 3.0 * (x - 0.712345) ** 2 + 1.0, -2.0, 5.0, 1e-10),
    ("quadratic at the upper end", lambda x: (x - 2.0) ** 2, 0.0, 1.0, 1e-5),
    ("quadratic at the lower end", lambda x: (x + 1.0) ** 2, 0.0, 1.0, 1e-8),
    ("abs kink", lambda x: abs(x - 0.37), -1.0, 2.0, 1e-8),
    ("abs kink, loose tol", lambda x: abs(x - 1.234), 0.0, 10.0, 1e-3),
    ("Kapadia Hill user a=0.1 b=16", hill_power(0.1, 16.0), 0.0, 30.0, 1e-6),
    ("Hill user a=0.25 b=3", hill_power(0.25, 3.0), 0.5, 20.0, 1e-4),
    ("Hill user, max at the upper end", hill_power(0.1, 16.0), 0.0, 6.0, 1e-6),
    ("constant (ties everywhere)", lambda x: 1.0, -3.0, 3.0, 1e-6),
    ("quartic, flat minimum", lambda x: (x - 0.4) ** 4, 0.0, 1.0, 1e-6),
    ("degenerate interval", lambda x: x * x, 2.0, 2.0, 1e-6),
]


@pytest.mark.parametrize(("name", "f", "lo", "hi", "tol"), STATIC_CASES, ids=[c[0] for c in STATIC_CASES])
def test_same_points_as_scipy(name, f, lo, hi, tol):
    """Oracle: scipy's minimize_scalar(method="bounded", options={"xatol": tol}) evaluates the same points
    (to 1e-12; the arithmetic is the same, so in practice bit for bit) and returns the same x."""
    expected, res = scipy_points(f, lo, hi, tol)
    got, search = online_points(f, lo, hi, tol)
    assert len(got) == len(expected) == res.nfev
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)
    assert search.converged and res.status == 0
    assert search.best[0] == pytest.approx(res.x, abs=1e-12)
    assert search.best[1] == pytest.approx(res.fun, abs=1e-12)
    assert search.point() == search.best[0]  # the set-point to hold once done


@pytest.mark.parametrize(("a", "b", "lo", "hi", "tol"), [(0.1, 16.0, 0.0, 30.0, 1e-6), (0.25, 3.0, 0.5, 20.0, 1e-4)])
def test_hill_user_power_maximum(a, b, lo, hi, tol):
    """Analytic: p(qd) = b qd exp(-a qd) has p' = b exp(-a qd) (1 - a qd), zero only at qd* = 1/a, a maximum
    (Kapadia et al. Sec. VI: 10 rad/s for a = 0.1). Bound: Brent's guarantee, error < 3 RTOL |x| + tol."""
    _, search = online_points(hill_power(a, b), lo, hi, tol)
    x, fx = search.best
    assert abs(x - 1.0 / a) < 3 * RTOL * abs(x) + tol
    assert fx == pytest.approx(-b / (a * math.e), rel=1e-12)


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_budget_matches_scipy_maxiter(n):
    """Oracle: scipy with maxiter = n (n >= 2) stops after n evaluations with status 1, at the same points."""
    f = hill_power(0.1, 16.0)
    expected, res = scipy_points(f, 0.0, 30.0, 1e-9, maxiter=n)
    got, search = online_points(f, 0.0, 30.0, 1e-9, n)
    assert res.status == 1 and len(expected) == len(got) == n
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)
    assert search.done and not search.converged
    assert search.best[0] == pytest.approx(res.x, abs=1e-12)


def test_budget_of_one():
    """A budget of one evaluation is kept (scipy's maxiter=1 would evaluate a second point): the only point
    is the golden section point lo + (3 - sqrt 5)/2 (hi - lo)."""
    search = OnlineBrent(0.0, 30.0, 1e-6, max_evaluations=1)
    x0 = search.point()
    assert x0 == pytest.approx(30.0 * (3 - math.sqrt(5)) / 2, abs=1e-12)
    search.report(1.0)
    assert search.done and not search.converged and search.best == (x0, 1.0)


def test_nan_counts_as_worst():
    """Oracle: scipy on the same values with every NaN replaced by +inf (the documented meaning of a failed
    experiment)."""

    def f(x):
        return math.nan if 0.5 < x < 0.7 else (x - 0.6) ** 2

    def f_inf(x):
        v = f(x)
        return math.inf if math.isnan(v) else v

    expected, _ = scipy_points(f_inf, 0.0, 2.0, 1e-6)
    got, search = online_points(f, 0.0, 2.0, 1e-6)
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)
    assert search.converged and math.isfinite(search.best[1])
    assert any(math.isnan(fx) for _, fx in search.evaluations)  # reported as measured


def test_errors_and_invalid_starts():
    with pytest.raises(ValueError):
        OnlineBrent(1.0, 0.0, 1e-6)
    with pytest.raises(ValueError):
        OnlineBrent(0.0, math.inf, 1e-6)
    with pytest.raises(ValueError):
        OnlineBrent(0.0, 1.0, -1e-6)
    with pytest.raises(ValueError):
        OnlineBrent(0.0, 1.0, 1e-6, max_evaluations=0)
    search = OnlineBrent(0.0, 1.0, 0.5)
    while not search.done:
        search.report(0.0)
    with pytest.raises(RuntimeError):
        search.report(0.0)
    # the kernel itself refuses invalid arguments by a done, NaN-point state (a compiled caller cannot catch)
    s = np.zeros(ek.BRENT_STATE_SIZE)
    for args in [(1.0, 0.0, 1e-6, 10), (math.nan, 1.0, 1e-6, 10), (0.0, 1.0, math.nan, 10), (0.0, 1.0, 1e-6, 0)]:
        assert not ek.brent_start(s, *args)
        assert ek.brent_done(s) and math.isnan(ek.brent_point(s))
        ek.brent_report(s, 1.0)  # ignored
        assert ek.brent_evaluations(s) == 0


def test_state_layout():
    slots = [ek.BRACKET_LO, ek.BRACKET_HI, ek.X_BEST, ek.F_BEST, ek.X_W, ek.F_W, ek.X_V, ek.F_V, ek.STEP]
    slots += [ek.STEP_BEFORE, ek.POINT, ek.XATOL, ek.EVALUATIONS, ek.MAX_EVALUATIONS, ek.PHASE]
    assert sorted(slots) == list(range(ek.BRENT_STATE_SIZE))


@kernel(cache=False)
def _search_hill_user(s, a, b, lo, hi, tol, n):
    """The whole search inside one compiled function, as a compiled control loop would run it."""
    ek.brent_start(s, lo, hi, tol, n)
    while not ek.brent_done(s):
        qd = ek.brent_point(s)
        ek.brent_report(s, -b * qd * math.exp(-a * qd))
    x, fx = ek.brent_best(s)
    return x, fx, ek.brent_evaluations(s)


def test_kernels_run_inside_a_compiled_loop():
    """Oracle: the Python wrapper on the same problem (so, by test_same_points_as_scipy, scipy)."""
    s = np.zeros(ek.BRENT_STATE_SIZE)
    x, fx, n = _search_hill_user(s, 0.1, 16.0, 0.0, 30.0, 1e-6, 100)
    _, search = online_points(hill_power(0.1, 16.0), 0.0, 30.0, 1e-6, 100)
    assert (x, fx) == search.best and n == len(search.evaluations)


# -- properties ---------------------------------------------------------------------------------------------
@given(
    lo=st.floats(-50.0, 50.0),
    width=st.floats(1e-6, 100.0),
    where=st.floats(-0.5, 1.5),
    curvature=st.floats(1e-3, 1e3),
    tol=st.floats(1e-9, 1e-1),
)
def test_quadratic_minimizer_within_tolerance(lo, width, where, curvature, tol):
    """Analytic: c (x - m)^2 on [lo, hi] (c > 0) is unimodal with minimizer clip(m, lo, hi). Bound: Brent's
    guarantee for a unimodal f, error < 3 RTOL |x| + tol (scipy's t/3 in tol1 = RTOL |x| + t/3; Brent ch. 5)."""
    hi = lo + width
    m = lo + where * width
    _, search = online_points(lambda x: curvature * (x - m) ** 2, lo, hi, tol)
    x, _ = search.best
    assert search.converged
    assert abs(x - min(max(m, lo), hi)) < 3 * RTOL * abs(x) + tol


# values a measurement could report: finite, tied, overflowing, infinite, failed
REPORTED = st.one_of(
    st.floats(-1e6, 1e6),
    st.sampled_from([0.0, 1.0, -1.0]),
    st.sampled_from([1e300, -1e300, math.inf, -math.inf, math.nan]),
)
WIDTHS = st.one_of(st.floats(1e-3, 1e3), st.sampled_from([0.0, 5e-324, 1e-300, 1e-12, 1e-8]))


@given(
    lo=st.floats(-1e6, 1e6),
    width=WIDTHS,
    tol=st.one_of(st.floats(1e-12, 1.0), st.just(0.0)),
    values=st.lists(REPORTED, min_size=1, max_size=60),
)
def test_never_asks_outside_the_interval(lo, width, tol, values):
    """Whatever is reported (any order, ties, infinities, NaN), every point asked for is in [lo, hi]."""
    hi = lo + width
    search = OnlineBrent(lo, hi, tol, max_evaluations=80)
    i = 0
    while not search.done:
        assert lo <= search.point() <= hi
        search.report(values[i % len(values)])
        i += 1
    assert lo <= search.point() <= hi and len(search.evaluations) <= 80


@given(
    lo=st.floats(-100.0, 100.0),
    width=st.floats(1e-4, 100.0),
    tol=st.floats(1e-10, 1e-1),
    values=st.lists(st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0.0, 1.0, math.inf])), min_size=1, max_size=40),
    budget=st.integers(2, 60),
)
def test_same_points_as_scipy_for_any_values(lo, width, tol, values, budget):
    """Oracle: scipy's bounded Brent fed the same values in the same order (value k at its k-th call), even
    for values of no unimodal function: the step logic is the same, branch for branch."""
    hi = lo + width
    expected, res = scipy_points(replay(values), lo, hi, tol, maxiter=budget)
    got, search = online_points(replay(values), lo, hi, tol, budget)
    assert len(got) == len(expected)
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)
    assert search.best[0] == res.x
