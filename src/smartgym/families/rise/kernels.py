"""Compiled RISE velocity tracking with an online extremum search (Kapadia, Tatlicioglu & Dawson).

The machine is ``J qdd = tau + u`` (eq. 1) with J unknown to the controller; the user torque tau is measured.
With ``e = qd - qd_d`` (eq. 5) the control is ``u = T - tau`` (eq. 8), where the auxiliary input of eq. 18 is

    ``T = (ks + 1) [e(t0) - e(t) - int_t0^t e] - (beta1 + beta2) int_t0^t sgn(e)``,

so that ``T(t0) = 0``. Its two integrals are the controller's continuous state, integrated by the engine.

The desired velocity qd_d is a set-point ``s`` (from the search, or constant) through four first-order lags
of rate omega (``qd_d = omega^4 / (s + omega)^4 s``): a step of s then gives a qd_d whose first three
derivatives are continuous and whose fourth is bounded. Eq. 5 assumes qd_d and its first two derivatives
bounded; eq. 17 needs the second and third bounded (``N_d = -J qd_d''``, eq. 14, and its derivative).

The search (Sec. V, after Zhang, Dawson, Dixon & Xian 2006) runs in the discrete state q, advanced once per
control period by :func:`rise_update`, as it would at a fixed rate on a machine: hold a set-point, wait
``settle`` seconds for the filter and the tracking to settle, then average the measured objective
``tau qd^rho`` over at least ``average`` seconds, extended to a whole number of turns (a user whose strength
varies with the angle would otherwise bias each measurement by where the window starts and ends; the
integral of the objective is a continuous state, so the average is exact, not a sum of samples), report
minus that to Brent's minimization (the state machine of :mod:`smartgym.references.extremum_kernels`), and
hold the next point it asks for.

Parameter layout ``cp``: see :data:`HEADER`. Continuous state ``y[o:]``: ``[int e, int sgn e, f1, f2, f3, f4,
int tau qd^rho]`` with ``qd_d = f4``. Discrete state ``q``: see :data:`Q_HEADER`, then the Brent state, then the
log of evaluations (set-point, average objective) pairs.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel
from smartgym.engine.closed_loop import _plant_rhs, continuous_steps, sampled_steps
from smartgym.engine.period import crank_period, no_applied
from smartgym.engine.plant import closed_loop_rhs
from smartgym.references.extremum_kernels import (
    BRENT_STATE_SIZE,
    brent_best,
    brent_done,
    brent_point,
    brent_report,
)
from smartgym.users.kernels import user_force

RISE = 3
TWO_PI = 2.0 * math.pi

# cp header
KIND, KS, BETA, RHO, OMEGA, REF, SETTLE, AVERAGE, MAX_EVAL = range(9)
HEADER = 9
REF_CONSTANT, REF_SEARCH = 0.0, 1.0

# continuous state offsets from o
S_IE, S_ISG, S_F1, S_F2, S_F3, S_F4, S_IP = range(7)
N_STATE = 7

# discrete state
Q_SET, Q_PHASE, Q_T0, Q_IP0, Q_NEVAL, Q_X0, Q_XEND = range(7)
Q_HEADER = 7
Q_BRENT = Q_HEADER
Q_LOG = Q_BRENT + BRENT_STATE_SIZE
SETTLING, AVERAGING, DONE = 0.0, 1.0, 2.0

#: columns the law records besides the standard four (e1 = e of eq. 5, named as in the other controllers)
OWN_COLUMNS = ("e1", "auxiliary_input", "setpoint", "measured_objective", "search_phase")


@kernel(inline=True)
def objective_rate(tau, xd, rho):
    """The measured criterion ``tau qd^rho`` (Kapadia eq. 3, Part I eq. 5), extended oddly to qd < 0 so that it
    stays defined (and finite) for any rho while the machine moves backwards."""
    if xd >= 0.0:
        return tau * xd**rho
    return -tau * (-xd) ** rho


@kernel
def rise_control(cp, q, t, ang, xd, f_meas, y, dy, o, out, full):
    """Eqs. 5, 8, 18 and the set-point filter: the engine's ``law``. ``f_meas`` is the measured user torque."""
    ks = cp[KS]
    beta = cp[BETA]
    w = cp[OMEGA]
    f1 = y[o + S_F1]
    f2 = y[o + S_F2]
    f3 = y[o + S_F3]
    qdd = y[o + S_F4]
    e = xd - qdd
    # eq. 18's e(t0) is 0: the set-point filter starts at rest at the initial velocity (RiseController.initial_state)
    aux = (ks + 1.0) * (-e - y[o + S_IE]) - beta * y[o + S_ISG]
    u = aux - f_meas
    dy[o + S_IE] = e
    dy[o + S_ISG] = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
    dy[o + S_F1] = w * (q[Q_SET] - f1)
    dy[o + S_F2] = w * (f1 - f2)
    dy[o + S_F3] = w * (f2 - f3)
    dy[o + S_F4] = w * (f3 - qdd)
    p = objective_rate(f_meas, xd, cp[RHO])
    dy[o + S_IP] = p
    out[0] = u
    out[1] = qdd
    # the controller stores nothing: the energy leaving the machine through it is what the motor absorbs
    out[2] = -u * xd
    out[3] = 0.0
    if full:
        out[4] = e
        out[5] = aux
        out[6] = q[Q_SET]
        out[7] = p
        out[8] = q[Q_PHASE]


@kernel
def rise_rhs(t, y, dy, mp, up, cp, q, out, full):
    """The continuous closed loop with this law (the engine's ``rhs``): user, law, plant and ledger."""
    return closed_loop_rhs(rise_control, user_force, t, y, dy, mp, up, cp, q, out, full)


@kernel
def rise_update(cp, q, t, y, o, out, x, xd):
    """Once per control period: advance the online search (Sec. V) at the sample time t, on the measured
    position x (the averaging window ends on a whole turn of the crank as the machine measured it)."""
    if cp[REF] != REF_SEARCH or q[Q_PHASE] == DONE:
        return
    if q[Q_PHASE] == SETTLING:
        if t - q[Q_T0] >= cp[SETTLE] - 1e-9:
            q[Q_PHASE] = AVERAGING
            q[Q_T0] = t
            q[Q_IP0] = y[o + S_IP]
            q[Q_X0] = x
            q[Q_XEND] = math.inf
        return
    elapsed = t - q[Q_T0]
    if elapsed < cp[AVERAGE] - 1e-9:
        return
    if q[Q_XEND] == math.inf:
        # the window's length is reached: extend it to the next whole turn (if the crank turns at all)
        turns = (x - q[Q_X0]) / TWO_PI
        q[Q_XEND] = q[Q_X0] + TWO_PI * math.ceil(turns) if turns > 0.0 else -math.inf
    # a crank that stalls cannot complete its turn: give up the extension after ten windows
    if x < q[Q_XEND] and elapsed < 10.0 * cp[AVERAGE]:
        return
    mean = (y[o + S_IP] - q[Q_IP0]) / elapsed
    k = int(q[Q_NEVAL])
    q[Q_LOG + 2 * k] = q[Q_SET]
    q[Q_LOG + 2 * k + 1] = mean
    q[Q_NEVAL] = k + 1
    # Brent minimizes: the search maximizes the objective
    brent_report(q[Q_BRENT : Q_BRENT + BRENT_STATE_SIZE], -mean)
    if brent_done(q[Q_BRENT : Q_BRENT + BRENT_STATE_SIZE]) or k + 1 >= int(cp[MAX_EVAL]):
        x_best, _ = brent_best(q[Q_BRENT : Q_BRENT + BRENT_STATE_SIZE])
        q[Q_SET] = x_best
        q[Q_PHASE] = DONE
    else:
        q[Q_SET] = brent_point(q[Q_BRENT : Q_BRENT + BRENT_STATE_SIZE])
        q[Q_PHASE] = SETTLING
    q[Q_T0] = t


@kernel
def smoothing_derivative_bounds(omega):
    """(max |d^2/dt^2|, max |d^3/dt^3|) of the response of ``omega^4/(s + omega)^4`` to a unit step, in closed
    form: zeta1/(J D) and zeta2/(J D) of eq. 17 for a set-point step of size D. With ``e = qd - qd_d`` (eq. 5),
    ``N_d = -J qd_d''`` (eq. 13 at e = edot = 0, eq. 14: the desired velocity's second derivative, i.e. the
    third derivative of q_d), so zeta1 bounds the second derivative of qd_d and zeta2 its third.

    The step response is ``1 - exp(-u) sum_{k<4} u^k/k!`` with ``u = omega t``, whose time derivative is
    ``omega g(u)``, ``g = u^3 e^-u / 6``; so d^2/dt^2 = omega^2 g'(u) and d^3/dt^3 = omega^3 g''(u), with
    ``g' = u^2 (3 - u) e^-u / 6`` and ``g'' = u (1 - u + u^2/6) e^-u``. |g'| is largest where g'' = 0, at
    ``u = 3 - sqrt 3`` (the other root, 3 + sqrt 3, gives 0.057): ``(2 sqrt 3 - 3) e^(sqrt 3 - 3) = 0.13060``.
    |g''| is largest where ``g''' = (1 - 3u + 3u^2/2 - u^3/6) e^-u`` vanishes, at the smallest root of
    ``u^3 - 9u^2 + 18u - 6``, ``u = 3 + 2 sqrt 3 cos(acos(1/sqrt 3)/3 + 2 pi/3) = 0.41577`` (the other roots
    give 0.097 and 0.015): 0.16818."""
    r3 = math.sqrt(3.0)
    m2 = (2.0 * r3 - 3.0) * math.exp(r3 - 3.0)
    u = 3.0 + 2.0 * r3 * math.cos(math.acos(1.0 / r3) / 3.0 + 2.0 * math.pi / 3.0)
    m3 = u * (1.0 - u + u * u / 6.0) * math.exp(-u)
    return omega**2 * m2, omega**3 * m3


# -- the engine's loops for this family (smartgym.engine.closed_loop): compiled with its kernels, cached --
@kernel
def rise_continuous(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The continuous closed loop of this family (:func:`~smartgym.engine.closed_loop.continuous_steps`)."""
    continuous_steps(rise_rhs, rise_update, k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)


@kernel
def rise_sampled(k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final):
    """The sampled-data loop of this family (:func:`~smartgym.engine.closed_loop.sampled_steps`)."""
    sampled_steps(rise_control, rise_update, no_applied, user_force, _plant_rhs,
                  k0, k1, t0, dt, nsub, y, rec, mp, up, cp, q, out, work, io, final)  # fmt: skip


@kernel
def rise_period(phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc):
    """One control period of this family on a measurement (:func:`~smartgym.engine.period.crank_period`), for
    :class:`smartgym.runtime.Runtime`: the same law and update as the sampled loop, named here so that it is
    cached."""
    return crank_period(
        rise_control, rise_update, no_applied, phase, t, dt, x, xd, f, fresh, y, mp, cp, q, out, work, io, acc
    )
