"""Online extremum search for a velocity set-point: Brent's minimization as a resumable state machine.

Kapadia, Tatlicioglu & Dawson (Sec. V) let a RISE velocity-tracking controller find the set-point
qd* that maximizes the user's power p = tau(qd) qd by Brent's method (golden section plus successive
parabolic interpolation; R. P. Brent, *Algorithms for Minimization without Derivatives*, 1973, ch. 5) on
f = -p. Every value of f is an experiment on the running machine: hold a set-point, let the tracking
settle, average the measured power. The optimizer cannot call f; the controller asks it for the next
set-point, runs the experiment for as long as it takes, reports the value and asks again. So the search is
a state machine (:class:`OnlineBrent`) whose state is one float64 array, stepped by the compiled kernels
of :mod:`smartgym.references.extremum_kernels`, which a compiled control loop can also call directly.

For the same function, interval and tolerance it evaluates the same points as scipy's
``minimize_scalar(method="bounded", options={"xatol": tol})``.
"""

from __future__ import annotations

import math

import numpy as np

from smartgym.references import extremum_kernels as k


class OnlineBrent:
    """Minimize f on [lo, hi] by Brent's method, one reported value at a time.

    ``tol`` is the absolute tolerance (scipy's ``xatol``); the search also stops after ``max_evaluations``
    values. Use::

        search = OnlineBrent(0.0, 30.0, 1e-3)
        while not search.done:
            search.report(-measured_power_at(search.point()))
        qd_star, best_value = search.best

    Once done, :meth:`point` is the best point, the set-point to hold. A NaN value (a failed experiment)
    counts as +inf."""

    def __init__(self, lo: float, hi: float, tol: float, max_evaluations: int = 100):
        lo, hi, tol = float(lo), float(hi), float(tol)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ValueError(f"need finite lo <= hi, got [{lo}, {hi}]")
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ValueError(f"need a finite tolerance >= 0, got {tol}")
        if int(max_evaluations) != max_evaluations or max_evaluations < 1:
            raise ValueError(f"need an integer max_evaluations >= 1, got {max_evaluations}")
        self.lo, self.hi, self.tol, self.max_evaluations = lo, hi, tol, int(max_evaluations)
        self.state = np.zeros(k.BRENT_STATE_SIZE)
        k.brent_start(self.state, lo, hi, tol, self.max_evaluations)
        self.evaluations: list[tuple[float, float]] = []  # (x, value as reported), in order

    def point(self) -> float:
        """The point to evaluate now (the best one once done)."""
        return float(k.brent_point(self.state))

    def report(self, fx: float) -> None:
        """Give the measured value at :meth:`point`; the search moves on to its next point or to done."""
        if self.done:
            raise RuntimeError("the search is done: nothing to report")
        x = self.point()
        fx = float(fx)
        self.evaluations.append((x, fx))
        # After an infinite (or NaN) value the parabola is inf - inf = NaN, which fails its acceptance test
        # and leaves a golden step, as intended: no warning for it (numpy scalars warn in pure-Python mode).
        with np.errstate(invalid="ignore", over="ignore"):
            k.brent_report(self.state, fx)

    @property
    def done(self) -> bool:
        """Converged, or the budget of evaluations is spent."""
        return bool(k.brent_done(self.state))

    @property
    def converged(self) -> bool:
        """Done on the tolerance, not on the budget of evaluations."""
        return bool(k.brent_converged(self.state))

    @property
    def best(self) -> tuple[float, float]:
        """(x, f(x)) with the least value reported so far (f = +inf for a NaN report; (x0, inf) before any)."""
        x, fx = k.brent_best(self.state)
        return float(x), float(fx)

    def __repr__(self) -> str:
        x, fx = self.best
        status = "converged" if self.converged else "done" if self.done else f"next {self.point():.6g}"
        n = len(self.evaluations)
        return f"OnlineBrent([{self.lo:g}, {self.hi:g}], {n} evaluations, best {x:.6g}: {fx:.6g}, {status})"
