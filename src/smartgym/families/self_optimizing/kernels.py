"""Compiled adaptive dynamic damping with force observer and reference generator (Li & Horowitz Part II).

The reference generator of Sec. IV is split in two: the *fields* are evaluated here, from the discrete
state ``q`` (which field is commanded, the frozen parameter snapshots of the optimal-field estimates, the
spline blend between the previous and the new field); the *supervisor* that decides the transitions at
the times T_k is :meth:`smartgym.families.self_optimizing.design.SelfOptimizingController.on_event`, an
event handler the engine calls between chunks of the compiled loop.

Discrete state ``q`` (see :data:`Q_HEADER`): ``[mode, previous mode, T_k, T_sp, training origin,
gain of the current snapshot, gain of the previous snapshot, next event time, k, training phases,
g1, g2, e_opt, dwell, running g1, periods since T_k, delta_a, delta_b, the warm start's verdict (its
disagreement, kept)]``, then the current snapshot
theta*_k (2N) and the previous one (2N), then the commanded field V*_k on the g1 grid (G1_GRID values,
cached at each transition by :func:`cache_commanded_grid`). The compiled per-period ``update`` samples
g1 (eq. 34) into q, so that the supervisor needs nothing but the controller's own state, as on a
machine. A control field is
``V_k*(x) = gain * a*(x) / b*(x)`` (eq. 26 with the snapshot taken at T_k, eq. after Lemma 1); the gain
is rho/(rho+1), lowered when the estimate would leave Theorem 1's velocity band: the band of the wide
bounds, or with ``narrowing`` on, the pointwise band of the bounds narrowed around the snapshot
(:func:`narrowed`, :func:`commanded_gain`), which the projection then keeps in control.

Parameter layout ``cp`` (header, then the packed basis and the packed machine model the controller
assumes): see :data:`HEADER`. The controller never reads the simulated user.

Continuous state ``y[o:]`` (offsets from ``o``), all integrated by the engine:

- ``v2``: the fictitious flywheel (Part I eq. 8);
- ``w``: the observer filter of eq. 12 with its erratum (NOTES.md): from ``F = d/dt(M xd) - C xd^2 - T``,
  ``F_f = lambda/(s+lambda) F = lambda M xd - w`` with ``w = lambda/(s+lambda) [T + C xd^2 + lambda M xd]``;
  ``w(0) = lambda M(x0) xd(0)`` makes ``F_f(0) = 0``, the filter at rest;
- ``rho`` (2N): the filtered regressor of eq. 14, ``rho = lambda/(s+lambda) phi``, ``phi = [1, -xd] (x) Psi(x)``
  (eq. 8 with the orthonormal kernel of eq. 5, Z = I);
- ``d`` (2N) and, last, ``P`` (2N x 2N, row by row, P[i, j] at i n + j): eqs. 22-23, ``Pdot = -lambda_f P +
  rho rho^T``, ``ddot = -lambda_f d + rho F_f``, both from zero, so that ``d = P Theta`` (eq. 24) for a Hill user.
  P is stored whole, not as its triangle, so that every product and update runs over contiguous rows of equal
  length, which vectorize (measured: the triangle's short rows made its product and update twice as dear);
  it stays symmetric bit for bit, because every entry (i, j) is computed with the same operations, in the same
  order, as (j, i) (products ``rho_i rho_j`` commute exactly);
- ``theta`` (2N): eq. 21, ``thetadot = mu Proj[-P theta + d + phi_d e1]`` with ``phi_d = [1, -V_d] (x) Psi(x)``
  (eq. 18); the projection keeps ``a_hat >= a_min`` and ``b_min <= b_hat <= b_max`` everywhere on the circle;
- ``L1, L2``: the training weights of eqs. 29-30.

How P is integrated (continuous mode). Everything is one RK4 step of 1/(rate substeps), but P, (2N)^2 of
the 2 + 7N + (2N)^2 controller states (400 of 472 for N = 10), is left out of the engine's stage
arithmetic (:func:`smartgym.engine.closed_loop.split_steps`): eq. 22 is linear with the forcing
``R = rho rho^T``, so RK4's stage values are ``P_s = a_s P_n + sum_{j<s} b_sj rho_j rho_j^T`` (P_n at the
step's start, rho_j the regressor of stage j, a_s and b_sj polynomials in lambda_f h:
:func:`~smartgym.engine.closed_loop.linear_rk4_weights`) and its result is
``P_{n+1} = a P_n + sum_j b_j rho_j rho_j^T``. Eq. 21 needs P only through ``P_s theta_s = a_s (P_n theta_s) +
sum_{j<s} b_sj rho_j (rho_j . theta_s)``: one product with P_n per stage, rank-one corrections from the
stored stage regressors, and one update of P per step (:func:`self_optimizing_advance`). This is the same
RK4 (4th order, the same stage values in exact arithmetic, so it keeps d and P Theta as consistent as the
full RK4 did); only round-off differs. d (2N) stays in the stage arithmetic. The sampled mode and the
closed-loop right-hand side for the oracle (:func:`self_optimizing_rhs`) keep P in the ODE (eqs. 22-23 as
derivatives, :func:`information_filter`).
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.circle.basis_kernels import (
    basis_combination_pair_tab,
    basis_harmonics,
    basis_values_tab,
    project_update,
    project_update_staged,
    projection_memory_size,
    projection_work_size,
    restore_bounds,
    stage_candidates_size,
)
from smartgym.circle.packed import periodic_eval
from smartgym.engine.closed_loop import _plant_rhs, linear_rk4_weights, sampled_steps, split_steps
from smartgym.engine.period import crank_period
from smartgym.engine.plant import N_PLANT, closed_loop_rhs, closed_loop_stage_rhs
from smartgym.families.velocity_field.kernels import damping_outputs, dynamic_damping, flywheel_applied
from smartgym.machines.kernels import INERTIA_OFFSET, TORQUE_LIMIT
from smartgym.users.kernels import time_sinusoids, user_force, user_force_given, user_time_part

SELF_OPTIMIZING = 2

# header slots of cp
KIND, M2_, EBAR, GAMMA, NB, LAM_OBS, LAM_F, MU, A_MIN, B_MIN, B_MAX, RHO, BASIS_O, MACH_O = range(14)
INV2E, LAM_L, V_HIGH, V_LOW, T1, T2, V_BAND, GRID_O, NARROW, F_MIN = range(14, 24)
HEADER = 24

# state offsets relative to o
S_V2, S_W, RHO0 = 0, 1, 2

# discrete state
TRAIN, CONTROL = 0.0, 1.0
Q_MODE, Q_PREV, Q_TK, Q_TSP, Q_TRAIN0, Q_GAIN, Q_GAIN_PREV, Q_NEXT, Q_K, Q_NTRAIN, Q_G1, Q_G2, Q_EOPT, Q_DWELL = range(
    14
)
Q_G1_RUN, Q_PERIODS = 14, 15  # the running max of eq. 34 since T_k, and the periods counted since T_k
#: the half-widths delta_a, delta_b of the bounds narrowed around the current snapshot (:func:`narrowed`)
Q_DA, Q_DB = 16, 17
#: a warm start's verdict at the end of its confirmation (SelfOptimizingController.on_event), for the summary: the
#: prior's disagreement with the session's data, and kept (1), refused (0) or not judged yet (PRIOR_UNJUDGED)
Q_PRIOR_GAP, Q_PRIOR_KEPT = 18, 19
PRIOR_UNJUDGED = -1.0
Q_HEADER = 20
#: g1 is sampled every this many control periods on this many angles (eq. 34's max over t and x)
G1_EVERY, G1_GRID = 20, 64
#: columns the law records besides the standard four (then the 2N estimates theta_0 ..)
N_OWN_COLUMNS = 10


@kernel(inline=True)
def state_offsets(n):
    """Offsets (relative to the controller's o) of rho, P, d, theta and L for 2N = n parameters. P is last:
    the states before it are those of the engine's stage arithmetic (:func:`split_steps`)."""
    rho = RHO0
    d = rho + n
    th = d + n
    lw = th + n
    p = lw + 2
    return rho, p, d, th, lw


@kernel
def state_size(n):
    """Number of continuous states for 2N = n parameters."""
    return state_offsets(n)[1] + n * n


#: warm-start memories of the projection per parameter block: one per RK4 stage, one for the restore
N_MEMORIES = 5
RESTORE_MEMORY = 4


@kernel(inline=True)
def scratch_offsets(cp, n):
    """Offsets in ``out`` of this law's scratch for 2N = n parameters: the stage regressors rho_0..rho_3
    (4 n, for :func:`self_optimizing_advance`), the projection's work area, then its warm-start memories
    (2 blocks x N_MEMORIES), then (:func:`harmonics_offset`) the basis's harmonics at the stage's x (N), the
    estimates on the g1 grid (:func:`grid_scratch_offset`) and the step's candidate facets of each block
    (:func:`candidates_offset`)."""
    bo = int(cp[BASIS_O])
    rs = 4 + N_OWN_COLUMNS + n
    wo = rs + 4 * n
    mo = wo + projection_work_size(cp, bo)
    return rs, wo, mo, projection_memory_size(cp, bo)


@kernel
def scratch_size(cp):
    """Length of this law's scratch (:func:`scratch_offsets`)."""
    n = 2 * int(cp[NB])
    return shift_offset(cp, n) + n - scratch_offsets(cp, n)[0]


@kernel(inline=True)
def shift_offset(cp, n):
    """Offset in ``out`` of ``theta_hat - theta*_k`` (n entries), the estimate relative to the snapshot that the
    narrowed bounds are centred on (:func:`narrowed`), after the candidate facets."""
    return candidates_offset(cp, n) + 2 * stage_candidates_size(cp, int(cp[BASIS_O]))


@kernel(inline=True)
def candidates_offset(cp, n):
    """Offset in ``out`` of the two blocks' candidate facets of the step (:func:`~smartgym.circle.basis_kernels.
    project_update_staged`), after the g1 grid's estimates."""
    return grid_scratch_offset(cp, n) + 2 * G1_GRID


@kernel(inline=True)
def grid_scratch_offset(cp, n):
    """Offset in ``out`` of the estimates on the g1 grid (:func:`optimality_gap`), after the harmonics."""
    return harmonics_offset(cp, n) + n // 2


@kernel(inline=True)
def harmonics_offset(cp, n):
    """Offset in ``out`` of the basis's harmonics at the law's x (:func:`~smartgym.circle.basis_kernels.
    basis_harmonics`, N slots), after the warm-start memories (:func:`scratch_offsets`)."""
    _rs, _wo, mo, msz = scratch_offsets(cp, n)
    return mo + 2 * N_MEMORIES * msz


@kernel(inline=True)
def _project_blocks(cp, bo, src, so_, dy, tho, n_basis, a_lo, b_lo, b_hi, out, wo, ma, mb, st):
    """The projection of the update ``dy[tho:]`` of a_hat's and b_hat's blocks (eqs. 24-25) onto the bounds
    ``a >= a_lo``, ``b_lo <= b <= b_hi`` of the estimate ``src[so_:]``; at an RK4 stage (``st >= 0``) on the facets
    found at the step's start (:func:`project_update_staged`)."""
    if st < 0:
        project_update(cp, bo, src, so_, dy, tho, a_lo, math.inf, out, wo, ma)
        project_update(cp, bo, src, so_ + n_basis, dy, tho + n_basis, b_lo, b_hi, out, wo, mb)
    else:
        ca = candidates_offset(cp, 2 * n_basis)
        cb = ca + stage_candidates_size(cp, bo)
        project_update_staged(cp, bo, src, so_, dy, tho, a_lo, math.inf, out, wo, ma, ca, st)
        project_update_staged(cp, bo, src, so_ + n_basis, dy, tho + n_basis, b_lo, b_hi, out, wo, mb, cb, st)


@kernel(inline=True)
def narrowed(cp, q, t):
    """True while the projection keeps the bounds narrowed around the snapshot theta*_k (``controller.bounds.
    narrowing``; see :meth:`smartgym.families.self_optimizing.design.SelfOptimizingController.on_event`): in a control
    phase, and in the blend out of one, where V_d may still exceed Theorem 1's band of the wide bounds. Elsewhere
    (training, and always with narrowing off) the wide bounds a_min, b_min, b_max of Assumption 1."""
    if cp[NARROW] <= 0.0:
        return False
    if q[Q_MODE] == CONTROL:
        return True
    return q[Q_PREV] == CONTROL and t < q[Q_TK] + q[Q_TSP]


@kernel(inline=True)
def shift_estimate(y, tho, q, out, so, n, sign):
    """``out[so:so + n] = theta_hat - theta*_k`` (sign > 0), or back: ``y[tho:] = out[so:] + theta*_k`` (sign < 0).
    The narrowed set ``{a_hat - a* >= -delta_a, |b_hat - b*| <= delta_b}`` is the wide projection's kind of set
    (constant bounds on a function of the basis) for the shifted estimate, so the same projection serves."""
    for i in range(n):
        if sign > 0.0:
            out[so + i] = y[tho + i] - q[Q_HEADER + i]
        else:
            y[tho + i] = out[so + i] + q[Q_HEADER + i]


@kernel(inline=True)
def training_square_wave(cp, t):
    """p(t) of eq. 30: (1, 0) for the first T1 of every T1 + T2, then (0, 1); t from the training origin."""
    period = cp[T1] + cp[T2]
    if t < 0.0 or (t % period) < cp[T1]:
        return 1.0, 0.0
    return 0.0, 1.0


@kernel(inline=True)
def smoothstep(tau):
    """Quintic spline from 0 to 1 on [0, 1] with zero first and second derivatives at both ends: the
    'polynomial spline of sufficiently high order' of Sec. IV-B item 4 (V_d stays C2 in t)."""
    if tau <= 0.0:
        return 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * tau + t2)


@kernel
def commanded_field(cp, q, mode, snap, gain, ang, tab, too, L1, L2, dL1, dL2):
    """V_k^com of Sec. IV-B item 3 and its partials: the training field (eq. 28) or a frozen V_k*(x). ``tab[too:]``
    holds the basis's harmonics at x (:func:`~smartgym.circle.basis_kernels.basis_harmonics`)."""
    if mode == TRAIN:
        return L1 * cp[V_HIGH] + L2 * cp[V_LOW], 0.0, dL1 * cp[V_HIGH] + dL2 * cp[V_LOW]
    nb = int(cp[NB])
    bo = int(cp[BASIS_O])
    a, da, b, db = basis_combination_pair_tab(cp, bo, ang, tab, too, q, snap, snap + nb)
    ib = 1.0 / b
    return gain * a * ib, gain * (da * b - a * db) * ib * ib, 0.0


@kernel
def reference_field(cp, q, t, ang, tab, too, L1, L2, dL1, dL2):
    """V_d(x, t) of Sec. IV-B item 4: the new commanded field, blended from the previous one over T_sp."""
    n = 2 * int(cp[NB])
    V, Vx, Vt = commanded_field(cp, q, q[Q_MODE], Q_HEADER, q[Q_GAIN], ang, tab, too, L1, L2, dL1, dL2)
    tsp = q[Q_TSP]
    if tsp > 0.0 and t < q[Q_TK] + tsp:
        s, ds = smoothstep((t - q[Q_TK]) / tsp)
        P, Px, Pt = commanded_field(cp, q, q[Q_PREV], Q_HEADER + n, q[Q_GAIN_PREV], ang, tab, too, L1, L2, dL1, dL2)
        return P + s * (V - P), Px + s * (Vx - Px), Pt + s * (Vt - Pt) + (V - P) * ds / tsp
    return V, Vx, Vt


@kernel(reassociate=True)
def information_filter(y, dy, n, ro, po, do_, tho, lam_f, Ff):
    """The PAA's information filter (eqs. 22-23) and ``-P theta + d`` (eq. 21): ``dP = -lambda_f P + rho rho^T``,
    ``dd = -lambda_f d + rho F_f`` into dy, and ``d - P theta`` into dy's theta slots. The sums may be reordered
    (``reassociate``) so that they vectorize: they feed the estimates, not the torque's energy balance; dP's
    entries are sums of two terms, symmetric in (i, j) whatever the order."""
    for i in range(n):
        prow = y[po + i * n : po + (i + 1) * n]
        dprow = dy[po + i * n : po + (i + 1) * n]
        rr = y[ro : ro + n]
        th = y[tho : tho + n]
        ri = rr[i]
        acc = 0.0
        for j in range(n):
            acc += prow[j] * th[j]
        for j in range(n):
            dprow[j] = -lam_f * prow[j] + ri * rr[j]
        dy[tho + i] = y[do_ + i] - acc
        dy[do_ + i] = -lam_f * y[do_ + i] + ri * Ff


@kernel(reassociate=True)
def stage_information(y, base, dy, n, ro, po, do_, tho, lam_f, Ff, out, rs, st, h):
    """Eqs. 21-23 at RK4 stage st with P in closed form (module docstring): ``dd = -lambda_f d + rho F_f`` into
    dy, ``d - P_s theta`` into dy's theta slots with ``P_s theta = a_s (P_n theta) + sum_{j<st} b_sj rho_j
    (rho_j . theta)``, P_n read from ``base`` (the step's start), the stage regressors rho_j from ``out[rs:]``,
    where this stage's rho is stored for the later stages and for :func:`self_optimizing_advance`. The sums
    may be reordered (``reassociate``), as in :func:`information_filter`. ``(P_n theta)_i`` is the dot product of
    row i with theta: reads only, which vectorize (measured: the column form ``sum_j theta_j P_n[j, :]``, which
    writes dy at every multiply-add, made the steady state of crank-part2 10% slower)."""
    a_s, b0, b1, b2, _b3 = linear_rk4_weights(lam_f, h, st)
    for i in range(n):
        out[rs + st * n + i] = y[ro + i]
        dy[do_ + i] = -lam_f * y[do_ + i] + y[ro + i] * Ff
        dy[tho + i] = y[do_ + i]
    th = y[tho : tho + n]
    dth = dy[tho : tho + n]
    for i in range(n):
        prow = base[po + i * n : po + (i + 1) * n]
        acc = 0.0
        for j in range(n):
            acc += prow[j] * th[j]
        dth[i] -= a_s * acc
    for j in range(st):
        b = b0 if j == 0 else (b1 if j == 1 else b2)
        r = out[rs + j * n : rs + (j + 1) * n]
        acc = 0.0
        for i in range(n):
            acc += r[i] * th[i]
        c = b * acc
        for i in range(n):
            dth[i] -= c * r[i]


@kernel
def self_optimizing_advance(cp, y, o, out, h):
    """The end of an RK4 step of eq. 22 in closed form (module docstring): ``P <- a P + sum_j b_j rho_j rho_j^T``,
    with the four stage regressors that :func:`stage_information` stored. Written as ``sum_j s_j w_j w_j^T``
    with ``w_j = sqrt(|b_j|) rho_j`` (overwriting rho_j, whose use ends here) and s_j the sign of b_j: entry
    (i, j) is then ``a P_ij + (s_0 w_0i) w_0j + ...``, the same products as entry (j, i) (a sign change is
    exact), added in the same order, so P stays symmetric bit for bit. Not reassociated, for that reason."""
    n = 2 * int(cp[NB])
    po = o + state_offsets(n)[1]
    rs = scratch_offsets(cp, n)[0]
    a, b0, b1, b2, b3 = linear_rk4_weights(cp[LAM_F], h, 4)
    w0 = out[rs : rs + n]
    w1 = out[rs + n : rs + 2 * n]
    w2 = out[rs + 2 * n : rs + 3 * n]
    w3 = out[rs + 3 * n : rs + 4 * n]
    q0 = math.sqrt(abs(b0))
    q1 = math.sqrt(abs(b1))
    q2 = math.sqrt(abs(b2))
    q3 = math.sqrt(abs(b3))
    for i in range(n):
        w0[i] *= q0
        w1[i] *= q1
        w2[i] *= q2
        w3[i] *= q3
    g0 = math.copysign(1.0, b0)
    g1 = math.copysign(1.0, b1)
    g2 = math.copysign(1.0, b2)
    g3 = math.copysign(1.0, b3)
    for i in range(n):
        prow = y[po + i * n : po + (i + 1) * n]
        c0 = g0 * w0[i]
        c1 = g1 * w1[i]
        c2 = g2 * w2[i]
        c3 = g3 * w3[i]
        for j in range(n):
            prow[j] = a * prow[j] + c0 * w0[j] + c1 * w1[j] + c2 * w2[j] + c3 * w3[j]


@kernel
def self_optimizing_control(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """The law with P in the ODE (eqs. 22-23 as derivatives), for the sampled mode and the runtime: one RK4 step
    of the controller's state per control period (:func:`smartgym.engine.period.controller_rk4_step`), whose first
    stage is the only one with ``full`` outputs. That stage finds the projection's candidate facets and the three
    others project on the same ones (:func:`~smartgym.circle.basis_kernels.project_update_staged`), as the
    continuous mode's stages do; the update's :func:`~smartgym.circle.basis_kernels.restore_bounds` puts back
    once per period what a stage overshot. Measured (Runtime.step, 100,000 periods of crank-part2, load
    about 1): in the training window (2-12 s) p50 25 -> 6-12 us; over the run p99 30-35 -> 11-16 us. See
    :func:`_law`."""
    _law(cp, q, t, ang, xd, f_meas, y, y, -1, 0 if full else 1, 0.0, dy, o, out, full)


@kernel
def self_optimizing_ode_control(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """The law with P in the ODE and the projection decided at every evaluation (no RK4 stage to share it): the
    closed-loop right-hand side of the oracle (:func:`self_optimizing_rhs`), whose solver calls it at states of
    its own choosing."""
    _law(cp, q, t, ang, xd, f_meas, y, y, -1, -1, 0.0, dy, o, out, full)


@kernel(inline=True)
def self_optimizing_stage_control(cp, q, t, ang, xd, f_meas, y, base, st, h, dy, o, out, full):
    """The law at RK4 stage st (0-3) of a step of length h from the state ``base`` of
    :func:`smartgym.engine.closed_loop.split_steps`, P in closed form: see :func:`_law`."""
    _law(cp, q, t, ang, xd, f_meas, y, base, st, st, h, dy, o, out, full)


# inlined into its forwarders, each compiled once (the continuous loop's right-hand side, the sampled loop's and
# the runtime's control, the oracle's): as a kernel of its own it was one more level at which LLVM re-optimizes
# the projection below it (smartgym._jit)
@kernel(inline=True)
def _law(cp, q, t, ang, xd, f_meas, y, base, st, pst, h, dy, o, out, full):
    """The adaptive dynamic damping controller of Part II eqs. 15-25 with the reference of Sec. IV.

    ``st`` is the RK4 stage (0-3) of a step of length h from the state ``base`` of
    :func:`smartgym.engine.closed_loop.split_steps`, P in closed form (:func:`stage_information`); -1 for
    the law with P in the ODE (:func:`information_filter`; base and h unused). ``pst`` is the projection's stage:
    0 finds the candidate facets of the step, 1-3 project on those (:func:`_project_blocks`), -1 decides them at
    this evaluation alone. ``out`` holds the outputs, then this law's scratch after ``4 + N_OWN_COLUMNS + 2N``
    entries (:func:`scratch_offsets`)."""
    n_basis = int(cp[NB])
    n = 2 * n_basis
    bo = int(cp[BASIS_O])
    mo = int(cp[MACH_O])
    M2 = cp[M2_]
    Ebar = cp[EBAR]
    lam = cp[LAM_OBS]
    lam_f = cp[LAM_F]
    ro, po, do_, tho, lo = state_offsets(n)
    ro += o
    po += o
    do_ += o
    tho += o
    lo += o
    v2 = y[o + S_V2]

    # Psi(x) enters up to seven combinations at this x (the commanded and previous fields' a* and b*, a_hat,
    # b_hat, phi_d): the basis's harmonics are computed once, into the scratch, and each combination reads them
    hs = harmonics_offset(cp, n)
    basis_harmonics(cp, bo, ang, out, hs)

    # Reference (Sec. IV): training weights L of eqs. 29-30, then the commanded and blended field.
    L1 = y[lo]
    L2 = y[lo + 1]
    p1, p2 = training_square_wave(cp, t - q[Q_TRAIN0])
    lamL = cp[LAM_L]
    dL1 = -lamL * L1 + lamL * p1
    dL2 = -lamL * L2 + lamL * p2
    V, Vx, Vt = reference_field(cp, q, t, ang, out, hs, L1, L2, dL1, dL2)

    # Certainty equivalence (eq. 20): F_d_hat = a_hat(x) - b_hat(x) V_d.
    a_hat, _, b_hat, _ = basis_combination_pair_tab(cp, bo, ang, out, hs, y, tho, tho + n_basis)
    Fd = a_hat - b_hat * V

    # Dynamic damping (Part I eqs. 30-35 with B of eq. 32 built on F_d_hat: Part II eq. 16).
    M, dM = periodic_eval(cp, mo + INERTIA_OFFSET, ang)
    lim = cp[mo + TORQUE_LIMIT]  # the actuator's, as the controller knows it (the anti-windup)
    torque, dv2, V2, D11, _, D22 = dynamic_damping(M, dM, V, Vx, Vt, Fd, xd, v2, M2, Ebar, cp[INV2E], cp[GAMMA], lim)
    dy[o + S_V2] = dv2

    # Force observer (eq. 12, corrected): F_f = lambda M xd - w, w' = -lambda w + lambda r.
    r = torque + 0.5 * dM * xd * xd + lam * M * xd
    dy[o + S_W] = -lam * y[o + S_W] + lam * r
    Ff = lam * M * xd - y[o + S_W]

    # PAA (eqs. 21-23): s = -P theta + d + phi_d e1 with phi_d = (Psi, -V Psi), accumulated in the theta
    # slots of dy.
    e1 = xd - V
    rs, wo, mo, msz = scratch_offsets(cp, n)
    if st < 0:
        information_filter(y, dy, n, ro, po, do_, tho, lam_f, Ff)
    else:
        stage_information(y, base, dy, n, ro, po, do_, tho, lam_f, Ff, out, rs, st, h)
    # Psi(x) is written into the rho-derivative slots, then consumed in place.
    basis_values_tab(cp, bo, ang, out, hs, dy, ro)
    for i in range(n_basis):
        psi = dy[ro + i]
        dy[tho + i] += psi * e1
        dy[tho + n_basis + i] -= V * psi * e1
        dy[ro + i] = -lam * y[ro + i] + lam * psi
        dy[ro + n_basis + i] = -lam * y[ro + n_basis + i] - lam * xd * psi
    # each block at each stage keeps the facets its projection ended on: the next step's projection at the
    # same stage starts from them (the stage states differ, and so do their active facets)
    slot = max(pst, 0)
    ma = mo + slot * msz
    mb = mo + (N_MEMORIES + slot) * msz
    # the set projected on: the wide bounds, or those narrowed around the snapshot, for theta_hat - theta*_k.
    # Two call sites, each on one array: a projection reading an array that may be y or out (a phi of the two)
    # was measured 10% slower on the whole Part II run, narrowing off.
    if narrowed(cp, q, t):
        so_ = shift_offset(cp, n)
        shift_estimate(y, tho, q, out, so_, n, 1.0)
        _project_blocks(cp, bo, out, so_, dy, tho, n_basis, -q[Q_DA], -q[Q_DB], q[Q_DB], out, wo, ma, mb, pst)
    else:
        _project_blocks(cp, bo, y, tho, dy, tho, n_basis, cp[A_MIN], cp[B_MIN], cp[B_MAX], out, wo, ma, mb, pst)
    mu = cp[MU]
    for i in range(n):
        dy[tho + i] *= mu
    dy[lo] = dL1
    dy[lo + 1] = dL2

    if not damping_outputs(out, full, torque, V, V2, D11, D22, xd, v2, M, M2):
        return
    out[7] = Ff
    out[8] = a_hat
    out[9] = b_hat
    out[10] = q[Q_MODE]
    out[11] = q[Q_G1]
    out[12] = q[Q_G2]
    out[13] = q[Q_EOPT]
    for i in range(n):
        out[4 + N_OWN_COLUMNS + i] = y[tho + i]


@kernel
def self_optimizing_rhs(t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop with this law, P in the ODE (for the oracle): user, law, plant and ledger."""
    return closed_loop_rhs(self_optimizing_ode_control, user_force, t, y, dy, mp, up, cp, q, out, full)


@kernel
def self_optimizing_stage_rhs(st, h, t, e, y, base, dy, mp, up, cp, q, out, full):
    """The continuous closed loop at RK4 stage st, P in closed form (:func:`split_steps`)."""
    return closed_loop_stage_rhs(
        self_optimizing_stage_control, user_force_given, st, h, t, e, y, base, dy, mp, up, cp, q, out, full
    )


@kernel(inline=True)
def grid_estimates(cp, j, theta, to):
    """(a, b) of the estimate ``theta[to:to + 2N]`` (a's N coefficients, then b's) at the g1 grid point x_j, from
    the harmonics packed with the grid (:func:`grid_harmonics`)."""
    nb = int(cp[NB])
    bo = int(cp[BASIS_O])
    ang = grid_angle(cp, j)
    go = grid_harmonics(cp, j)
    a, _, b, _ = basis_combination_pair_tab(cp, bo, ang, cp, go, theta, to, to + nb)
    return a, b


@kernel(inline=True)
def _band_gain(cp, peak):
    """rho/(rho+1), lowered so that the commanded field's peak ``gain * max a/b`` stays below 98% of Theorem 1's
    band V_d < (a_min - F_min)/b_max."""
    g = cp[RHO] / (cp[RHO] + 1.0)
    limit = 0.98 * cp[V_BAND]
    return g if g * peak < limit else g * limit / (g * peak)


@kernel(inline=True)
def _narrow_ratio(cp, j, a, b, da, db):
    """At the g1 grid point x_j, the largest gain g with ``g a/b <= 0.98 (a - delta_a - F_min)/(b + delta_b)``:
    Theorem 1's band for the bounds narrowed around this estimate, ``a_min(x) = a(x) - delta_a``, ``b_max(x) = b(x)
    + delta_b`` (Assumption 1 takes bounds as functions of x; the band is then pointwise), and with
    ``g a/b <= 0.98 sqrt(2 Ebar/M(x_j))``, the flywheel's limit (Part I eq. 14: V_d2 real): Ebar is designed for
    the wide band, and the narrowed band has no upper bound, a having none (Assumption 1)."""
    M, _ = periodic_eval(cp, int(cp[MACH_O]) + INERTIA_OFFSET, grid_angle(cp, j))
    band = (a - da - cp[F_MIN]) / (b + db)
    energy = math.sqrt(2.0 * cp[EBAR] / M)
    return 0.98 * min(band, energy) * b / a


@kernel
def commanded_gain(cp, theta, to, da, db):
    """rho/(rho+1), lowered so that the field gain a/b the supervisor would command for this estimate stays within
    98% of Theorem 1's band: V_d < (a_min - F_min)/b_max with the wide bounds, or, with narrowing on (half-widths
    da, db around this estimate), the pointwise band of the narrowed bounds and the flywheel's energy limit
    (:func:`_narrow_ratio`)."""
    g = cp[RHO] / (cp[RHO] + 1.0)
    peak = 0.0
    for j in range(G1_GRID):
        a, b = grid_estimates(cp, j, theta, to)
        peak = max(peak, a / b)
        if cp[NARROW] > 0.0:
            g = min(g, _narrow_ratio(cp, j, a, b, da, db))
    if cp[NARROW] > 0.0:
        return max(g, 0.0)
    return _band_gain(cp, peak)


@kernel(inline=True)
def narrowing_widths(cp, amin_est, bmin_est, bmax_est):
    """The half-widths (delta_a, delta_b) of the bounds narrowed around an estimate whose extremes over the circle
    are given: ``narrowing`` times its least a and least b, cut so that the narrowed set lies inside the wide one
    (``a* - delta_a >= a_min``, ``b_min <= b* -+ delta_b <= b_max``), never negative."""
    m = cp[NARROW]
    da = max(min(m * amin_est, amin_est - cp[A_MIN]), 0.0)
    db = max(min(m * bmin_est, bmin_est - cp[B_MIN], cp[B_MAX] - bmax_est), 0.0)
    return da, db


@kernel
def optimality_gap(cp, q, y, tho, out, go_):
    """The quantity of eq. 34 at this instant: max over x of |J*(x, Theta_hat) - J(x, V*_{k-1}(x), Theta_hat)|,
    J* at the field the supervisor would command now (Theorem 1's band respected, :func:`commanded_gain`),
    V*_{k-1} the field commanded last (its values on the grid, cached in q by :func:`cache_commanded_grid`).
    The estimates on the grid are evaluated once, into ``out[go_:go_ + 2 G1_GRID]``, for both the gain and the
    gap."""
    nb = int(cp[NB])
    r = cp[RHO]
    peak = 0.0
    amin = math.inf
    bmin = math.inf
    bmax = -math.inf
    for j in range(G1_GRID):
        a, b = grid_estimates(cp, j, y, tho)
        out[go_ + j] = a
        out[go_ + G1_GRID + j] = b
        peak = max(peak, a / b)
        amin = min(amin, a)
        bmin = min(bmin, b)
        bmax = max(bmax, b)
    g_now = _band_gain(cp, peak)
    if cp[NARROW] > 0.0:
        # the gain the supervisor would command for this estimate, its narrowed band from the grid's extremes
        da, db = narrowing_widths(cp, amin, bmin, bmax)
        g_now = cp[RHO] / (cp[RHO] + 1.0)
        for j in range(G1_GRID):
            g_now = min(g_now, _narrow_ratio(cp, j, out[go_ + j], out[go_ + G1_GRID + j], da, db))
        g_now = max(g_now, 0.0)
    vo = Q_HEADER + 4 * nb
    worst = 0.0
    for j in range(G1_GRID):
        a = out[go_ + j]
        b = out[go_ + G1_GRID + j]
        v_best = g_now * a / b
        v_prev = q[vo + j]
        if r == 1.0:  # the usual power objective: v**1 is v, exactly, without a libm pow
            worst = max(worst, abs(v_best * (a - b * v_best) - v_prev * (a - b * v_prev)))
        else:
            worst = max(worst, abs(v_best**r * (a - b * v_best) - v_prev**r * (a - b * v_prev)))
    return worst


@kernel
def cache_commanded_grid(cp, q):
    """V*_k on the g1 grid, from the snapshot in q, into ``q[Q_HEADER + 4N:]``: the commanded field is frozen
    between transitions, so :func:`optimality_gap` reads it instead of evaluating it every time."""
    vo = Q_HEADER + 4 * int(cp[NB])
    for j in range(G1_GRID):
        sa, sb = grid_estimates(cp, j, q, Q_HEADER)
        q[vo + j] = q[Q_GAIN] * sa / sb


@kernel(inline=True)
def grid_row(cp):
    """Length of a row of the g1 grid's table at ``cp[GRID_O]``: ``angle(x_j)`` (3), then the basis's harmonics at
    x_j (N, :func:`~smartgym.circle.basis_kernels.basis_harmonics`)."""
    return 3 + int(cp[NB])


@kernel(inline=True)
def grid_angle(cp, j):
    """``angle(x_j)`` of the g1 grid point ``x_j = 2 pi j / G1_GRID``, from the table packed at ``cp[GRID_O]``."""
    go = int(cp[GRID_O]) + grid_row(cp) * j
    return (cp[go], cp[go + 1], cp[go + 2])


@kernel(inline=True)
def grid_harmonics(cp, j):
    """Offset in cp of the basis's harmonics at the g1 grid point x_j (:func:`fill_grid_harmonics`): the grid's
    combinations (eq. 34's max over x, the commanded field, the gain) are then dot products, the trigonometric
    recursion done once when the controller is packed."""
    return int(cp[GRID_O]) + grid_row(cp) * j + 3


@kernel
def fill_grid_harmonics(cp):
    """Write the harmonics of every g1 grid point into its row (:func:`grid_row`), from the angles packed there."""
    bo = int(cp[BASIS_O])
    for j in range(G1_GRID):
        basis_harmonics(cp, bo, grid_angle(cp, j), cp, grid_harmonics(cp, j))


@kernel
def self_optimizing_update(cp, q, t, y, o, out, x, xd):
    """Once per control period: bring theta back into the bounds (the wide ones, or those narrowed around the
    snapshot: :func:`narrowed`) if the integrator overshot the projection, and sample g1 (eq. 34) for the
    supervisor's next transition."""
    n_basis = int(cp[NB])
    tho = o + state_offsets(2 * n_basis)[3]
    bo = int(cp[BASIS_O])
    _rs, wo, mo, msz = scratch_offsets(cp, 2 * n_basis)
    ma = mo + RESTORE_MEMORY * msz
    mb = mo + (N_MEMORIES + RESTORE_MEMORY) * msz
    n = 2 * n_basis
    if narrowed(cp, q, t):
        so_ = shift_offset(cp, n)
        shift_estimate(y, tho, q, out, so_, n, 1.0)
        ca = restore_bounds(cp, bo, out, so_, -q[Q_DA], math.inf, out, wo, ma)
        cb = restore_bounds(cp, bo, out, so_ + n_basis, -q[Q_DB], q[Q_DB], out, wo, mb)
        if ca or cb:
            shift_estimate(y, tho, q, out, so_, n, -1.0)
    else:
        restore_bounds(cp, bo, y, tho, cp[A_MIN], math.inf, out, wo, ma)
        restore_bounds(cp, bo, y, tho + n_basis, cp[B_MIN], cp[B_MAX], out, wo, mb)
    q[Q_PERIODS] += 1.0
    if q[Q_K] > 0.0 and int(q[Q_PERIODS]) % G1_EVERY == 0:  # an integer's remainder: no libm fmod per period
        q[Q_G1_RUN] = max(q[Q_G1_RUN], optimality_gap(cp, q, y, tho, out, grid_scratch_offset(cp, 2 * n_basis)))


@kernel
def self_optimizing_applied(cp, q, y, o, out, command, torque, xd, dt):
    """The engine's per-period ``applied`` (:mod:`smartgym.engine.closed_loop`), on the torque applied over the
    period just stepped where it differs from the law's ``command`` (a cut the law is not told of):

    - the flywheel of Part I's dynamic damping, which this law keeps (Part II eq. 16), books the energy the machine
      really exchanged (:func:`smartgym.families.velocity_field.kernels.flywheel_applied`);
    - the force observer (eq. 12, corrected: ``w' = -lambda w + lambda r``, ``r = T + C xd^2 + lambda M xd``) is a
      model of the machine, ``F = d/dt(M xd) - C xd^2 - T``, in which T is the torque the motor applied: fed the
      command, its estimate ``F_f = lambda M xd - w`` is off by the filtered cut, lambda/(s+lambda) (T - T_a)
      (measured: 16 N m under a 10 N m torque_saturation against a 42 N m user, 0.06 N m with no cut). The law's
      RK4 step of w is linear in its forcing: ``w_n+1 = a w_n + sum_j b_j lambda r_j`` with ``a = R(-lambda dt)``,
      RK4's polynomial, and ``sum_j b_j = (1 - a) / lambda`` (a constant forcing's fixed point;
      :func:`~smartgym.engine.closed_loop.linear_rk4_weights`). With the applied torque held in place of the
      law's at its four stages, w takes ``(1 - a) (T_a - T)`` more, exact for stage torques equal to the first
      one's, T = ``command`` (they differ by the law's change over one period: a term of order dt^2)."""
    lim = cp[int(cp[MACH_O]) + TORQUE_LIMIT]  # the law's own limit (the anti-windup's)
    flywheel_applied(y, o + S_V2, cp[M2_], lim, out, command, torque, xd, dt)
    if torque != command:
        a = linear_rk4_weights(cp[LAM_OBS], dt, 4)[0]
        y[o + S_W] += (1.0 - a) * (torque - command)


# -- the engine's loops for this family (smartgym.engine.closed_loop): compiled with its kernels, cached --
@kernel(inline=True)
def self_optimizing_n_rk(cp):
    """The length of the state RK4 integrates in :func:`split_steps` (the plant, then the states before P)."""
    return N_PLANT + state_offsets(2 * int(cp[NB]))[1]


@kernel
def self_optimizing_continuous(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The continuous closed loop of this family (:func:`~smartgym.engine.closed_loop.split_steps`: RK4, P in
    closed form)."""
    n_rk = self_optimizing_n_rk(cp)
    split_steps(
        self_optimizing_stage_rhs,
        self_optimizing_update,
        self_optimizing_advance,
        n_rk,
        user_time_part,
        time_sinusoids,
        k0,
        k1,
        t0,
        dt,
        nsub,
        y,
        rec,
        mp,
        up,
        cp,
        q,
        out,
        work,
        io,
        final,
    )


@kernel
def self_optimizing_sampled(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The sampled-data loop of this family (:func:`~smartgym.engine.closed_loop.sampled_steps`)."""
    sampled_steps(self_optimizing_control, self_optimizing_update, self_optimizing_applied, user_force, _plant_rhs,
                  k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)  # fmt: skip


@kernel
def self_optimizing_period(phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """One control period of this family on a measurement (:func:`~smartgym.engine.period.crank_period`), for
    :class:`smartgym.runtime.Runtime`: the same law and update as the sampled loop, named here so that it is
    cached."""
    return crank_period(self_optimizing_control, self_optimizing_update, self_optimizing_applied,
                        phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc)  # fmt: skip
