"""The figures of a RISE + extremum-search run: Kapadia, Tatlicioglu & Dawson's Figs. 1-5 and the search.

Importing this module registers them with :func:`smartgym.results.figures.figure`. Each returns None when
its columns are absent, so they are drawn only for the runs that have them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from smartgym.results.figures import _col, _envelope, _new_figure, _section, figure

if TYPE_CHECKING:
    from smartgym.results.result import Result


def _time_plot(result: Result, column: str, ylabel: str, label: str) -> tuple[Figure, object] | None:
    """A RISE run's ``column`` against time, or None for another controller's run or without the data."""
    t, y = _col(result, "t"), _col(result, column)
    if not _is_rise(result) or t is None or y is None or len(t) == 0:
        return None
    fig, ax = _new_figure()
    ax.plot(*_envelope(t, y), color="k", lw=1.1, ls="-", label=label)
    ax.set_xlabel(r"time $t$ (s)")
    ax.set_ylabel(ylabel)
    ax.set_xlim(t[0], t[-1])
    return fig, ax


def _is_rise(result: Result) -> bool:
    return _col(result, "auxiliary_input") is not None


@figure(
    "rise_user_torque",
    caption="""The user's torque τ(t) (Kapadia, Tatlicioglu & Dawson, Fig. 1). It is measured, not modelled:
    the controller cancels it (u = T − τ, eq. 8). Theorem 2's passivity argument assumes 0 ≤ τ ≤ τ_max
    (eq. 2): a negative τ, a user who brakes, is outside what it covers.""",
)
def rise_user_torque(result: Result) -> Figure | None:
    """Fig. 1: the measured user torque against time."""
    out = _time_plot(result, "user_force", r"user torque $\tau$ (N m)", r"$\tau(t)$")
    if out is None:
        return None
    fig, ax = out
    ax.axhline(0.0, color="0.55", lw=0.8, ls=":")
    ax.legend(loc="best")
    return fig


@figure(
    "rise_desired_velocity",
    caption="""The desired velocity q̇_d(t) (Fig. 2) and the set-points the online search holds (dashed steps):
    each set-point is one experiment (settle, then average the measured objective τ q̇^ρ); q̇_d is the
    set-point through four first-order lags, so that it and its first three derivatives stay bounded
    (the assumption under eq. 5). The dotted line is the true optimum of the simulated user when known
    (ρ/a for τ = b exp(−a q̇), eq. 25).""",
)
def rise_desired_velocity(result: Result) -> Figure | None:
    """Fig. 2: the desired velocity and the search's set-points against time."""
    out = _time_plot(result, "v_desired", r"velocity (rad/s)", r"$\dot q_d(t)$")
    if out is None:
        return None
    fig, ax = out
    t, s = _col(result, "t"), _col(result, "setpoint")
    ax.plot(*_envelope(t, s), color="0.45", lw=1.0, ls="--", label="set-point held by the search")
    best = _section(result, "extremum").get("optimum_true")
    if best is not None:
        ax.axhline(float(best), color="0.3", lw=1.0, ls=":", label=f"true optimum {float(best):.4g} rad/s")
    ax.legend(loc="lower right")
    return fig


@figure(
    "rise_velocity_error",
    caption="""The velocity tracking error e = q̇ − q̇_d (Fig. 3, eq. 5), linear above and |e| on a log scale
    below. Theorem 1: e → 0 when β₁ > ζ₁ + ζ₂ (eq. 21; the summary's theorem1 gives the bounds for this
    run's set-point filter). Each new set-point excites a transient that the RISE term drives back.""",
)
def rise_velocity_error(result: Result) -> Figure | None:
    """Fig. 3: the velocity error, linear and on a log scale."""
    if not _is_rise(result):
        return None
    t, e = _col(result, "t"), _col(result, "e1")
    if t is None or e is None:
        return None
    fig = Figure(layout="constrained", figsize=(6.4, 4.8))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(*_envelope(t, e), color="k", lw=1.0, ls="-", label=r"$e(t)$")
    ax1.set_ylabel(r"$e$ (rad/s)")
    ax1.legend(loc="best")
    ax2.semilogy(*_envelope(t, np.maximum(np.abs(e), 1e-12)), color="k", lw=0.9, ls="-", label=r"$|e(t)|$")
    ax2.set_ylabel(r"$|e|$ (rad/s)")
    ax2.set_xlabel(r"time $t$ (s)")
    ax2.set_xlim(t[0], t[-1])
    ax2.legend(loc="best")
    return fig


@figure(
    "rise_control_input",
    caption="""The motor's control input u(t) = T − τ (Fig. 4, eq. 8) and the auxiliary input T of eq. 18
    (dashed), which is what accelerates the machine (J q̈ = T, eq. 9).""",
)
def rise_control_input(result: Result) -> Figure | None:
    """Fig. 4: the control input u and the auxiliary input T."""
    out = _time_plot(result, "motor_torque", r"torque (N m)", r"$u(t)$")
    if out is None:
        return None
    fig, ax = out
    t, aux = _col(result, "t"), _col(result, "auxiliary_input")
    ax.plot(*_envelope(t, aux), color="0.45", lw=1.0, ls="--", label=r"$T(t)$, eq. 18")
    ax.legend(loc="best")
    return fig


@figure(
    "rise_user_velocity",
    caption="""The user's (and the machine's) velocity q̇(t) (Fig. 5).""",
)
def rise_user_velocity(result: Result) -> Figure | None:
    """Fig. 5: the velocity against time."""
    out = _time_plot(result, "xdot", r"velocity $\dot q$ (rad/s)", r"$\dot q(t)$")
    if out is None:
        return None
    fig, ax = out
    ax.legend(loc="best")
    return fig


@figure(
    "extremum_search",
    caption="""The online search (Sec. V): each experiment's set-point against the average objective τ q̇^ρ
    measured there (numbered in the order Brent's method asked for them), with the simulated user's true
    curve, mean over the angle of F_h(x, v) v^ρ, when the user is a Hill user. The search converges to the
    maximum: golden-section steps first, then parabolic interpolation near the top.""",
)
def extremum_search(result: Result) -> Figure | None:
    """The search's experiments on the objective curve."""
    ex = _section(result, "extremum")
    evals = ex.get("evaluations") or []
    if not evals:
        return None
    s = np.array([e["setpoint"] for e in evals])
    p = np.array([e["average_objective"] for e in evals])
    fig, ax = _new_figure()
    fields = result.fields or {}
    hv, hf = fields.get("hill_v"), fields.get("hill_F")
    rho = float(_section(result, "design").get("rho", 1.0))
    lo, hi = ex.get("bracket", [float(s.min()), float(s.max())])
    if hf is not None:
        v = np.linspace(lo, min(hi, float(np.max(hv))), 400)  # the fields' grid covers up to 2 V*
        mean_f = np.interp(v, np.asarray(hv), np.asarray(hf).mean(axis=1))
        ax.plot(v, mean_f * v**rho, color="0.55", lw=1.4, ls="-", label="true objective (simulated user)")
    ax.plot(s, p, "o", color="k", mfc="white", ms=5, ls="none", label="experiments")
    for i, (si, pi) in enumerate(zip(s, p, strict=True)):
        ax.annotate(str(i + 1), (si, pi), textcoords="offset points", xytext=(3, 4), fontsize=7)
    final = ex.get("final_setpoint")
    if final is not None:
        ax.axvline(float(final), color="k", lw=1.0, ls="--", label=f"final set-point {float(final):.4g} rad/s")
    ax.set_xlabel("set-point (rad/s)")
    ax.set_ylabel(r"average objective $\tau \dot q^\rho$ (W for $\rho$ = 1)")
    ax.legend(loc="lower center")
    return fig
