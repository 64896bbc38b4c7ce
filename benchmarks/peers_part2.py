"""An independent peer of smartgym's Part II closed loop, for the benchmark and its agreement tests.

:func:`plain_numpy_rk4` integrates the continuous closed loop of the built-in scenario ``crank-part2`` with
``controller.basis.size=10`` (Li & Horowitz 1997, Part II: the self-optimizing controller) during its first
training phase, ``0 <= t < T_max`` (about 11.2 s), where the excitation supervisor has no event yet: the
reference is the training field and the supervisor's discrete state is constant (q_0 = train, Sec. IV-B).
It is written here from the papers' equations, with the errata of ``NOTES.md`` (section 2), as one would
transcribe them with numpy: nothing is imported from smartgym, the peer shares only the scenario's
numbers (hard-coded below; ``tests/test_benchmark_peers_part2.py`` checks that they are the scenario's).

- machine (Part II eq. 1): ``M(x) xdd + C(x) xd^2 = F + T``, ``M = 0.5 + 0.08 cos x + 0.03 sin x``, ``C = M'/2``;
- user (eq. 2) with an effort factor: ``F = e(t) (a(x) - b(x) xd)``, ``a = 36 + 6 cos x + 3 sin x``,
  ``b = 4 + 0.3 cos x``; the scenario's "fluctuating" effort ``e(t) = 1 + A sum_k w_k sin(2 pi f_k t + phi_k)``
  (A = 0.03, 16 components, f_k uniform on (0, 0.1] Hz, phi_k uniform, w Dirichlet; drawn by numpy's
  ``default_rng(3)``, 3 being the scenario's seed, in that order: f_k + 1e-3 bandwidth, phi_k, w);
- basis (eqs. 5-10): the orthonormal Fourier basis ``Psi = [1/sqrt(2 pi), cos x/sqrt(pi), sin x/sqrt(pi), ...,
  cos 5x/sqrt(pi)]`` (N = 10), the kernel ``k = Psi(x) Psi(s)^T`` (Z = I), so that ``int k(x, s) Psi(s) ds = Psi(x)``
  and the regressors of eqs. 8 and 18 are ``phi = [1, -xd] (x) Psi(x)`` and ``phi_d = [1, -V_d] (x) Psi(x)``;
- training field (eqs. 28-30): ``V_d = L1 V_high + L2 V_low``, ``Ldot = -lambda_L L + lambda_L p(t)``, ``p = (1, 0)``
  for ``t mod (T1 + T2) < T1``, else ``(0, 1)``; V_d depends on t only, so ``dV_d/dx = 0`` and ``dV_d/dt = Ldot .
  (V_high, V_low)`` (Part I's S_a of eq. 18 is not zero);
- adaptive dynamic damping (Part II eqs. 15-16 and 20, i.e. Part I eqs. 10-35 with ``F_d`` replaced by
  ``F_d_hat = phi_d^T Theta_hat``), written with the 2x2 matrices of Part I: ``(T, M2 v2dot) = -D v_a``,
  ``D = -G - gamma R + B`` (eq. 34), G of eq. 20 with ``Delta_a + S_a`` (eqs. 17-18), R of eq. 21, B of eq. 32,
  ``V_d2 = sqrt((2 Ebar - M V_d^2)/M2)`` (eq. 14) and its partials;
- force observer (eqs. 11-12 with the erratum): ``F_f = lambda M xd - w``, ``wdot = -lambda w + lambda (T + C xd^2
  + lambda M xd)``; filtered regressor (eq. 14): ``rhodot = -lambda rho + lambda phi``;
- PAA (eqs. 21-23): ``Pdot = -lambda_f P + rho rho^T`` with P a full 2N x 2N numpy array, ``ddot = -lambda_f d +
  rho F_f``, ``Thetadot = mu Proj[-P Theta + d + phi_d e1]``, ``e1 = xd - V_d``;
- projection: the convex set smartgym documents in ``smartgym/circle/basis_kernels.py`` (re-implemented here,
  with scipy's NNLS): on the grid ``x_j = 2 pi j / G``, G = 8N, the facets ``f(x_j) - m(theta) >= lo`` and
  ``hi - f(x_j) - m(theta) >= 0`` with the margin ``m = (h^2/8) sum_{i>=1} k_i^2 |theta_i| / sqrt(pi)``, ``h = 2 pi /
  G``, k_i the harmonic of psi_i; ``a_hat >= a_min`` on Theta's first N entries, ``b_min <= b_hat <= b_max`` on the
  last N. ``Proj[s]`` is the projection of s onto the tangent cone of the facets on the boundary (slack within
  the round-off layer ``1e-12 (|c| + r)``), ``s - sum_a u_a n_a`` with ``u = nnls([n_a], s)``; an RK4 step's four
  stages project on the facets on the boundary at the step's start (their normals at each stage); after every RK4
  step Theta is put back on the set by the Euclidean projection onto the linearized facets (a least-distance
  problem, Lawson & Hanson Ch. 23, solved by NNLS), as smartgym's per-period ``update`` does.

The scenario's design choices that the papers leave open, and that the peer therefore copies: ``F_min = 0.05
a_min``; Ebar = 1.25 max_x 1/2 M(x) V_band^2 with ``V_band = (a_min - F_min)/b_max`` (Theorem 1's bound), the max
over the 512-point grid ``linspace(0, 2 pi, 512, endpoint=False)``; ``T1 = 1.05 * 2 pi n / V_high``, ``T2 = 1.05 *
2 pi n / V_low`` (eq. 30's inequalities with 5 % to spare); the initial estimates ``a_hat = 1.5 a_min``, ``b_hat =
(b_min + b_max)/2``, uniform in x; ``v2(0) = V_d2(x0)`` at ``V_d(0) = V_high`` (L(0) = (1, 0)); ``w(0) = lambda M(x0)
xd(0)`` (the observer filter at rest, F_f(0) = 0); rho, P, d start at zero (eqs. 22-23).

Classical RK4 with 1 ms steps, one sample per 1 kHz control period (``t_k = k / 1000``), as smartgym's
continuous mode. Returns a :class:`PeerRun`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import nnls

# -- the scenario's numbers ------------------------------------------------------------------------
M0, M1C, M1S = 0.5, 0.08, 0.03  # M(x) = M0 + M1C cos x + M1S sin x, kg m^2
A0, A1C, A1S = 36.0, 6.0, 3.0  # the true a(x), N m
B0, B1C = 4.0, 0.3  # the true b(x), N m s/rad
EFFORT_AMPLITUDE = 0.03
EFFORT_BANDWIDTH = 0.1  # Hz
EFFORT_COMPONENTS = 16
EFFORT_SEED = 3  # the scenario's simulation.seed, inherited by user.effort.seed
RHO = 1.0  # objective (used after the first training phase only)
M2 = 1.0  # flywheel inertia, kg m^2
GAMMA = 1.0
ENERGY_MARGIN = 0.25
N = 10  # basis functions per Hill parameter (controller.basis.size=10)
G = 8 * N  # projection grid points
A_MIN, B_MIN, B_MAX = 28.0, 3.0, 4.4  # Assumption 1
F_MIN = 0.05 * A_MIN
LAM = 20.0  # observer rate lambda, 1/s (eq. 11)
LAM_F = 0.005  # forgetting factor lambda_f, 1/s (eqs. 22-23)
MU = 0.1  # adaptation gain mu (eq. 21)
V_HIGH, V_LOW = 6.0, 2.5  # rad/s (eq. 28)
TURNS = 3.0  # n of eq. 30
LAM_L = 5.0  # lambda_L, 1/s (eq. 29)
X0, XD0 = 0.0, 1.0
RATE = 1000.0  # Hz: control rate, RK4 step and sampling
DT = 1.0 / RATE
DURATION = 300.0  # s, the scenario's session

TWO_PI = 2.0 * math.pi
T1 = 1.05 * TWO_PI * TURNS / V_HIGH
T2 = 1.05 * TWO_PI * TURNS / V_LOW
T_MAX = T1 + T2  # Proposition 1: the first transition time T_1
V_BAND = (A_MIN - F_MIN) / B_MAX  # Theorem 1: V_d < (a_min - F_min)/b_max


def inertia(x):
    """M(x) and dM/dx."""
    return M0 + M1C * np.cos(x) + M1S * np.sin(x), -M1C * np.sin(x) + M1S * np.cos(x)


def true_hill(x):
    """The simulated user's a(x), b(x) (the truth, which the controller never reads)."""
    return A0 + A1C * np.cos(x) + A1S * np.sin(x), B0 + B1C * np.cos(x)


def _effort_components():
    rng = np.random.default_rng(EFFORT_SEED)
    n = EFFORT_COMPONENTS
    freqs = rng.uniform(0.0, EFFORT_BANDWIDTH, n) + EFFORT_BANDWIDTH * 1e-3
    phases = rng.uniform(0.0, TWO_PI, n)
    weights = rng.dirichlet(np.ones(n))
    return freqs, phases, weights


EFFORT_FREQS, EFFORT_PHASES, EFFORT_WEIGHTS = _effort_components()


def effort(t):
    """The user's effort factor e(t) = 1 + A sum_k w_k sin(2 pi f_k t + phi_k)."""
    return 1.0 + EFFORT_AMPLITUDE * float(np.sum(EFFORT_WEIGHTS * np.sin(TWO_PI * EFFORT_FREQS * t + EFFORT_PHASES)))


def _energy():
    x = np.linspace(0.0, TWO_PI, 512, endpoint=False)
    m, _ = inertia(x)
    return float((1.0 + ENERGY_MARGIN) * np.max(0.5 * m * V_BAND**2))


EBAR = _energy()  # J, Part I eq. 13

# -- the basis (eqs. 5-10) --------------------------------------------------------------------------
HARMONIC = (np.arange(N) + 1) // 2  # k_i: 0, 1, 1, 2, 2, 3, 3, 4, 4, 5
IS_COS = np.arange(N) % 2 == 1  # psi_1 = cos x/sqrt(pi), psi_2 = sin x/sqrt(pi), ...


def basis(x):
    """Psi(x), shape (N,) for a scalar x, (len(x), N) for an array."""
    x = np.asarray(x, dtype=float)
    kx = np.multiply.outer(x, HARMONIC[1:])
    trig = np.where(IS_COS[1:], np.cos(kx), np.sin(kx)) / math.sqrt(math.pi)
    const = np.full(x.shape + (1,), 1.0 / math.sqrt(TWO_PI))
    return np.concatenate([const, trig], axis=-1)


def initial_theta():
    """Theta_hat(0): a_hat = 1.5 a_min and b_hat = (b_min + b_max)/2, constant functions of x."""
    theta = np.zeros(2 * N)
    theta[0] = 1.5 * A_MIN * math.sqrt(TWO_PI)
    theta[N] = 0.5 * (B_MIN + B_MAX) * math.sqrt(TWO_PI)
    return theta


# -- the projection set (the facet construction of smartgym/circle/basis_kernels.py) ----------------------
GRID_X = TWO_PI * np.arange(G) / G
PSI_GRID = basis(GRID_X)  # (G, N)
MARGIN_WEIGHT = (TWO_PI / G) ** 2 / 8.0 * HARMONIC.astype(float) ** 2 / math.sqrt(math.pi)  # d m / d|theta_i|


def margin(theta):
    """m(theta) = (h^2/8) sum_{i>=1} k_i^2 |theta_i| / sqrt(pi) (bounds (h^2/8) max |f''|)."""
    return float(MARGIN_WEIGHT @ np.abs(theta))


def facet_slacks(theta, lo, hi):
    """The 2G facet slacks (>= 0 inside): ``f(x_j) - m - lo``, then ``hi - f(x_j) - m`` (+inf if hi is)."""
    f = PSI_GRID @ theta
    m = margin(theta)
    return np.concatenate([f - m - lo, hi - f - m])


def facet_normals(theta):
    """Outward normals (rows) of the 2G facets ``g = -slack <= 0``: ``-Psi(x_j) + grad m``, ``Psi(x_j) + grad m``;
    grad m is a subgradient, 0 where theta_i = 0."""
    grad = MARGIN_WEIGHT * np.sign(theta)
    return np.vstack([grad - PSI_GRID, grad + PSI_GRID])


def boundary_layer(theta):
    """Round-off width of the boundary: a facet whose slack is within it counts as on the boundary."""
    c = theta[0] / math.sqrt(TWO_PI)
    r = float(np.sum(np.abs(theta[1:]))) / math.sqrt(math.pi)
    return 1e-12 * (abs(c) + r) + 1e-300


def active_facets(theta, lo, hi):
    """The facets on (or beyond) the boundary at theta: slack within the round-off layer."""
    return np.nonzero(facet_slacks(theta, lo, hi) <= boundary_layer(theta))[0]


def project(theta, s, lo, hi, active=None):
    """Proj[s] at theta (eq. 21): s projected onto the tangent cone of the facets on (or beyond) the boundary,
    or of the facets ``active`` (an RK4 step's stages project on the facets found at the step's start, as
    smartgym's ``project_update_staged``). Returns (Proj[s], whether it changed)."""
    if active is None:
        active = active_facets(theta, lo, hi)
    if active.size == 0:
        return s, False
    normals = facet_normals(theta)[active].T  # (N, p)
    u, _ = nnls(normals, s)
    if not np.any(u > 0.0):
        return s, False
    return s - normals @ u, True


def restore(theta, lo, hi):
    """Theta moved back onto the set after a discrete step: the least-distance problem ``min |delta|`` subject to
    the facets linearized at theta, ``-n_a . delta >= -slack_a`` (NNLS on ``[G^T; h^T]``, e_{N+1}), repeated while a
    facet is violated beyond the layer (at most 4 times), then the smallest uniform shift of f. Returns (theta,
    whether it moved)."""
    theta = theta.copy()
    moved = False
    for attempt in range(6):
        slack = facet_slacks(theta, lo, hi)
        if slack.min() >= -boundary_layer(theta):
            return theta, moved
        moved = True
        if attempt < 4:
            finite = np.isfinite(slack)
            E = np.vstack([-facet_normals(theta)[finite].T, -slack[finite][None, :]])  # (N + 1, p)
            f = np.zeros(N + 1)
            f[N] = 1.0
            u, _ = nnls(E, f)
            res = f - E @ u
            if np.any(u > 0.0) and res[N] > 1e-14:
                theta -= res[:N] / res[N]
                continue
        s_lo = slack[:G].min()
        s_hi = slack[G:].min()
        if s_lo + s_hi >= 0.0:
            theta[0] += (-s_lo if s_lo < 0.0 else s_hi) * math.sqrt(TWO_PI)
        else:  # the band is narrower than f's shape: scale the harmonics too
            c = theta[0] / math.sqrt(TWO_PI)
            umin = s_lo + lo - c
            umax = hi - s_hi - c
            scale = (hi - lo) / (umax - umin) if hi > lo else 0.0
            theta[1:] *= scale
            theta[0] = (lo - scale * umin) * math.sqrt(TWO_PI)
    return theta, moved


BLOCKS = ((slice(0, N), A_MIN, math.inf), (slice(N, 2 * N), B_MIN, B_MAX))  # a_hat >= a_min, b_min <= b_hat <= b_max

# -- the state ----------------------------------------------------------------------------------------
NP = 2 * N
I_X, I_XD, I_V2, I_W = 0, 1, 2, 3
I_RHO = 4
I_P = I_RHO + NP
I_D = I_P + NP * NP
I_TH = I_D + NP
I_L = I_TH + NP
N_STATE = I_L + 2


def initial_state():
    y = np.zeros(N_STATE)
    m0, _ = inertia(X0)
    y[I_X], y[I_XD] = X0, XD0
    y[I_V2] = math.sqrt(max(2.0 * EBAR - m0 * V_HIGH**2, 0.0) / M2)  # V_d2(x0) at V_d(0) = V_high
    y[I_W] = LAM * m0 * XD0
    y[I_TH : I_TH + NP] = initial_theta()
    y[I_L] = 1.0
    return y


def paper_rhs(t, y, info=None, active=None):
    """dy/dt of the closed loop in the first training phase. ``info['projected']`` (if a dict is given) is set
    to True when the projection changed the update direction. ``active``: per block, the facets to project on
    (None: those on the boundary at this state)."""
    x, xd, v2, w = y[I_X], y[I_XD], y[I_V2], y[I_W]
    rho = y[I_RHO:I_P]
    P = y[I_P:I_D].reshape(NP, NP)
    d = y[I_D:I_TH]
    theta = y[I_TH:I_L]
    L = y[I_L : I_L + 2]

    c, s = math.cos(x), math.sin(x)
    M = M0 + M1C * c + M1S * s
    dM = -M1C * s + M1S * c
    C = 0.5 * dM  # dM/dx = 2C

    # the user (the truth): effort times the Hill surface
    a = A0 + A1C * c + A1S * s
    b = B0 + B1C * c
    F = effort(t) * (a - b * xd)

    # reference: the training field of eqs. 28-30 (the supervisor's state is train until T_1 = T_max)
    p = np.array([1.0, 0.0]) if t % (T1 + T2) < T1 else np.array([0.0, 1.0])
    Ldot = -LAM_L * L + LAM_L * p
    levels = np.array([V_HIGH, V_LOW])
    V = float(L @ levels)
    Vx = 0.0
    Vt = float(Ldot @ levels)

    # regressors (eqs. 8, 18) and certainty equivalence (eq. 20)
    psi = basis(x)
    phi = np.concatenate([psi, -xd * psi])
    phi_d = np.concatenate([psi, -V * psi])
    Fd_hat = float(phi_d @ theta)

    # the dynamic damping controller (Part I eqs. 10-35, F_d -> F_d_hat: Part II eq. 16)
    V2 = math.sqrt((2.0 * EBAR - M * V * V) / M2)  # eq. 14
    V2x = -(dM * V * V + 2.0 * M * V * Vx) / (2.0 * M2 * V2)
    V2t = -(M * V * Vt) / (M2 * V2)
    Ma = np.array([[M, 0.0], [0.0, M2]])
    va = np.array([xd, v2])
    Va = np.array([V, V2])  # eq. 12
    pa = Ma @ va  # eq. 15
    Pa = Ma @ Va  # eq. 16
    Delta = np.array([M * Vx + C * V, M2 * V2x]) * xd  # eq. 17
    S = np.array([M * Vt, M2 * V2t])  # eq. 18
    wa = Delta + S
    Gm = (np.outer(wa, Pa) - np.outer(Pa, wa)) / (2.0 * EBAR)  # eq. 20
    R = np.outer(Pa, pa) - np.outer(pa, Pa)  # eq. 21
    B = Fd_hat / (2.0 * EBAR) * np.array([[M * V, M2 * V2], [-M2 * V2, M2 * V]])  # eq. 32
    D = -Gm - GAMMA * R + B  # eq. 34
    Ta = -D @ va  # eq. 35: (T, M2 v2dot)
    T = Ta[0]

    # force observer (eq. 12 corrected) and filtered regressor (eq. 14)
    Ff = LAM * M * xd - w
    wdot = -LAM * w + LAM * (T + C * xd * xd + LAM * M * xd)
    rhodot = -LAM * rho + LAM * phi

    # PAA (eqs. 21-23)
    Pdot = -LAM_F * P + np.outer(rho, rho)
    ddot = -LAM_F * d + rho * Ff
    e1 = xd - V
    direction = -P @ theta + d + phi_d * e1
    thdot = np.empty(NP)
    for i, (block, lo, hi) in enumerate(BLOCKS):
        proj, changed = project(theta[block], direction[block], lo, hi, None if active is None else active[i])
        thdot[block] = MU * proj
        if changed and info is not None:
            info["projected"] = True

    dy = np.empty(N_STATE)
    dy[I_X] = xd
    dy[I_XD] = (F + T - C * xd * xd) / M  # eq. 1
    dy[I_V2] = Ta[1] / M2
    dy[I_W] = wdot
    dy[I_RHO:I_P] = rhodot
    dy[I_P:I_D] = Pdot.ravel()
    dy[I_D:I_TH] = ddot
    dy[I_TH:I_L] = thdot
    dy[I_L : I_L + 2] = Ldot
    return dy


class PeerRun(NamedTuple):
    """The samples ``t_k = k / 1000`` of a peer: position, velocity, flywheel, estimates (rows), and the first
    sample time at which the projection (in the right-hand side or the restore step) changed anything."""

    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    v2: np.ndarray
    theta: np.ndarray
    projection_start: float | None


def sample_times(duration):
    n = int(round(duration * RATE))
    if not 1 <= n or not math.isclose(n * DT, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError("duration must be a positive whole number of control periods")
    return np.arange(n + 1) * DT, n


def plain_numpy_rk4(duration=2.0):
    """RK4 at 1 ms over ``duration`` s of the first training phase, with the per-period restore step."""
    t, n = sample_times(duration)
    if t[-1] > T_MAX:
        raise ValueError(f"the peer models the first training phase only: duration <= T_max = {T_MAX:.4g} s")
    h = DT
    y = initial_state()
    out = np.empty((n + 1, N_STATE))
    out[0] = y
    start = None
    for k in range(n):
        tk = t[k]
        info = {}
        # the step's stages project on the facets on the boundary at its start
        active = [active_facets(y[I_TH:I_L][block], lo, hi) for block, lo, hi in BLOCKS]
        k1 = paper_rhs(tk, y, info, active)
        k2 = paper_rhs(tk + 0.5 * h, y + 0.5 * h * k1, info, active)
        k3 = paper_rhs(tk + 0.5 * h, y + 0.5 * h * k2, info, active)
        k4 = paper_rhs(tk + h, y + h * k3, info, active)
        y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        for block, lo, hi in BLOCKS:
            th, moved = restore(y[I_TH:I_L][block], lo, hi)
            if moved:
                y[I_TH:I_L][block] = th
                info["projected"] = True
        if info and start is None:
            start = float(tk)
        out[k + 1] = y
    return PeerRun(t, out[:, I_X], out[:, I_XD], out[:, I_V2], out[:, I_TH:I_L], start)


PEERS = {"plain_numpy": plain_numpy_rk4}
