"""The numbers a run is judged by: passivity margin, energy ledger, tracking, the theorems' rates.

Each is computed from the recorded trajectory only, so the same code judges a simulated run and, later,
a log from a real machine.
"""

from __future__ import annotations

import math

import numpy as np

#: samples in the final window used for steady-state statistics (fraction of the run)
FINAL_FRACTION = 0.2
#: below this, error_norm is integration round-off and carries no information about a decay rate
ERROR_FLOOR = 1e-9


def passivity(t, supplied, stored) -> dict:
    """Part I eq. 7: ``int_0^t F xd >= -c^2`` with ``c^2`` the stored energy at t = 0.

    The margin ``min_t supplied(t) + stored(0)`` is >= 0 exactly when the run was passive."""
    c2 = float(stored[0])
    i = int(np.argmin(supplied))
    margin = float(supplied[i]) + c2
    return {
        "margin": margin,
        "min_supplied_energy": float(supplied[i]),
        "time_of_min": float(t[i]),
        "initial_stored_energy": c2,
        "passive": bool(margin >= -1e-9 * max(1.0, c2, float(np.max(np.abs(supplied))))),
    }


def ledger(supplied, stored, dissipated, motor_work) -> dict:
    """Energy balance ``stored(t) - stored(0) = supplied(t) - dissipated(t)`` of a passive controller;
    the residual is integration error in continuous mode and sampling's doing in sampled mode."""
    residual = stored - stored[0] - supplied + dissipated
    return {
        "supplied": float(supplied[-1]),
        "stored_initial": float(stored[0]),
        "stored_final": float(stored[-1]),
        "dissipated": float(dissipated[-1]),
        "motor_work": float(motor_work[-1]),
        "residual_max": float(np.max(np.abs(residual))),
        "residual_final": float(residual[-1]),
    }


def tracking(t, e1) -> dict:
    """RMS of e1 = xdot - V_d over the run and over its final window, and its largest value there."""
    tail = t >= t[0] + (1.0 - FINAL_FRACTION) * (t[-1] - t[0])
    return {
        "e1_rms": float(np.sqrt(np.mean(e1**2))),
        "e1_rms_final": float(np.sqrt(np.mean(e1[tail] ** 2))),
        "e1_max_abs_final": float(np.max(np.abs(e1[tail]))),
        "final_window_s": float(t[-1] - t[tail][0]),
    }


def decay(t, error_norm, zeta) -> dict:
    """Theorem 2.3: ``||e(t)||_Ma <= ||e(0)||_Ma exp(-zeta t / 2)``. Measured: the average rate from 0 to
    the time the error reaches ``ERROR_FLOOR`` (or the end), and the worst ratio to the bound."""
    e0 = float(error_norm[0])
    out = {"zeta": zeta, "bound_rate": 0.5 * zeta, "error_initial": e0, "error_final": float(error_norm[-1])}
    if not e0 > ERROR_FLOOR:
        out.update(measured_rate=math.nan, bound_holds=True, worst_ratio_to_bound=0.0)
        return out
    above = np.nonzero(error_norm < ERROR_FLOOR)[0]
    k = int(above[0]) if len(above) else len(t) - 1
    k = max(k, 1)
    out["measured_rate"] = float(-math.log(max(error_norm[k], 1e-300) / e0) / (t[k] - t[0]))
    live = error_norm > ERROR_FLOOR
    bound = e0 * np.exp(-0.5 * zeta * (t[live] - t[0]))
    with np.errstate(divide="ignore", over="ignore"):  # a bound below 1e-308 (long runs) is violated: ratio inf
        ratio = error_norm[live] / bound
    out["worst_ratio_to_bound"] = float(ratio.max()) if ratio.size else 0.0
    out["bound_holds"] = bool(out["worst_ratio_to_bound"] <= 1.0 + 1e-6)
    return out


# -- what every family's summary starts from -----------------------------------------------------------
def header(scenario, plan) -> dict:
    """What every summary starts with: which scenario, controller and time settings."""
    return {
        "name": scenario.name,
        "controller": plan.loop.controller.kind,
        "mode": plan.mode,
        "duration": plan.duration,
        "control_rate": plan.control_rate,
    }


def sensors(plan) -> dict:
    """The rig's sensors the run measured with ([sensors], docs/virtual-humans.md), as the engine applied them: the
    encoder's step (2 pi / counts, rad; 0: exact), the load cell's noise and bias, and the delay in whole control
    periods (the given delay rounded, as the engine does)."""
    from smartgym.engine.safety import encoder_step

    s = plan.sensors
    periods = int(round(float(s.get("delay", 0.0)) / (1.0 / plan.control_rate)))  # as the engine rounds it
    return {
        "encoder_counts": s.get("encoder_counts"),
        "encoder_step_rad": encoder_step(s),
        "force_noise_Nm": plan.torque_noise,
        "force_bias_Nm": float(s.get("force_bias", 0.0)),
        "delay_periods": periods,
        "delay_s": periods / plan.control_rate,
    }


def common(scenario, plan, df) -> dict:
    """What every run reports: passivity (Part I eq. 7), the energy ledger, and the tracking error of a controller
    that records one (``e1``: an isotonic load imposes no velocity, a plug-in may track none)."""
    t = df["t"].to_numpy()
    col = {k: df[k].to_numpy() for k in ("supplied_energy", "stored_energy", "dissipated_energy", "motor_work")}
    out = header(scenario, plan) | {
        "passivity": passivity(t, col["supplied_energy"], col["stored_energy"]),
        "ledger": ledger(col["supplied_energy"], col["stored_energy"], col["dissipated_energy"], col["motor_work"]),
    }
    if "e1" in df.columns:
        out["tracking"] = tracking(t, df["e1"].to_numpy())
    if plan.sensors:
        out["sensors"] = sensors(plan)
    limit = plan.loop.machine.torque_limit
    if math.isfinite(limit):
        out["saturated_samples"] = int(np.sum(np.abs(df["motor_torque"].to_numpy()) >= limit * (1 - 1e-12)))
    return out
