"""An independent peer of the ICL closed loop of Allen, Stubbs & Dixon, for benchmarks and cross-checks.

Allen, Stubbs & Dixon, "Adaptive Trajectory Tracking During Motorized and FES-Induced Biceps Curls via Integral
Concurrent Learning" (``/work/shared/papers/allen-stubbs-dixon-icl-fes-biceps.md``, reading notes in NOTES.md,
section 4). :func:`simulate` transcribes the closed loop from the paper's equations with plain numpy: nothing
is imported from smartgym (nor numba, nor scipy). It shares only the reproduction's numbers (:data:`DEFAULTS`),
which any entry of the ``params`` dict overrides.

- plant (eqs. 1-5, 8): ``J qdd = tau_fes + tau_mot - mgl cos(q - theta0) - k_e1 (q - k_e2) - (b_v + b_d) qd``;
  ``tau_fes = b_m u_m`` with the applied pulse width ``u_m = clip(k_m u_FES, 0, pw_max)`` while FES is active,
  else 0; ``tau_mot = B_e u_mot = Y2 theta_hat_e + k1 e2 + e1`` (eq. 37) while the motor is active, else 0. The
  motor current would be ``u_e = tau_mot / b_e``; the plant sees only tau_mot, so b_e enters nothing recorded;
- reference ``q_d = offset + amplitude (1 - cos(2 pi t / period))``, qd_d and qdd_d analytic;
- switching (eqs. 6-7): FES while ``qd_d >= 0``, i.e. ``t mod period`` in ``[0, period/2)``, the motor on
  ``[period/2, period)``. The switch times are the multiples of period/2; the mode changes at the first control
  sample ``k`` with ``k dt >= t_switch - 1e-9`` and is held over each control period;
- errors (eqs. 11-12) ``e1 = q_d - q``, ``e2 = e1dot + alpha e1``; regressor (eq. 14)
  ``Y2 = [qdd_d + alpha e1dot, cos(q - theta0), q, qd, 1]``; FES law (eq. 38) ``u_FES = Y2 theta_hat_m + k2 e2``;
- ICL terms (eqs. 23-34): the integrals ``Icos = int cos(q - theta0)``, ``Iq = int q``, ``IUe = int tau_mot`` and
  ``IUm = int u_m / k_m`` (the controller knows pw_max: its "u_FES" of eq. 26 is the applied, clipped one) are
  states of the ODE. Over a window of ``W = round(window / dt)`` samples inside one phase,
  ``Y = [qd(t) - qd(t - window), Icos(t) - Icos(t - window), Iq(t) - Iq(t - window), q(t) - q(t - window),
  window]`` (eqs. 29-34, the acceleration integrated away), and ``U`` the difference of IUe (motor phase) or IUm
  (FES phase), so that ``Y theta_e = U`` (eq. 27) and ``Y theta_m = U`` (eq. 28) with the true parameters
  ``theta_e = [J, mgl, k_e1, b_v + b_d, -k_e1 k_e2]``, ``theta_m = theta_e / (b_m k_m)``;
- history stacks: a candidate every ``round(stack_interval / dt)`` samples, offered to the active subsystem's
  stack; appended while the stack has fewer than N entries, then the selection rule of :class:`HistoryStack`;
- update laws (eqs. 17-22): while a subsystem is active its estimate moves by ``Gamma Y2^T e2 + k Gamma S``; while
  inactive, by ``k Gamma S`` if its learning switch is on (``lambda_min(G) >= lambda_threshold``), else not at all;
  ``S = c - G theta_hat`` (eqs. 19-20) with ``G = sum Y_i^T Y_i``, ``c = sum Y_i^T U_i``.

Numerics. Classical RK4 with the step ``dt = 1 / control_rate``, the laws evaluated at every stage from the stage
state, theta_hat and the mode held over the step (smartgym's continuous mode). The concurrent-learning term is
stiff (``k Gamma G`` reaches 1e5 1/s, NOTES.md section 4), so it is not in the RK4 state: RK4 integrates
``Gamma Y2^T e2`` into an accumulator ``a`` per estimator over the step, and at the end of the step the linear ODE
``theta' = -A theta + b + g(t)``, ``A = k Gamma G``, ``b = k Gamma c``, is solved exactly for constant ``b`` and
with ``g`` taken as its mean ``a / h`` over the step:
``theta <- expm(-A h) theta + h phi1(-A h) b + phi1(-A h) a``, ``phi1(Z) = Z^{-1} (expm(Z) - I)``. The matrix
functions come from the eigen-decomposition of the symmetric ``k Gamma^{1/2} G Gamma^{1/2} = V L V^T``
(``A = Gamma^{1/2} V L V^T Gamma^{-1/2}``), computed with ``numpy.linalg.eigh`` once per stack change.

Order of the end-of-step work, after the RK4 step from t_k to t_{k+1} (so that both estimators and the stacks are
constant during a step): (1) the estimator updates, with the mode and stacks of the step; the accumulators reset;
(2) sample k+1 enters the buffer of the current phase and, if ``(k+1) % every == 0`` and the buffer holds the
sample W steps back in this phase, it makes a stack candidate; (3) at a switch instant, the mode changes and the
buffer is emptied and restarted with sample k+1.

Returns the samples ``t_k = k dt``, ``k = 0..n``: row k is the state at t_k before step k (the mode, the estimates
and the inputs are those used over step k; the stack counts and eigenvalues are after the candidate at sample k).
"""

from __future__ import annotations

import math
import time

import numpy as np

P = 5  # number of parameters (eq. 9)

DEFAULTS: dict = {
    # the arm (eqs. 1-5): the reproduction's values, which the paper does not give
    "J": 0.09,  # kg m^2
    "mgl": 2.82,  # N m
    "theta0": math.pi / 2,  # rad
    "k_e1": 1.0,  # N m / rad
    "k_e2": 1.274,  # rad
    "b_v": 0.2,  # N m s / rad
    "b_d": 0.1,  # N m s / rad
    "b_e": 1.0,  # motor torque per unit current
    "b_m": 0.04,  # N m per microsecond of pulse width
    "pw_max": 300.0,  # microseconds
    "k_m": 20.0,
    # the reference and the initial state (Sec. V)
    "offset": math.pi / 9,
    "amplitude": 7 * math.pi / 36,
    "period": 20.0,  # s: q_d = pi/9 + 7 pi/36 (1 - cos(pi t / 10))
    "q0": math.pi / 9,
    "qd0": 0.0,
    "theta_hat_e0": (0.0, 0.0, 0.0, 0.0, 2.0),
    "theta_hat_m0": (0.0, 0.0, 0.0, 0.0, 2.0),
    # the gains (Sec. V)
    "k1": 15.0,
    "k2": 25.0,
    "k3": 5.0,
    "k4": 10.0,
    "alpha": 1.0,
    "lambda_threshold": 0.01,  # lambda_e = lambda_m of eqs. 21-22
    "window": 0.5,  # Delta t, s
    "N": 500,  # N_e = N_m
    "stack_interval": 0.01,  # s between stack candidates
    "Gamma_m": (95.0, 20.0, 0.05, 0.05, 15.0),  # diagonal
    "Gamma_e": (210.0, 5.0, 0.05, 0.01, 2.0),  # diagonal
    "control_rate": 1000.0,  # Hz: control rate, RK4 step and sampling
}

# -- the state of the ODE ---------------------------------------------------------------------------------------
I_Q, I_QD, I_COS, I_IQ, I_UE, I_UM = 0, 1, 2, 3, 4, 5  # q, qd and the ICL integrals
I_AE = slice(6, 11)  # int Gamma_e Y2^T e2 over the step (motor active)
I_AM = slice(11, 16)  # int Gamma_m Y2^T e2 over the step (FES active)
N_STATE = 16
BUFFER_FIELDS = [I_QD, I_Q, I_COS, I_IQ, I_UE, I_UM]  # one buffered sample: (qd, q, Icos, Iq, IUe, IUm)


def resolve(params: dict | None) -> dict:
    """DEFAULTS updated by params (an unknown key is an error, not a silent no-op)."""
    p = dict(DEFAULTS)
    for key, value in (params or {}).items():
        if key not in DEFAULTS:
            raise KeyError(f"unknown parameter {key!r}")
        p[key] = value
    return p


def gamma_diagonal(value) -> np.ndarray:
    """The diagonal of Gamma, from its diagonal or from the (diagonal) matrix."""
    g = np.asarray(value, dtype=float)
    return np.diag(g).copy() if g.ndim == 2 else g


def true_parameters(params: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """theta_e = [J, mgl, k_e1, b_v + b_d, -k_e1 k_e2] (eq. 9) and theta_m = theta_e / B_m, B_m = b_m k_m (eq. 10)."""
    p = resolve(params)
    theta_e = np.array([p["J"], p["mgl"], p["k_e1"], p["b_v"] + p["b_d"], -p["k_e1"] * p["k_e2"]])
    return theta_e, theta_e / (p["b_m"] * p["k_m"])


def reference(t: float, p: dict) -> tuple[float, float, float]:
    """q_d, qd_d, qdd_d (Sec. V)."""
    w = 2.0 * math.pi / p["period"]
    a = p["amplitude"]
    return p["offset"] + a * (1.0 - math.cos(w * t)), a * w * math.sin(w * t), a * w * w * math.cos(w * t)


def closed_loop(t: float, y: np.ndarray, fes: bool, theta_e: np.ndarray, theta_m: np.ndarray, p: dict):
    """(dy/dt, u_m applied, tau_mot, q_d, e1, e2) for the held mode and estimates."""
    q, qd = y[I_Q], y[I_QD]
    q_d, qd_d, qdd_d = reference(t, p)
    e1 = q_d - q  # eq. 11
    e1dot = qd_d - qd
    e2 = e1dot + p["alpha"] * e1  # eq. 12
    c = math.cos(q - p["theta0"])
    Y2 = np.array([qdd_d + p["alpha"] * e1dot, c, q, qd, 1.0])  # eq. 14

    dy = np.zeros(N_STATE)
    if fes:  # sigma_m = 1 (eq. 6)
        u_fes = float(Y2 @ theta_m) + p["k2"] * e2  # eq. 38
        u_m = min(max(p["k_m"] * u_fes, 0.0), p["pw_max"])  # eq. 5, the stimulator's range
        tau_mot = 0.0
        dy[I_UM] = u_m / p["k_m"]  # the integrand of eq. 26 (applied u_FES)
        dy[I_AM] = p["Gamma_m"] * Y2 * e2  # eq. 18, first case, tracking part
    else:  # sigma_e = 1 (eq. 7)
        u_m = 0.0
        tau_mot = float(Y2 @ theta_e) + p["k1"] * e2 + e1  # B_e u_mot, eq. 37
        dy[I_UE] = tau_mot  # the integrand of eq. 24
        dy[I_AE] = p["Gamma_e"] * Y2 * e2  # eq. 17, first case, tracking part
    tau_fes = p["b_m"] * u_m  # eq. 4

    dy[I_Q] = qd
    passive = p["mgl"] * c + p["k_e1"] * (q - p["k_e2"]) + (p["b_v"] + p["b_d"]) * qd  # G + P + B_d (eqs. 2-3)
    dy[I_QD] = (tau_fes + tau_mot - passive) / p["J"]  # eqs. 1, 8
    dy[I_COS] = c  # eqs. 29-34: Y4 integrated
    dy[I_IQ] = q
    return dy, u_m, tau_mot, q_d, e1, e2


class HistoryStack:
    """The pairs (Y_i, U_i) of one subsystem (eqs. 19-28), with ``G = sum Y_i^T Y_i``, ``c = sum Y_i^T U_i`` and
    ``lambda_min(G)`` (eqs. 21-22).

    Selection once full, by brute force over every swap (numpy's eigvalsh of each swapped sum): (1) the candidate
    replaces the entry whose replacement gives the largest lambda_min, if that exceeds the present one
    (Chowdhary & Johnson's singular-value-maximizing rule); (2) then, while lambda_min is below the learning
    threshold, a copy of the stored entry with the largest ``(Y_i . v)^2``, v the unit eigenvector of
    lambda_min(G), is offered the same way (the exchange step of E-optimal design). A swap is kept only if
    lambda_min of the recomputed G grows."""

    def __init__(self, size: int, threshold: float):
        self.size = size
        self.threshold = threshold
        self.Y = np.zeros((size, P))
        self.U = np.zeros(size)
        self.count = 0
        self.G = np.zeros((P, P))
        self.c = np.zeros(P)
        self.version = 0  # bumped at every change of G, c
        self._spectrum()

    def _spectrum(self):
        w, V = np.linalg.eigh(self.G)
        self.lam, self.v = float(w[0]), V[:, 0]

    def _swap_in(self, Y: np.ndarray, U: float) -> bool:
        swapped = self.G + np.outer(Y, Y) - self.Y[:, :, None] * self.Y[:, None, :]
        lam = np.linalg.eigvalsh(swapped)[:, 0]
        j = int(np.argmax(lam))
        if not lam[j] > self.lam:
            return False
        old_Y, old_U, old_lam = self.Y[j].copy(), self.U[j], self.lam
        self.Y[j] = Y
        self.U[j] = U
        G = self.Y.T @ self.Y
        if float(np.linalg.eigvalsh(G)[0]) <= old_lam:
            self.Y[j] = old_Y  # revert
            self.U[j] = old_U
            return False
        self.G = G
        self.c = self.Y.T @ self.U
        self._spectrum()
        return True

    def offer(self, Y: np.ndarray, U: float) -> bool:
        """Offer a candidate; True if the stack changed."""
        if self.count < self.size:
            self.Y[self.count] = Y
            self.U[self.count] = U
            self.count += 1
            self.G += np.outer(Y, Y)
            self.c += Y * U
            self._spectrum()
            self.version += 1
            return True
        changed = self._swap_in(Y, U)
        if self.lam >= self.threshold:
            if changed:
                self.version += 1
            return changed
        proj = self.Y @ self.v
        k = int(np.argmax(proj * proj))
        changed = self._swap_in(self.Y[k].copy(), float(self.U[k])) or changed
        if changed:
            self.version += 1
        return changed


class Estimator:
    """theta_hat_e or theta_hat_m with its gain k (k3 or k4), Gamma and stack (eqs. 17-22)."""

    def __init__(self, theta0, gain: float, gamma_diag: np.ndarray, stack: HistoryStack, h: float):
        self.theta = np.array(theta0, dtype=float)
        self.gain = gain
        self.gamma = gamma_diag
        self.sqrt_gamma = np.sqrt(gamma_diag)
        self.stack = stack
        self.h = h
        self._cached = None  # (stack version, expm(-A h), phi1(-A h))

    def propagators(self):
        """expm(-A h) and phi1(-A h), A = k Gamma G, from ``k Gamma^{1/2} G Gamma^{1/2} = V L V^T``."""
        if self._cached is None or self._cached[0] != self.stack.version:
            s = self.sqrt_gamma
            L, V = np.linalg.eigh(self.gain * (s[:, None] * self.stack.G * s[None, :]))
            x = -L * self.h
            phi = np.ones(P)
            nz = x != 0.0
            phi[nz] = np.expm1(x[nz]) / x[nz]  # phi1(x) = (e^x - 1)/x, 1 at x = 0
            left = s[:, None] * V  # Gamma^{1/2} V
            right = V.T / s[None, :]  # V^T Gamma^{-1/2}
            self._cached = (self.stack.version, (left * np.exp(x)) @ right, (left * phi) @ right)
        return self._cached[1], self._cached[2]

    def update(self, active: bool, threshold: float, acc: np.ndarray):
        """End of a step: eq. 17/18 first case if active; third case (learning) if inactive and
        lambda_min(G) >= threshold (eqs. 21-22); else theta_hat is held (second case)."""
        if not (active or self.stack.lam >= threshold):
            return
        E, Phi = self.propagators()
        b = self.gain * self.gamma * self.stack.c  # k Gamma sum Y_i^T U_i
        a = acc if active else np.zeros(P)  # the tracking part acts only while active
        self.theta = E @ self.theta + self.h * (Phi @ b) + Phi @ a


def _run(duration: float, params: dict | None = None):
    """The closed loop; returns (the recorded samples, the motor stack, the FES stack)."""
    p = resolve(params)
    p["Gamma_e"] = gamma_diagonal(p["Gamma_e"])
    p["Gamma_m"] = gamma_diagonal(p["Gamma_m"])
    rate = float(p["control_rate"])
    h = 1.0 / rate
    n = int(round(duration * rate))
    if n < 1 or not math.isclose(n * h, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError("duration must be a positive whole number of control periods")
    W = int(round(p["window"] / h))
    every = int(round(p["stack_interval"] / h))
    half = 0.5 * p["period"]
    threshold = p["lambda_threshold"]

    lam = float(p["lambda_threshold"])
    stack_e, stack_m = HistoryStack(int(p["N"]), lam), HistoryStack(int(p["N"]), lam)
    est_e = Estimator(p["theta_hat_e0"], p["k3"], p["Gamma_e"], stack_e, h)
    est_m = Estimator(p["theta_hat_m0"], p["k4"], p["Gamma_m"], stack_m, h)

    rec = {
        "t": np.arange(n + 1) * h,
        **{key: np.empty(n + 1) for key in ("q", "qd", "q_d", "e1", "e2", "u_m", "tau_mot", "lam_e", "lam_m")},
        "active": np.empty(n + 1, dtype=np.int8),
        "theta_e": np.empty((n + 1, P)),
        "theta_m": np.empty((n + 1, P)),
        "n_e": np.empty(n + 1, dtype=np.int64),
        "n_m": np.empty(n + 1, dtype=np.int64),
    }

    # the sample buffer of the current phase: sample j sits in row j % (W + 1)
    buffer = np.empty((W + 1, len(BUFFER_FIELDS)))
    in_phase = 0  # samples in the buffer since the phase started
    next_switch = 0  # index of the next switch time next_switch * period/2
    fes = True

    def new_sample(k: int, y: np.ndarray):
        """Mode at sample k (eqs. 6-7), the buffer, and the stack candidate (eqs. 23-28)."""
        nonlocal in_phase, next_switch, fes
        if k > 0:
            # The sample first closes the window of the phase it ends: at a switch instant qd_d = 0, which
            # belongs to the phase that ends there as much as to the next (eq. 6 holds on the closed interval).
            buffer[k % (W + 1)] = y[BUFFER_FIELDS]
            in_phase += 1
            if k % every == 0 and in_phase >= W + 1:  # the sample W steps back is in this phase
                now, back = buffer[k % (W + 1)], buffer[(k - W) % (W + 1)]
                d = now - back  # differences of (qd, q, Icos, Iq, IUe, IUm) over the window
                Y = np.array([d[0], d[2], d[3], d[1], p["window"]])  # eqs. 29-34
                (stack_m if fes else stack_e).offer(Y, d[5] if fes else d[4])  # eqs. 26 / 24
        if k * h >= next_switch * half - 1e-9:  # a switch time has been reached
            fes = next_switch % 2 == 0  # even multiples of period/2 start flexion (FES)
            next_switch += 1
            buffer[k % (W + 1)] = y[BUFFER_FIELDS]  # the new phase's buffer starts with this sample
            in_phase = 1

    y = np.zeros(N_STATE)
    y[I_Q], y[I_QD] = p["q0"], p["qd0"]
    new_sample(0, y)

    for k in range(n + 1):
        tk = k * h
        th_e, th_m = est_e.theta.copy(), est_m.theta.copy()  # held over the step
        d1, u_m, tau_mot, q_d, e1, e2 = closed_loop(tk, y, fes, th_e, th_m, p)
        rec["q"][k], rec["qd"][k], rec["q_d"][k], rec["e1"][k], rec["e2"][k] = y[I_Q], y[I_QD], q_d, e1, e2
        rec["active"][k] = 1 if fes else 0
        rec["u_m"][k], rec["tau_mot"][k] = u_m, tau_mot
        rec["theta_e"][k], rec["theta_m"][k] = th_e, th_m
        rec["lam_e"][k], rec["lam_m"][k] = stack_e.lam, stack_m.lam
        rec["n_e"][k], rec["n_m"][k] = stack_e.count, stack_m.count
        if k == n:
            break

        # classical RK4 from t_k to t_k + h, mode and estimates held
        d2 = closed_loop(tk + 0.5 * h, y + 0.5 * h * d1, fes, th_e, th_m, p)[0]
        d3 = closed_loop(tk + 0.5 * h, y + 0.5 * h * d2, fes, th_e, th_m, p)[0]
        d4 = closed_loop(tk + h, y + h * d3, fes, th_e, th_m, p)[0]
        y = y + h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)

        # (1) the estimators (eqs. 17-22), exact for the concurrent-learning part; the accumulators reset
        est_e.update(not fes, threshold, y[I_AE])
        est_m.update(fes, threshold, y[I_AM])
        y[I_AE] = 0.0
        y[I_AM] = 0.0

        # (2)-(3) the mode, the buffer and the stacks at sample k + 1
        new_sample(k + 1, y)

    return rec, stack_e, stack_m


def simulate(duration: float, params: dict | None = None) -> dict[str, np.ndarray]:
    """The closed loop over ``duration`` s (a whole number of control periods); arrays at the samples k = 0..n:
    t, q, qd, q_d, e1, e2, active (1 = FES, 0 = motor), u_m (applied pulse width), tau_mot, theta_e and theta_m
    (n+1 x 5), lam_e and lam_m (lambda_min of each stack), n_e and n_m (stack counts)."""
    return _run(duration, params)[0]


PEERS = {"plain_numpy": simulate}


if __name__ == "__main__":
    duration = 40.0
    t0 = time.perf_counter()
    out = simulate(duration)
    elapsed = time.perf_counter() - t0
    theta_e, theta_m = true_parameters()
    np.set_printoptions(precision=5, suppress=True, linewidth=120)
    print(f"{duration:g} s simulated in {elapsed:.2f} s (plain numpy RK4, 1 kHz)")
    print(f"RMS position error: {math.degrees(float(np.sqrt(np.mean(out['e1'] ** 2)))):.4f} deg")
    print("theta_e true     ", theta_e)
    print("theta_e estimated", out["theta_e"][-1])
    print("theta_m true     ", theta_m)
    print("theta_m estimated", out["theta_m"][-1])
    print(f"lambda_min: motor stack {out['lam_e'][-1]:.4g} ({out['n_e'][-1]} entries), "
          f"FES stack {out['lam_m'][-1]:.4g} ({out['n_m'][-1]} entries)")  # fmt: skip
