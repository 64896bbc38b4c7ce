"""Independent peers of smartgym's Part I closed loop, for the benchmark and its agreement tests.

Every peer integrates the same ODE as the built-in scenario ``crank-part1`` (Li & Horowitz 1997, Part I:
plant eq. 1, dynamic damping controller eq. 35 with B from eq. 32), written here from the paper's
equations. Nothing is imported from smartgym: the peers share only the scenario's numbers.

- machine (eq. 1): ``M(x) xdd + C(x) xd^2 = F + T`` with ``M(x) = 0.5 + 0.08 cos x + 0.03 sin x`` and
  ``C = M'/2``;
- user (eq. 4): ``F = a(x) - b(x) xd``, ``a = 20 + 4 cos x + 2 sin x``, ``b = 4 + 0.5 cos x``;
- field (eq. 6, rho = 1): ``V_d = a / (2 b)``, time invariant;
- flywheel (eqs. 8, 14): ``M2 = 1``, ``V_d2 = sqrt((2 Ebar - M V_d^2) / M2)``, ``v2(0) = V_d2(x0)``;
- ``Ebar = 1.25 max_x 1/2 M V_d^2``, the maximum taken on the 1024-point grid ``linspace(0, 2 pi, 1024,
  endpoint=False)`` (the scenario's automatic choice, ``energy_margin = 0.25``; the grid is part of that
  rule: a finer maximum moves Ebar by ~1e-6 relative and the trajectories by more than the 1e-8 the
  tests ask of the fixed-step peers);
- ``gamma = 1``, ``x0 = 0``, ``xd0 = 1``; state ``(x, xd, v2)``; samples at 1 kHz.

Peers (each returns ``(t, x, xdot, v2)`` at the 1 kHz samples ``t_k = k / 1000``, ``k = 0 .. n``):

- :func:`plain_numpy_rk4`: a plain Python loop, classical RK4 at 1 ms, the right-hand side written with
  the 2x2 numpy matrices of eqs. 10-35 (:func:`paper_rhs`), as one would transcribe the paper.
- :func:`scipy_solve_ivp`: ``scipy.integrate.solve_ivp`` (RK45, ``max_step = 1e-3``, default tolerances,
  ``t_eval`` at 1 kHz) on :func:`paper_rhs`.
- :func:`python_control`: ``control.nlsys`` holding plant, user and controller as one autonomous system
  (no input: the user force is a function of the state inside the update function), simulated by
  ``control.input_output_response`` on the 1 kHz grid (its solve_ivp RK45 with ``max_step = 1e-3``).
- :func:`numba_limit`: the compiled limit: one hand-written numba RK4 loop of the scalar form of the
  same equations (derived here from eqs. 17-35), constants inlined, no dispatch, no recording beyond
  ``(x, xd, v2)``, IEEE arithmetic (no fastmath, as smartgym).
"""

from __future__ import annotations

import math

import numpy as np

# -- the scenario's numbers ------------------------------------------------------------------------
M0, M1C, M1S = 0.5, 0.08, 0.03  # M(x) = M0 + M1C cos x + M1S sin x, kg m^2
A0, A1C, A1S = 20.0, 4.0, 2.0  # a(x), N m
B0, B1C = 4.0, 0.5  # b(x), N m s/rad
RHO = 1.0
M2 = 1.0  # flywheel inertia, kg m^2
GAMMA = 1.0
ENERGY_MARGIN = 0.25
X0, XD0 = 0.0, 1.0
RATE = 1000.0  # Hz: the control rate, the RK4 step and the sampling of every peer
DT = 1.0 / RATE
DURATION = 150.0


def inertia(x):
    """M(x) and dM/dx."""
    return M0 + M1C * np.cos(x) + M1S * np.sin(x), -M1C * np.sin(x) + M1S * np.cos(x)


def desired_velocity(x):
    """V_d = rho/(rho+1) a/b (eq. 6) and dV_d/dx."""
    a = A0 + A1C * np.cos(x) + A1S * np.sin(x)
    da = -A1C * np.sin(x) + A1S * np.cos(x)
    b = B0 + B1C * np.cos(x)
    db = -B1C * np.sin(x)
    k = RHO / (RHO + 1.0)
    return k * a / b, k * (da * b - a * db) / (b * b)


def _energy():
    x = np.linspace(0.0, 2.0 * math.pi, 1024, endpoint=False)
    m, _ = inertia(x)
    v, _ = desired_velocity(x)
    return float((1.0 + ENERGY_MARGIN) * np.max(0.5 * m * v * v))


EBAR = _energy()  # J, eq. 13


def flywheel_v0(x0=X0):
    """v2(0) = V_d2(x0) (eq. 14)."""
    m, _ = inertia(x0)
    v, _ = desired_velocity(x0)
    return math.sqrt((2.0 * EBAR - m * v * v) / M2)


def initial_state():
    return np.array([X0, XD0, flywheel_v0()])


def sample_times(duration):
    n = int(round(duration * RATE))
    return np.arange(n + 1) * DT, n


# -- the paper's equations, as written (matrix form) --------------------------------------------------
def paper_rhs(t, y):
    """d(x, xd, v2)/dt of the closed loop eq. 33, transcribed with the 2x2 matrices of eqs. 10-35."""
    x, xd, v2 = y
    c, s = math.cos(x), math.sin(x)
    M = M0 + M1C * c + M1S * s
    dM = -M1C * s + M1S * c
    C = 0.5 * dM  # dM/dx = 2C (Sec. II-A)
    a = A0 + A1C * c + A1S * s
    da = -A1C * s + A1S * c
    b = B0 + B1C * c
    db = -B1C * s
    V = 0.5 * a / b  # eq. 6, rho = 1
    Vx = 0.5 * (da * b - a * db) / (b * b)
    Vt = 0.0
    V2 = math.sqrt((2.0 * EBAR - M * V * V) / M2)  # eq. 14
    V2x = -(dM * V * V + 2.0 * M * V * Vx) / (2.0 * M2 * V2)
    V2t = 0.0

    Ma = np.array([[M, 0.0], [0.0, M2]])  # eq. 10
    Ca = np.array([[C * xd, 0.0], [0.0, 0.0]])
    va = np.array([xd, v2])
    Va = np.array([V, V2])  # eq. 12
    pa = Ma @ va  # eq. 15
    Pa = Ma @ Va  # eq. 16
    Delta = np.array([M * Vx + C * V, M2 * V2x]) * xd  # eq. 17
    S = np.array([M * Vt, M2 * V2t])  # eq. 18
    w = Delta + S
    G = (np.outer(w, Pa) - np.outer(Pa, w)) / (2.0 * EBAR)  # eq. 20
    R = np.outer(Pa, pa) - np.outer(pa, Pa)  # eq. 21
    Fd = a - b * V  # F_d = F_h(x, V_d)
    B = Fd / (2.0 * EBAR) * np.array([[M * V, M2 * V2], [-M2 * V2, M2 * V]])  # eq. 32
    D = -G - GAMMA * R + B  # eq. 34
    Ta = -D @ va  # eq. 35: (T, M2 v2dot)
    F = a - b * xd  # the user, eq. 4
    Fa = np.array([F, 0.0])
    vadot = (Ta + Fa - Ca @ va) / np.array([M, M2])  # eq. 9 (M_a is diagonal)
    return np.array([xd, vadot[0], vadot[1]])


# -- (a) plain numpy RK4 --------------------------------------------------------------------------
def plain_numpy_rk4(duration=DURATION):
    t, n = sample_times(duration)
    h = DT
    y = initial_state()
    out = np.empty((n + 1, 3))
    out[0] = y
    for k in range(n):
        tk = t[k]
        k1 = paper_rhs(tk, y)
        k2 = paper_rhs(tk + 0.5 * h, y + 0.5 * h * k1)
        k3 = paper_rhs(tk + 0.5 * h, y + 0.5 * h * k2)
        k4 = paper_rhs(tk + h, y + h * k3)
        y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[k + 1] = y
    return t, out[:, 0], out[:, 1], out[:, 2]


# -- (b) scipy solve_ivp --------------------------------------------------------------------------
def scipy_solve_ivp(duration=DURATION):
    from scipy.integrate import solve_ivp

    t, _ = sample_times(duration)
    sol = solve_ivp(paper_rhs, (0.0, t[-1]), initial_state(), method="RK45", t_eval=t, max_step=DT)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return t, sol.y[0], sol.y[1], sol.y[2]


# -- (c) python-control ---------------------------------------------------------------------------
def python_control(duration=DURATION):
    import control

    t, _ = sample_times(duration)
    sys = control.nlsys(
        lambda t, x, u, params: paper_rhs(t, x),
        None,  # the output is the state
        inputs=0,
        states=["x", "xdot", "v2"],
        name="crank_part1_dynamic_damping",
    )
    resp = control.input_output_response(
        sys, t, initial_state=initial_state(), solve_ivp_method="RK45", solve_ivp_kwargs={"max_step": DT}
    )
    y = np.asarray(resp.states)
    return t, y[0], y[1], y[2]


# -- (d) the compiled limit -----------------------------------------------------------------------
_numba = None


def _compile_numba():
    """The hand-written compiled loop; built on first use so that importing this module needs no numba."""
    from numba import njit

    # Module constants are frozen into the machine code by numba: nothing is read at run time.
    ebar2 = 2.0 * EBAR
    inv2e = 1.0 / (2.0 * EBAR)

    @njit(cache=False, error_model="numpy")
    def rhs(x, xd, v2):
        c = math.cos(x)
        s = math.sin(x)
        M = 0.5 + 0.08 * c + 0.03 * s
        dM = -0.08 * s + 0.03 * c
        a = 20.0 + 4.0 * c + 2.0 * s
        da = -4.0 * s + 2.0 * c
        b = 4.0 + 0.5 * c
        db = -0.5 * s
        V = 0.5 * a / b
        Vx = 0.5 * (da * b - a * db) / (b * b)
        V2 = math.sqrt(ebar2 - M * V * V)  # M2 = 1
        V2x = -(dM * V * V + 2.0 * M * V * Vx) / (2.0 * V2)
        P1 = M * V
        w1 = (M * Vx + 0.5 * dM * V) * xd
        w2 = V2x * xd
        G12 = (w1 * V2 - P1 * w2) * inv2e
        R12 = P1 * v2 - M * xd * V2  # gamma = 1
        k = (a - b * V) * inv2e
        D12 = -G12 - R12 + k * V2
        torque = -(k * P1 * xd + D12 * v2)
        v2d = D12 * xd - k * V * v2
        xdd = (a - b * xd + torque - 0.5 * dM * xd * xd) / M
        return xd, xdd, v2d

    @njit(cache=False, error_model="numpy")
    def loop(n, h, x, xd, v2, X, XD, V2):
        X[0] = x
        XD[0] = xd
        V2[0] = v2
        for k in range(n):
            a1, b1, c1 = rhs(x, xd, v2)
            a2, b2, c2 = rhs(x + 0.5 * h * a1, xd + 0.5 * h * b1, v2 + 0.5 * h * c1)
            a3, b3, c3 = rhs(x + 0.5 * h * a2, xd + 0.5 * h * b2, v2 + 0.5 * h * c2)
            a4, b4, c4 = rhs(x + h * a3, xd + h * b3, v2 + h * c3)
            x += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            xd += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            v2 += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
            X[k + 1] = x
            XD[k + 1] = xd
            V2[k + 1] = v2

    return loop, rhs


def _numba_kernels():
    global _numba
    if _numba is None:
        _numba = _compile_numba()
    return _numba


def numba_limit_rhs(x, xd, v2):
    """The compiled limit's right-hand side (for the tests): d(x, xd, v2)/dt."""
    return np.array(_numba_kernels()[1](x, xd, v2))


def numba_limit(duration=DURATION):
    loop = _numba_kernels()[0]
    t, n = sample_times(duration)
    x = np.empty(n + 1)
    xd = np.empty(n + 1)
    v2 = np.empty(n + 1)
    y0 = initial_state()
    loop(n, DT, y0[0], y0[1], y0[2], x, xd, v2)
    return t, x, xd, v2


PEERS = {
    "plain_numpy_rk4": plain_numpy_rk4,
    "scipy_solve_ivp": scipy_solve_ivp,
    "python_control": python_control,
    "numba_limit": numba_limit,
}
