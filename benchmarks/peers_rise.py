"""Independent implementations of the RISE closed loop of the built-in ``kapadia-sec6``, for bench_rise.py.

Written from Kapadia, Tatlicioglu & Dawson's equations, sharing nothing with smartgym but the scenario's
numbers: ``J qdd = tau + u`` (eq. 1), ``tau = b exp(-a qd)`` (eq. 23), ``u = T - tau`` (eq. 8), T of eq. 18
(``T = (ks + 1)(e0 - e - int e) - beta int sgn e``), and the set-point through four first-order lags of rate
omega. The set-point schedule s(t) is an input: the peers replay the one smartgym's search chose (the search
runs once per experiment, 35 s; its cost is nothing next to the 1 kHz loop), so that every peer integrates
the same trajectory and can be compared with smartgym sample by sample.

State ``(q, qd, int e, int sgn e, f1, f2, f3, f4)``; RK4 at 1 ms, one sample per step, the set-point held
over each step (it changes only at samples, as in smartgym's per-period update).
"""

from __future__ import annotations

import math

import numpy as np

J, A, B = 1.0, 0.1, 16.0
KS, BETA = 5.0, 2.0
OMEGA = 1.0 / 2.5
DT = 1e-3
DURATION = 400.0


def rhs(y, s):
    """d/dt of the state for the held set-point s."""
    q, qd, ie, isg, f1, f2, f3, f4 = y
    e = qd - f4
    tau = B * math.exp(-A * qd)
    T = (KS + 1.0) * (0.0 - e - ie) - BETA * isg
    u = T - tau
    sg = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
    return np.array(
        [qd, (tau + u) / J, e, sg, OMEGA * (s - f1), OMEGA * (f1 - f2), OMEGA * (f2 - f3), OMEGA * (f3 - f4)]
    )


def plain_numpy_rk4(setpoints: np.ndarray, n: int) -> np.ndarray:
    """xdot at samples 0..n, RK4 with numpy arrays as one would transcribe the equations."""
    y = np.zeros(8)
    out = np.empty(n + 1)
    out[0] = y[1]
    for k in range(n):
        s = setpoints[k]
        k1 = rhs(y, s)
        k2 = rhs(y + 0.5 * DT * k1, s)
        k3 = rhs(y + 0.5 * DT * k2, s)
        k4 = rhs(y + DT * k3, s)
        y = y + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[k + 1] = y[1]
    return out


def scipy_solve_ivp(setpoints: np.ndarray, n: int) -> np.ndarray:
    """scipy's RK45 with max_step 1 ms, the set-point held piecewise between samples (one call per sample
    interval where it changes: here, integrated in segments of constant set-point)."""
    from scipy.integrate import solve_ivp

    y = np.zeros(8)
    out = np.empty(n + 1)
    out[0] = 0.0
    change = np.flatnonzero(np.diff(setpoints[:n]) != 0.0) + 1
    edges = np.concatenate([[0], change, [n]])
    for k0, k1 in zip(edges[:-1], edges[1:], strict=True):
        s = setpoints[k0]
        t_eval = np.arange(k0, k1 + 1) * DT
        sol = solve_ivp(lambda t, yy, s=s: rhs(yy, s), (t_eval[0], t_eval[-1]), y, t_eval=t_eval, max_step=DT)
        out[k0 + 1 : k1 + 1] = sol.y[1, 1:]
        y = sol.y[:, -1]
    return out


_numba = None


def numba_limit(setpoints: np.ndarray, n: int) -> np.ndarray:
    """The same loop, scalar, constants frozen, compiled by numba: the compiled limit."""
    global _numba
    if _numba is None:
        from numba import njit

        @njit(cache=False, error_model="numpy")
        def f(qd, ie, isg, f1, f2, f3, f4, s):
            e = qd - f4
            tau = B * math.exp(-A * qd)
            T = (KS + 1.0) * (0.0 - e - ie) - BETA * isg
            sg = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
            return (tau + T - tau) / J, e, sg, OMEGA * (s - f1), OMEGA * (f1 - f2), OMEGA * (f2 - f3), OMEGA * (f3 - f4)

        @njit(cache=False, error_model="numpy")
        def loop(setpoints, n, out):
            qd = ie = isg = f1 = f2 = f3 = f4 = 0.0
            h = DT
            out[0] = qd
            for k in range(n):
                s = setpoints[k]
                a1 = f(qd, ie, isg, f1, f2, f3, f4, s)
                a2 = f(qd + 0.5 * h * a1[0], ie + 0.5 * h * a1[1], isg + 0.5 * h * a1[2], f1 + 0.5 * h * a1[3],
                       f2 + 0.5 * h * a1[4], f3 + 0.5 * h * a1[5], f4 + 0.5 * h * a1[6], s)  # fmt: skip
                a3 = f(qd + 0.5 * h * a2[0], ie + 0.5 * h * a2[1], isg + 0.5 * h * a2[2], f1 + 0.5 * h * a2[3],
                       f2 + 0.5 * h * a2[4], f3 + 0.5 * h * a2[5], f4 + 0.5 * h * a2[6], s)  # fmt: skip
                a4 = f(qd + h * a3[0], ie + h * a3[1], isg + h * a3[2], f1 + h * a3[3], f2 + h * a3[4],
                       f3 + h * a3[5], f4 + h * a3[6], s)  # fmt: skip
                qd += h / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
                ie += h / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
                isg += h / 6.0 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
                f1 += h / 6.0 * (a1[3] + 2.0 * a2[3] + 2.0 * a3[3] + a4[3])
                f2 += h / 6.0 * (a1[4] + 2.0 * a2[4] + 2.0 * a3[4] + a4[4])
                f3 += h / 6.0 * (a1[5] + 2.0 * a2[5] + 2.0 * a3[5] + a4[5])
                f4 += h / 6.0 * (a1[6] + 2.0 * a2[6] + 2.0 * a3[6] + a4[6])
                out[k + 1] = qd

        _numba = loop
    out = np.empty(n + 1)
    _numba(setpoints, n, out)
    return out


PEERS = {"plain_numpy_rk4": plain_numpy_rk4, "scipy_solve_ivp": scipy_solve_ivp, "numba_limit": numba_limit}
