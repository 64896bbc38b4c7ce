"""Robust (RISE) velocity tracking with an online extremum search (Kapadia, Tatlicioglu & Dawson, 2009).

:class:`RiseController` holds the design (gains ks and beta = beta1 + beta2 of eq. 18, the criterion's rho,
and the desired trajectory: a constant set-point or the online Brent search of Sec. V); the law is the
compiled kernel of :mod:`smartgym.families.rise.kernels`. It needs no model of the machine (J is unknown
to it) nor of the user (tau is measured): the scenario's machine and user are only the simulated truth.

What the guarantees cover (Sec. IV, Appendices I-II), and what they do not:

- Theorem 1 (tracking, qd -> qd_d) holds semi-globally (ks large enough for the initial error, eq. 46)
  when ``beta1 > zeta1 + zeta2`` (eq. 21), zeta1 and zeta2 bounding |N_d| and its derivative (eq. 17). Since
  ``e = qd - qd_d`` is a velocity error, J rdot holds the third derivative of q_d (eq. 7), which is the
  second of the desired velocity qd_d: ``N_d = -J qd_d''`` (eq. 13 at e = edot = 0, eq. 14). So zeta1 bounds
  ``J |qd_d''|`` and zeta2 ``J |qd_d'''|``. :meth:`RiseController.theorem1` evaluates them for the set-point
  filter and a given J.
- Theorem 2 (passivity, eq. 4) rests on ``tau >= 0`` (eq. 2), ``qd_d > 0`` and ``e in L1``: then
  ``int tau qd = int tau qd_d + int tau e >= -tau_max ||e||_1``. It covers a user who pushes forward, never
  one who brakes or pulls back: with tau < 0 the user can extract energy, and this controller, which
  cancels tau (eq. 8) and imposes qd_d, supplies it. The energy ledger shows both (docs/rise.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.controllers.base import Controller, LoopRecipe
from smartgym.families.rise import kernels as k
from smartgym.references.extremum_kernels import BRENT_STATE_SIZE, brent_point, brent_start


@dataclass(frozen=True)
class ExtremumSearch:
    """The online search of Sec. V: Brent's minimization of minus the measured objective over ``bracket``.

    Parameters (units): bracket (lo, hi) rad/s; settle_time s (after each new set-point, before measuring);
    average_time s (the measurement window); tolerance rad/s (Brent's absolute tolerance on the set-point);
    smoothing s (time constant of each of the four lags between the set-point and qd_d);
    max_evaluations (a cap on the experiments)."""

    bracket: tuple[float, float]
    settle_time: float = 20.0
    average_time: float = 5.0
    tolerance: float = 0.05
    smoothing: float = 1.5
    max_evaluations: int = 40
    method: str = "brent"


@dataclass(frozen=True)
class ConstantSetpoint:
    """A constant desired velocity (rad/s), reached through the same smoothing (s) as the search's."""

    value: float
    smoothing: float = 1.5


@dataclass(frozen=True)
class Theorem1Check:
    """Eq. 21 for the set-point filter: ``beta1 > zeta1 + zeta2`` with ``zeta1 = J max|qd_d''|`` and
    ``zeta2 = J max|qd_d'''|`` (eqs. 14, 17: ``N_d = -J qd_d''``, qd_d the desired velocity) over set-point
    steps of at most ``max_step`` rad/s."""

    inertia: float
    max_step: float
    zeta1: float
    zeta2: float
    beta: float

    @property
    def holds(self) -> bool:
        return self.beta > self.zeta1 + self.zeta2

    def as_dict(self) -> dict:
        return {
            "inertia_bound": self.inertia,
            "max_setpoint_step": self.max_step,
            "zeta1": self.zeta1,
            "zeta2": self.zeta2,
            "beta": self.beta,
            "holds": self.holds,
            "condition": "beta1 + beta2 > zeta1 + zeta2 (eq. 21 with beta2 > 0)",
        }


@dataclass(frozen=True)
class RiseController(Controller):
    """RISE design. Parameters (units): ks (1/s, eq. 18), beta (N m/s, beta1 + beta2 of eq. 18), rho (the
    criterion tau qd^rho), reference (:class:`ExtremumSearch` or :class:`ConstantSetpoint`)."""

    ks: float
    beta: float
    reference: ExtremumSearch | ConstantSetpoint
    rho: float = 1.0

    kind = "rise"
    output_columns = k.OWN_COLUMNS
    rhs = staticmethod(k.rise_rhs)
    law = staticmethod(k.rise_control)
    update = staticmethod(k.rise_update)
    loop_recipe = LoopRecipe(k.__name__, "rise_control", "rise_update")
    continuous_loop = staticmethod(k.rise_continuous)
    sampled_loop = staticmethod(k.rise_sampled)
    period = staticmethod(k.rise_period)

    @classmethod
    def design(cls, ks: float, beta: float, reference, rho: float = 1.0) -> RiseController:
        from smartgym.controllers.base import DesignError

        if not ks > 0.0:
            raise DesignError("controller.ks", f"must be > 0 (eq. 18), got {ks}")
        if not beta > 0.0:
            raise DesignError("controller.beta", f"must be > 0 (eq. 18: beta1 + beta2), got {beta}")
        if isinstance(reference, ExtremumSearch):
            lo, hi = reference.bracket
            if not 0.0 < lo < hi:
                raise DesignError(
                    "reference.bracket",
                    f"must be [lo, hi] with 0 < lo < hi (qd_d > 0 is what Theorem 2's passivity rests on), "
                    f"got [{lo:g}, {hi:g}]",
                )
            if not reference.tolerance > 0.0:
                raise DesignError("reference.tolerance", "must be > 0")
        elif not reference.value > 0.0:
            raise DesignError("reference.value", "must be > 0 (Theorem 2 needs qd_d > 0)")
        return cls(float(ks), float(beta), reference, float(rho))

    @property
    def omega(self) -> float:
        return 1.0 / self.reference.smoothing

    @property
    def searching(self) -> bool:
        return isinstance(self.reference, ExtremumSearch)

    def pack(self) -> np.ndarray:
        cp = np.zeros(k.HEADER)
        r = self.reference
        cp[[k.KIND, k.KS, k.BETA, k.RHO, k.OMEGA]] = [k.RISE, self.ks, self.beta, self.rho, self.omega]
        if self.searching:
            cp[[k.REF, k.SETTLE, k.AVERAGE, k.MAX_EVAL]] = [k.REF_SEARCH, r.settle_time, r.average_time,
                                                             r.max_evaluations]  # fmt: skip
        else:
            cp[k.REF] = k.REF_CONSTANT
        return cp

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        z = np.zeros(k.N_STATE)
        z[k.S_F1 : k.S_F4 + 1] = xdot0  # the filter at rest at the initial velocity: e(t0) = 0
        return z

    def state_names(self) -> tuple[str, ...]:
        """z: the integrals of e and sgn(e) of eq. 18, the set-point filter's four lags (the last is qd_d) and the
        integral of the measured objective (module docstring of :mod:`smartgym.families.rise.kernels`)."""
        return ("int_e", "int_sign_e", "filter_1", "filter_2", "filter_3", "v_desired", "int_objective")

    def initial_discrete_state(self) -> np.ndarray:
        n = self.reference.max_evaluations if self.searching else 0
        q = np.zeros(k.Q_LOG + 2 * n)
        if self.searching:
            r = self.reference
            brent = q[k.Q_BRENT : k.Q_BRENT + BRENT_STATE_SIZE]
            brent_start(brent, r.bracket[0], r.bracket[1], r.tolerance, r.max_evaluations)
            q[k.Q_SET] = brent_point(brent)
            q[k.Q_PHASE] = k.SETTLING
        else:
            q[k.Q_SET] = self.reference.value
            q[k.Q_PHASE] = k.DONE
        return q

    # -- what a run can be asked ---------------------------------------------------------------------------
    def theorem1(self, inertia: float, xdot0: float = 0.0) -> Theorem1Check:
        """Eq. 21 for a machine of inertia at most ``inertia`` (kg m^2), starting at ``xdot0``: the largest
        set-point step is from xdot0 to the far end of the bracket, or across it."""
        if self.searching:
            lo, hi = self.reference.bracket
            step = max(abs(hi - xdot0), abs(lo - xdot0), hi - lo)
        else:
            step = abs(self.reference.value - xdot0)
        d2, d3 = k.smoothing_derivative_bounds(self.omega)
        return Theorem1Check(float(inertia), float(step), inertia * step * d2, inertia * step * d3, self.beta)

    def memory_items(self) -> list[tuple[float, str, str, str]]:
        """What the design allocates that grows with its settings, for the run's budget (:mod:`smartgym.build`):
        (bytes, key, what, fix) of the search's log, two values per experiment."""
        if not self.searching:
            return []
        n = int(self.reference.max_evaluations)
        return [(2.0 * n * 8.0, "reference.max_evaluations", f"the log of {n:g} experiments",
                 "give fewer max_evaluations")]  # fmt: skip

    def evaluations(self, q: np.ndarray) -> list[dict]:
        """The experiments of the search so far, from the discrete state: each set-point and its measured
        average objective."""
        n = int(q[k.Q_NEVAL])
        log = q[k.Q_LOG : k.Q_LOG + 2 * n].reshape(n, 2)
        return [{"setpoint": float(s), "average_objective": float(p)} for s, p in log]

    def final_setpoint(self, q: np.ndarray) -> float:
        return float(q[k.Q_SET])

    def search_done(self, q: np.ndarray) -> bool:
        return bool(q[k.Q_PHASE] == k.DONE)


__all__ = ["ConstantSetpoint", "ExtremumSearch", "RiseController", "Theorem1Check"]
