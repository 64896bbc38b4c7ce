"""Self-optimizing control (Li & Horowitz 1997, Part II): identify the user, find the optimal exercise,
make it happen, stay passive.

:class:`SelfOptimizingController` is the design: the adaptive dynamic damping controller of Sec. III
(force observer eqs. 11-12, certainty equivalence eq. 20, PAA eqs. 21-23 with projection) and the reference
generator of Sec. IV (training field eqs. 28-30, excitation supervisor with the optimality error eqs.
32-34 and the deterministic (eq. 35) or stochastic (eq. 36) rule), started cold or from a :class:`Prior` (a warm
start from an earlier session's estimate and information). The continuous part is the compiled
law of :mod:`smartgym.families.self_optimizing.kernels`; the supervisor's transitions at the times
T_k are this module's :meth:`SelfOptimizingController.on_event`, which the engine calls between chunks
of the compiled loop. It never reads the simulated user.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from smartgym.circle.basis import PeriodicBasis
from smartgym.controllers.base import Controller, DesignError, LoopRecipe
from smartgym.families.self_optimizing import kernels as k
from smartgym.machines import RotaryMachine

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Bounds:
    """Assumption 1 of Part II: ``a(x) >= a_min`` (N m), ``b_min <= b(x) <= b_max`` (N m s/rad).

    ``narrowing`` (a fraction in [0, 1), 0 = off): after each training phase the supervisor narrows the bounds
    around the identified surface a*, b* (the snapshot theta*_k of Sec. IV-B item 2) for the control phase that
    follows: ``a_hat(x) >= a*(x) - delta_a`` and ``|b_hat(x) - b*(x)| <= delta_b``, with ``delta_a = narrowing
    min a*``, ``delta_b = narrowing min b*``, cut so that the narrowed set lies inside the wide one. Theorem 1's
    band is recomputed from the narrowed bounds, pointwise (Assumption 1 allows bounds that are functions of x):
    ``V_d(x) < (a*(x) - delta_a - F_min)/(b*(x) + delta_b)``, about ``(1 - 2 narrowing) a*/b*`` when F_min is
    small, which holds ``V* = rho/(rho+1) a*/b*`` for rho = 1 up to a narrowing of about 0.2. So wide bounds
    that cover a tired user (a low a_min) no longer cap the optimal field below V*. What it guarantees is in
    :meth:`SelfOptimizingController.on_event` and docs/self-optimizing.md."""

    a_min: float
    b_min: float
    b_max: float
    narrowing: float = 0.0


@dataclass(frozen=True)
class Adaptation:
    """Observer rate lambda (1/s, eq. 11), forgetting factor lambda_f (1/s, eqs. 22-23), gain mu (eq. 21)."""

    observer_rate: float = 20.0
    forgetting: float = 0.05
    gain: float = 1.0


@dataclass(frozen=True)
class Training:
    """The training field of eqs. 28-30: V_high > V_low > 0 (rad/s), n turns per level, filter rate
    lambda_L (1/s, eq. 29, 'lambda_L >> 0')."""

    v_high: float = 6.0
    v_low: float = 2.5
    turns: float = 3.0
    filter_rate: float = 5.0

    @property
    def t1(self) -> float:
        """T1 > 2 n pi / V_high (eq. 30), with 5% to spare."""
        return 1.05 * TWO_PI * self.turns / self.v_high

    @property
    def t2(self) -> float:
        return 1.05 * TWO_PI * self.turns / self.v_low

    @property
    def t_max(self) -> float:
        """T_max = T1 + T2 of Proposition 1."""
        return self.t1 + self.t2


@dataclass(frozen=True)
class Supervisor:
    """The excitation supervisor of Sec. IV-B/C.

    ``rule``: "deterministic" (eq. 35: control iff e_opt <= threshold) or "stochastic" (eq. 36: control
    iff zeta_k > w(e_opt), zeta_k uniform on [0, 1] from ``seed``, with w(e) = 1 - exp(-e / threshold));
    ``gamma1`` weighs g1 in e_opt (eq. 32); ``spline_time`` is T_sp (s), the blend between fields;
    ``dwell_turns`` sets T_dwell, the time of that many turns at the commanded optimal field."""

    rule: str = "stochastic"
    threshold: float = 1.0
    gamma1: float = 0.5
    seed: int = 0
    spline_time: float = 1.0
    dwell_turns: float = 3.0

    def w(self, e: float) -> float:
        return 1.0 - math.exp(-e / self.threshold)


@dataclass(frozen=True)
class Prior:
    """A warm start (``controller.prior``): what an earlier session identified, as the initial state of the PAA.

    ``theta`` (2N) is theta_hat at the end of that session and ``information`` (2N x 2N) its PAA's P (eq. 22,
    ``Pdot = -lambda_f P + rho rho^T``, so that ``d = P Theta``, eq. 24). Between sessions no data come in and the
    person changes: eq. 22 with rho = 0 over the gap, at a rate of its own (a person drifts over days, not at the
    within-session lambda_f), gives ``P(0) = discount information`` with ``discount = exp(-ln 2 age/half_life)``
    (:func:`discount`): the prior counts as ``discount`` times the data it was built from. The session starts
    from ``theta_hat(0) = Proj[theta]`` (the bounds of Assumption 1 hold at t = 0) and ``d(0) = P(0) theta_hat(0)``
    (eq. 24 holds for the prior), so that eq. 21 starts at rest on the prior and the session's data move it in
    proportion to their information against the prior's.

    ``confirm_turns`` and ``tolerance``: the supervisor's informed start (:meth:`SelfOptimizingController.
    on_event`)."""

    theta: np.ndarray
    information: np.ndarray
    discount: float
    confirm_turns: float = 1.0
    tolerance: float = 0.05


def discount(age: float, half_life: float) -> float:
    """The prior's weight ``2^(-age/half_life)`` (eq. 22 without data over the gap, at the rate ln 2/half_life)."""
    return 2.0 ** (-float(age) / float(half_life))


#: the kernel modules named in SelfOptimizingController.compile_ahead
K, CB = k.__name__, "smartgym.circle.basis_kernels"


@dataclass(frozen=True)
class SelfOptimizingController(Controller):
    """The self-optimizing controller of Part II. Build with :meth:`design` (checks Theorem 1's band)."""

    machine: RotaryMachine
    basis: PeriodicBasis
    bounds: Bounds
    adaptation: Adaptation
    training: Training
    supervisor: Supervisor
    rho: float
    flywheel_inertia: float
    energy: float
    gamma: float
    f_min: float
    theta0: np.ndarray = field(compare=False)
    #: the warm start's prior (None: a first session, from the middle of the bounds)
    prior: Prior | None = field(default=None, compare=False)

    kind = "self_optimizing"
    rhs = staticmethod(k.self_optimizing_rhs)
    law = staticmethod(k.self_optimizing_control)
    update = staticmethod(k.self_optimizing_update)
    loop_recipe = LoopRecipe(
        k.__name__,
        "self_optimizing_control",
        "self_optimizing_update",
        applied="self_optimizing_applied",
        stage_law="self_optimizing_stage_control",
        advance="self_optimizing_advance",
        n_rk="self_optimizing_n_rk",
    )
    continuous_loop = staticmethod(k.self_optimizing_continuous)
    sampled_loop = staticmethod(k.self_optimizing_sampled)
    period = staticmethod(k.self_optimizing_period)
    #: the continuous loop's first compilation (90 s of one core) on two cores (smartgym._ahead). Its critical path
    #: is the NNLS, which the projection calls, which the law's right-hand side calls, which the loop calls (the
    #: restore of the update calls the NNLS too). In the background: the NNLS, the projection's two entry points,
    #: then the kernels the summary and the figures call after the run. Here, meanwhile: the step's other callees,
    #: the update's gap and the right-hand side's small callees, then the restore and the update (once the NNLS is
    #: in the cache), then the right-hand side (once the projection is), then the loop. The signatures are the
    #: loop's (tests/test_ahead.py checks them against a run's)
    compile_ahead = {
        "continuous": (
            (
                f"{K}:self_optimizing_advance(f8[::1], f8[::1], i8, f8[::1], f8)",
                "smartgym.engine.closed_loop:_record(f8[::1, :], i8, f8, f8[::1], f8, f8, f8[::1], f8[::1], f8[::1])",
                "smartgym.users.kernels:user_time_part(f8[::1], f8)",
                f"{K}:optimality_gap(f8[::1], f8[::1], f8[::1], i8, f8[::1], i8)",
                "smartgym.users.hill.kernels:hill_force(f8[::1], i8, UniTuple(f8, 3), f8)",
                f"{K}:reference_field(f8[::1], f8[::1], f8, UniTuple(f8, 3), f8[::1], i8, f8, f8, f8, f8)",
                f"{K}:stage_information(f8[::1], f8[::1], f8[::1], i8, i8, i8, i8, i8, f8, f8, f8[::1], i8, i8, f8)",
                "smartgym.machines.kernels:saturate_torque(f8[::1], f8)",
                f"{CB}:_restore_bounds(f8[::1], i8, f8[::1], i8, f8, f8, f8[::1], i8, i8)",
                f"{K}:self_optimizing_update(f8[::1], f8[::1], f8, f8[::1], i8, f8[::1], f8, f8)",
                f"{K}:self_optimizing_stage_rhs(i8, f8, f8, f8, f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], "
                "f8[::1], f8[::1], b1)",
            ),
            (
                f"{CB}:_facet_nnls(f8[::1], i8, f8[::1], i8, f8[::1], i8, b1, f8, i8)",
                f"{CB}:project_update(f8[::1], i8, f8[::1], i8, f8[::1], i8, f8, f8, f8[::1], i8, i8)",
                f"{CB}:_project_update_staged(f8[::1], i8, f8[::1], i8, f8[::1], i8, f8, f8, f8[::1], i8, i8, i8, i8)",
                f"{K}:commanded_gain(f8[::1], f8[::1], i8, f8, f8)",
                f"{K}:cache_commanded_grid(f8[::1], f8[::1])",
                f"{CB}:basis_combination_many(f8[::1], i8, f8[::1], f8[::1], i8, f8[::1], f8[::1])",
                "smartgym.references.kernels:reference_eval_many(f8[::1], i8, f8, f8[::1], f8[:, ::1])",
                "smartgym.users.hill.kernels:hill_force_many(f8[::1], i8, f8[::1], f8[::1], f8[::1])",
            ),
        )
    }

    # -- design ------------------------------------------------------------------------------------
    @classmethod
    def design(
        cls,
        machine: RotaryMachine,
        basis: PeriodicBasis,
        bounds: Bounds,
        adaptation: Adaptation = Adaptation(),
        training: Training = Training(),
        supervisor: Supervisor = Supervisor(),
        rho: float = 1.0,
        flywheel_inertia: float = 1.0,
        energy: float | None = None,
        gamma: float = 1.0,
        energy_margin: float = 0.25,
        f_min: float | None = None,
        prior: Prior | None = None,
    ) -> SelfOptimizingController:
        """Check Theorem 1's condition ``V_min < V_d < (a_min - F_min)/b_max`` for every field the reference
        generator can command (the training levels, and the optimal-field estimates, whose gain is lowered
        at a transition if they would leave the band), and choose Ebar above ``max 1/2 M V_d^2``."""
        if not training.v_high > training.v_low > 0:
            raise DesignError("controller.training.v_low", "need v_high > v_low > 0 (eq. 28)")
        if not 0.0 <= bounds.narrowing < 1.0:
            raise DesignError(
                "controller.bounds.narrowing",
                f"must be a fraction in [0, 1) (0 = off), not {bounds.narrowing:g}; e.g. 0.1",
            )
        if f_min is None:
            f_min = 0.05 * bounds.a_min
        v_band = (bounds.a_min - f_min) / bounds.b_max
        if not training.v_high < v_band:
            raise DesignError(
                "controller.training.v_high",
                f"Theorem 1 needs V_d < (a_min - F_min)/b_max = {v_band:.4g} rad/s (F_min = {f_min:.3g} N m), "
                f"but v_high = {training.v_high:g}; lower v_high, lower b_max or raise a_min",
            )
        x = np.linspace(0.0, TWO_PI, 512, endpoint=False)
        with np.errstate(over="ignore"):  # an overflow is refused below (v_band * v_band: inf, not OverflowError)
            kinetic_max = float(np.max(0.5 * machine.inertia(x) * v_band * v_band))
        if not math.isfinite(kinetic_max):
            raise DesignError(
                "controller.bounds",
                f"max 1/2 M V^2 over Theorem 1's velocity band V < {v_band:.4g} rad/s overflows; give bounds "
                "a_min, b_max and an inertia of a physical size",
            )
        if energy is None:
            energy = (1.0 + energy_margin) * kinetic_max
            if not math.isfinite(energy):
                raise DesignError(
                    "controller.energy_margin",
                    f"(1 + energy_margin) max 1/2 M V^2 overflows (energy_margin = {energy_margin:.4g}); "
                    "give a margin of a moderate size, e.g. 0.25",
                )
        elif energy <= kinetic_max:
            raise DesignError(
                "controller.energy",
                f"Ebar = {energy:.4g} J must exceed max 1/2 M V^2 = {kinetic_max:.4g} J over Theorem 1's velocity "
                "band (Part I eqs. 13-14); omit it to choose it automatically",
            )
        # Start in the middle of the bounds: a_hat = 1.5 a_min, b_hat = (b_min + b_max)/2, uniform in x.
        theta_a = basis.fit(x, np.full_like(x, 1.5 * bounds.a_min))
        theta_b = basis.fit(x, np.full_like(x, 0.5 * (bounds.b_min + bounds.b_max)))
        theta0 = np.concatenate([theta_a, theta_b])
        if prior is not None:
            # a warm start from the prior, projected: Assumption 1's bounds hold on theta_hat(0) as at every t
            nb = basis.size
            theta_a, _ = basis.restore(prior.theta[:nb], bounds.a_min)
            theta_b, _ = basis.restore(prior.theta[nb:], bounds.b_min, bounds.b_max)
            theta0 = np.concatenate([theta_a, theta_b])
        return cls(
            machine,
            basis,
            bounds,
            adaptation,
            training,
            supervisor,
            float(rho),
            float(flywheel_inertia),
            float(energy),
            float(gamma),
            float(f_min),
            theta0,
            prior,
        )

    # -- what the engine needs ---------------------------------------------------------------------
    @property
    def n_params(self) -> int:
        return 2 * self.basis.size

    @property
    def output_columns(self) -> tuple[str, ...]:
        own = ("flywheel_velocity", "error_norm", "e1", "observed_force", "a_hat_here", "b_hat_here", "mode")
        own += ("g1", "g2", "e_opt")  # the supervisor's last optimality error (eqs. 32-34), held between T_k
        return own + tuple(f"theta_{i}" for i in range(self.n_params))

    @property
    def scratch_size(self) -> int:
        return int(k.scratch_size(self._packed))

    @property
    def v_band(self) -> float:
        return (self.bounds.a_min - self.f_min) / self.bounds.b_max

    @property
    def kinetic_max(self) -> float:
        """max_x 1/2 M(x) V^2 over Theorem 1's band V < v_band (J): what Ebar must exceed (Part I eqs. 13-14)."""
        x = np.linspace(0.0, TWO_PI, 512, endpoint=False)
        return float(np.max(0.5 * self.machine.inertia(x) * self.v_band * self.v_band))

    def pack(self) -> np.ndarray:
        basis = self.basis.pack()
        mach = self.machine.pack()
        bo = k.HEADER
        mo = bo + len(basis)
        t, a, b = self.training, self.adaptation, self.bounds
        hdr = np.zeros(k.HEADER)
        hdr[[k.KIND, k.M2_, k.EBAR, k.GAMMA, k.NB]] = [k.SELF_OPTIMIZING, self.flywheel_inertia, self.energy,
                                                       self.gamma, self.basis.size]  # fmt: skip
        hdr[[k.LAM_OBS, k.LAM_F, k.MU, k.A_MIN, k.B_MIN, k.B_MAX, k.RHO]] = [
            a.observer_rate, a.forgetting, a.gain, b.a_min, b.b_min, b.b_max, self.rho
        ]  # fmt: skip
        go = mo + len(mach)
        xg = TWO_PI * np.arange(k.G1_GRID) / k.G1_GRID
        # per g1 grid point: angle(x_j), then the basis's harmonics there (k.fill_grid_harmonics)
        grid = np.column_stack([xg, np.cos(xg), np.sin(xg), np.zeros((k.G1_GRID, self.basis.size))]).ravel()
        hdr[[k.BASIS_O, k.MACH_O, k.INV2E, k.GRID_O]] = [bo, mo, 0.5 / self.energy, go]
        hdr[[k.LAM_L, k.V_HIGH, k.V_LOW, k.T1, k.T2, k.V_BAND, k.NARROW, k.F_MIN]] = [
            t.filter_rate,
            t.v_high,
            t.v_low,
            t.t1,
            t.t2,
            self.v_band,
            b.narrowing,
            self.f_min,
        ]
        packed = np.concatenate([hdr, basis, mach, grid])
        k.fill_grid_harmonics(packed)
        return packed

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        n = self.n_params
        z = np.zeros(int(k.state_size(n)))
        rho, p, d, th, lw = k.state_offsets(n)
        m0 = float(self.machine.inertia(x0))
        V0 = self.training.v_high
        z[k.S_V2] = math.sqrt(max(2.0 * self.energy - m0 * V0 * V0, 0.0) / self.flywheel_inertia)
        z[k.S_W] = self.adaptation.observer_rate * m0 * xdot0  # F_f(0) = 0: the observer filter at rest
        z[th : th + n] = self.theta0
        z[lw] = 1.0  # the training field starts at V_high
        if self.prior is not None:
            p0 = self.prior.discount * np.asarray(self.prior.information, dtype=float)
            z[p : p + n * n] = p0.ravel()
            z[d : d + n] = p0 @ self.theta0  # d = P Theta (eq. 24) for the prior
        return z

    def state_names(self) -> tuple[str, ...]:
        """z (:func:`~smartgym.families.self_optimizing.kernels.state_offsets`): v2, the observer's w, the
        filtered regressor rho, d, the estimates theta, the training weights L1, L2, then P row by row."""
        n = self.n_params
        r = range(n)
        return ("flywheel_velocity", "observer_w", *(f"rho_{i}" for i in r), *(f"d_{i}" for i in r),
                *(f"theta_{i}" for i in r), "L1", "L2", *(f"P_{i}_{j}" for i in r for j in r))  # fmt: skip

    def initial_discrete_state(self) -> np.ndarray:
        """q_0 = train at T_0 = 0 (Sec. IV-B); the first transition at T_1 = T_max."""
        q = np.zeros(k.Q_HEADER + 2 * self.n_params + k.G1_GRID)
        q[k.Q_MODE] = q[k.Q_PREV] = k.TRAIN
        q[k.Q_NEXT] = self.training.t_max
        q[k.Q_NTRAIN] = 1
        q[k.Q_PRIOR_KEPT] = k.PRIOR_UNJUDGED
        if self.prior is not None:
            # the confirmation: eqs. 28-30 with n = confirm_turns, V_high first (the square wave's origin moved so
            # that its first level lasts confirm_turns turns, not n)
            t1, t2 = self.training.t1, self.training.t2
            share = self.prior.confirm_turns / self.training.turns
            q[k.Q_TRAIN0] = t1 * share - t1
            q[k.Q_NEXT] = (t1 + t2) * share
        return q

    def prior_disagreement(self, t: float, y: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """How far the prior lies from what this session's data alone say, at time t: (the larger relative RMS
        difference over the circle of a and b, the data's P, the data's d).

        Eqs. 22-23 are linear in their data, so the state splits exactly into the prior's decayed share and the
        session's: ``P(t) = exp(-lambda_f t) P(0) + D(t)``, ``d(t) = exp(-lambda_f t) d(0) + d_D(t)``, and eq. 24
        holds for the session's part alone, ``d_D = D Theta``: once the training field has excited every angle at
        two velocities, D is invertible and ``D^-1 d_D`` is the session's own least-squares estimate, however
        strong the prior."""
        from smartgym.engine.plant import N_PLANT

        n, nb = self.n_params, self.basis.size
        _, p, d, _, _ = (N_PLANT + i for i in k.state_offsets(n))
        share = math.exp(-self.adaptation.forgetting * t) * self.prior.discount
        p0 = share * np.asarray(self.prior.information, dtype=float)
        big_d = y[p : p + n * n].reshape(n, n) - p0
        d_d = y[d : d + n] - p0 @ self.theta0
        data = np.linalg.lstsq(big_d, d_d, rcond=1e-12)[0]
        worst = 0.0
        for block in (slice(0, nb), slice(nb, n)):
            mine = self.basis.function(self.theta0[block])(self._grid)
            theirs = self.basis.function(data[block])(self._grid)
            rms = math.sqrt(float(np.mean(theirs**2)))
            worst = max(worst, math.sqrt(float(np.mean((mine - theirs) ** 2))) / rms if rms > 0 else math.inf)
        return worst, big_d, d_d

    def next_event(self, q: np.ndarray) -> float:
        return float(q[k.Q_NEXT])

    def on_event(self, t: float, y: np.ndarray, q: np.ndarray, measured: tuple[float, float]) -> None:
        """The transition at T_k (Sec. IV-B items 1-5 and IV-C).

        The informed start (a warm start, :class:`Prior`). A first session trains for a whole T_max before its
        first decision because eq. 33 needs P invertible: from P(0) = 0, only the excitation of eqs. 28-30 over
        T_max (Proposition 1) makes it so, and until then the supervisor knows nothing. With a prior, P(0) is the
        discounted information of the last session, positive definite, so eq. 33 is defined from t = 0 and the
        estimate is already the user's, if the user is still who they were. What the supervisor does not know is
        that "if": so the first phase is a *confirmation*, the training field of eqs. 28-30 with n =
        ``confirm_turns`` turns per level (every angle seen at two velocities: enough for the session's own
        information D to be invertible, :meth:`prior_disagreement`), and at its end (T_1, k = 0) the prior is
        judged against the session's data alone (eq. 24 for them: ``D^-1 d_D``), not against itself (eq. 33 with
        the prior inside P and d compares the estimate with an average that the prior dominates, and so cannot
        see a change of the user):

        - the data agree (the relative RMS difference of a and of b over the circle at most ``tolerance``): the
          usual rule decides on e_opt (eqs. 32-36) with the prior's information in P and d: the session goes to
          control after a confirmation instead of a full training phase;
        - they disagree (the user changed): the prior's decayed share ``exp(-lambda_f t) P(0)`` leaves P and d
          (eqs. 22-23 are linear: what remains is exactly what the session's own data built) and the phase goes
          on as a first session's training, for T_max, with the usual rule after it: the user is identified from
          their own data, as in a first session. theta_hat stays where the prior put it: eq. 21 becomes
          ``thetadot = mu Proj[-D (theta_hat - D^-1 d_D) + phi_d e1]``, which relaxes it to the session's own
          estimate continuously, so F_d_hat of eq. 20 (in the torque) has no step, and eq. 33 keeps the supervisor
          training until it has arrived (a jump to D^-1 d_D would step F_d_hat by the prior's error and send the
          supervisor to control on a few seconds of data: measured less accurate, docs/self-optimizing.md).

        With ``bounds.narrowing`` on, the projection keeps, from a transition into control until the blend out of
        control ends, the bounds narrowed around the snapshot theta*_k (:class:`Bounds`), and the commanded gain
        is checked against their pointwise band. What that guarantees:

        - passivity (Theorem 1.1) for any user force at all times, as without narrowing: the projection keeps
          F_d_hat = a_hat - b_hat V_d >= F_min > 0 wherever V_d lies in the band of the set projected on, and V_d
          does: in training (wide bounds) V_d <= V_high < (a_min - F_min)/b_max (checked at design), and in
          control and the blends (narrowed bounds, inside the wide ones, whose band is therefore wider
          everywhere) V_d is a convex blend of the training levels and of V*_k, which lies within 98% of the
          narrowed band on the g1 grid;
        - Theorem 1.2-1.3 (e1 -> 0, the estimates' convergence) in training whenever the wide bounds hold the
          user (Assumption 1), and in control as long as the user stays within the narrowed bounds;
        - if the user leaves them (fatigue beyond the half-widths), the estimate reaches a narrowed bound, and
          the supervisor sends the machine back to training, with the wide bounds, at the next T_k, whatever
          e_opt says (``q[Q_NTRAIN]`` counts the phases; the reason is not needed by the law);
        - in control, the commanded field is V*_k = rho/(rho+1) a*/b* unlowered wherever that lies within 98% of
          the narrowed band and of the flywheel's limit sqrt(2 Ebar/M(x)) (Part I eq. 14; Ebar is designed for the
          wide band, so give ``energy`` for a user whose V* lies far above it), so the user exercises at the
          estimated optimum of the (possibly tired) user: the velocity error to the true V* is then the
          identification error plus e1 (Theorem 2's proof).
        """
        from smartgym.engine.plant import N_PLANT

        n, sup = self.n_params, self.supervisor
        rho, p, d, th, _ = (N_PLANT + i for i in k.state_offsets(n))
        theta = y[th : th + n].copy()
        prev_mode = q[k.Q_MODE]
        forget = False
        if self.prior is not None and q[k.Q_K] == 0.0 and prev_mode == k.TRAIN:
            # the end of the confirmation: the prior stays while the session's own data agree with it; otherwise
            # the user changed, and the prior's share leaves P and d (the phase goes on as a first training)
            worst, big_d, d_d = self.prior_disagreement(t, y)
            forget = not worst <= self.prior.tolerance
            q[k.Q_PRIOR_GAP], q[k.Q_PRIOR_KEPT] = worst, 0.0 if forget else 1.0  # the summary's verdict
            if forget:
                y[p : p + n * n] = big_d.ravel()
                y[d : d + n] = d_d
        # the narrowed bounds were active in the phase just ended (control): is the estimate on one of them?
        left_narrowed = self.bounds.narrowing > 0.0 and prev_mode == k.CONTROL and self.at_narrowed_bound(theta, q)
        if prev_mode == k.TRAIN:
            P = self.p_matrix(y)
            dd = y[d : d + n]
            g2 = float(np.sum((theta - np.linalg.lstsq(P, dd, rcond=1e-12)[0]) ** 2))  # eq. 33, = |Theta_tilde|^2
        else:
            g2 = float(q[k.Q_G2])
        # Eq. 34 as printed sets g1 = 0 after a control phase; but g1 is there to detect a change of the
        # user ("whether Theta_hat(t) and the field being specified are consistent", Sec. IV-C), and the
        # field is specified during control. So g1 is evaluated over the phase just ended, in either
        # state (docs/errata.md).
        g1 = float(q[k.Q_G1_RUN])  # sampled by the compiled update since T_{k-1}
        e_opt = sup.gamma1 * g1 + g2
        if sup.rule == "deterministic":
            go_control = e_opt <= sup.threshold
        else:
            zeta = np.random.default_rng([sup.seed, int(q[k.Q_K])]).random()
            go_control = zeta > sup.w(e_opt)
        new_mode = k.CONTROL if go_control and not left_narrowed and not forget else k.TRAIN
        # Item 2: the optimal-field estimate is refreshed only after a training phase.
        q[k.Q_HEADER + n : k.Q_HEADER + 2 * n] = q[k.Q_HEADER : k.Q_HEADER + n]
        q[k.Q_GAIN_PREV] = q[k.Q_GAIN]
        if prev_mode == k.TRAIN:
            q[k.Q_HEADER : k.Q_HEADER + n] = theta
            q[k.Q_DA], q[k.Q_DB] = self.narrowing_widths(theta)
            q[k.Q_GAIN] = float(k.commanded_gain(self._packed, theta, 0, q[k.Q_DA], q[k.Q_DB]))
        k.cache_commanded_grid(self._packed, q)
        tsp = sup.spline_time if new_mode != prev_mode else 0.0
        q[k.Q_PREV], q[k.Q_MODE], q[k.Q_TK], q[k.Q_TSP] = prev_mode, new_mode, t, tsp
        q[k.Q_G1], q[k.Q_G2], q[k.Q_EOPT] = g1, g2, e_opt
        q[k.Q_K] += 1
        q[k.Q_G1_RUN] = q[k.Q_PERIODS] = 0.0
        if new_mode == k.TRAIN:
            if prev_mode != k.TRAIN:
                q[k.Q_TRAIN0] = t + tsp
                q[k.Q_NTRAIN] += 1
            q[k.Q_NEXT] = t + self.training.t_max + tsp
        else:
            v_mean = float(np.mean(self.optimal_field(q[k.Q_HEADER : k.Q_HEADER + n], q[k.Q_GAIN])(self._grid)))
            q[k.Q_DWELL] = TWO_PI * sup.dwell_turns / v_mean
            q[k.Q_NEXT] = t + q[k.Q_DWELL] + tsp

    def warm_events(self, y: np.ndarray, q: np.ndarray, measured: tuple[float, float]) -> None:
        """The transition of :meth:`on_event` from each mode, deciding each way, on copies (the base class's
        reason): out of training the snapshot, its gain and grid, and into control the dwell's mean field; out of
        control with narrowing, the narrowed bounds' test; with a prior, the end of the confirmation (k = 0), the
        prior kept and refused (:meth:`prior_disagreement`)."""
        from smartgym.engine.plant import N_PLANT

        self.on_start(y, q, measured)
        n, th = self.n_params, N_PLANT + k.state_offsets(self.n_params)[3]
        # a snapshot as a transition out of training leaves one: the initial estimate at the design's gain
        q[k.Q_HEADER : k.Q_HEADER + n] = q[k.Q_HEADER + n : k.Q_HEADER + 2 * n] = y[th : th + n]
        q[k.Q_GAIN] = q[k.Q_GAIN_PREV] = self.rho / (self.rho + 1.0)
        for prev in (k.TRAIN, k.CONTROL):
            for threshold in (-math.inf, math.inf):  # training again, then control
                qq, yy = q.copy(), y.copy()
                qq[k.Q_MODE] = prev
                qq[k.Q_K] = 1.0
                sup = dataclasses.replace(self.supervisor, rule="deterministic", threshold=threshold)
                dataclasses.replace(self, supervisor=sup).on_event(self.training.t_max, yy, qq, measured)
        if self.prior is not None:
            # the path the k = 1 runs above skip: the prior judged at the end of the confirmation, each way
            for tolerance in (math.inf, -math.inf):  # kept, then refused
                qq, yy = q.copy(), y.copy()
                qq[k.Q_MODE], qq[k.Q_K] = k.TRAIN, 0.0
                prior = dataclasses.replace(self.prior, tolerance=tolerance)
                dataclasses.replace(self, prior=prior).on_event(self.next_event(qq), yy, qq, measured)

    def narrowing_widths(self, theta: np.ndarray) -> tuple[float, float]:
        """(delta_a, delta_b) of the bounds narrowed around the estimate theta (:class:`Bounds`), from its exact
        extremes over the circle; (0, 0) with narrowing off."""
        if self.bounds.narrowing <= 0.0:
            return 0.0, 0.0
        nb = self.basis.size
        a_lo, _ = self.basis.min_max(theta[:nb])
        b_lo, b_hi = self.basis.min_max(theta[nb:])
        bo, m = self.bounds, self.bounds.narrowing
        da = max(min(m * a_lo, a_lo - bo.a_min), 0.0)
        db = max(min(m * b_lo, b_lo - bo.b_min, bo.b_max - b_hi), 0.0)
        return da, db

    def at_narrowed_bound(self, theta: np.ndarray, q: np.ndarray, rel: float = 1e-3) -> bool:
        """Whether the estimate theta lies on a bound narrowed around the snapshot in q (within ``rel`` of the
        half-width, plus the projection set's margin: the Fourier set is an inner approximation, whose boundary lies
        up to that margin inside the bound, :mod:`smartgym.circle.basis`): the user has left the narrowed set, or the
        projection would not have stopped it there. A block whose half-width was cut to 0 (its snapshot on a wide
        bound) is frozen, not evidence of a change: skipped."""
        nb, n = self.basis.size, self.n_params
        diff = theta - q[k.Q_HEADER : k.Q_HEADER + n]
        da, db = float(q[k.Q_DA]), float(q[k.Q_DB])
        a_lo, _ = self.basis.min_max(diff[:nb])
        b_lo, b_hi = self.basis.min_max(diff[nb:])
        ta = rel * da + self.basis.margin(diff[:nb])
        tb = rel * db + self.basis.margin(diff[nb:])
        on_a = da > 0.0 and a_lo <= -da + ta
        on_b = db > 0.0 and (b_lo <= -db + tb or b_hi >= db - tb)
        return bool(on_a or on_b)

    @cached_property
    def _packed(self) -> np.ndarray:
        return self.pack()

    def p_matrix(self, y: np.ndarray) -> np.ndarray:
        """The PAA's information matrix P (eq. 22) as a 2N x 2N array (a copy), from a closed-loop state y."""
        from smartgym.engine.plant import N_PLANT

        n = self.n_params
        p = N_PLANT + k.state_offsets(n)[1]
        return y[p : p + n * n].reshape(n, n).copy()

    # -- estimates ---------------------------------------------------------------------------------
    _grid = np.linspace(0.0, TWO_PI, 64, endpoint=False)

    def hill_estimate(self, theta: np.ndarray):
        """(a_hat, b_hat) as callables of x, from a parameter vector Theta_hat (eq. 9)."""
        nb = self.basis.size
        return self.basis.function(theta[:nb]), self.basis.function(theta[nb:])

    def optimal_field(self, theta: np.ndarray, gain: float | None = None):
        """V_hat*(x) = rho/(rho+1) a_hat/b_hat (eq. 26), or with the given gain."""
        a, b = self.hill_estimate(theta)
        g = self.rho / (self.rho + 1.0) if gain is None else gain
        return lambda x: g * a(x) / b(x)
