"""The summary of a Part I run (Li & Horowitz Part I): passivity (eq. 7), the ledger, the design, and the theorem
the run shows: Theorem 1 (PVFC) or Theorem 2 (dynamic damping's decay rate)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from smartgym.results import summary as S


def summarize(scenario, plan, df: pd.DataFrame, trajectory) -> dict:
    """The summary.json of a Part I run: passivity, ledger, tracking, design, and the theorem it shows."""
    c = plan.loop.controller
    t = df["t"].to_numpy()
    out = S.common(scenario, plan, df)
    out["design"] = {
        "flywheel_inertia": c.flywheel_inertia,
        "Ebar": c.energy,
        "gamma": c.gamma,
        "v_desired_min": c.assumption1.v_min,
        "v_desired_max": c.assumption1.v_max,
        "P_min": c.assumption1.p_min,
    }
    if c.kind == "dynamic_damping":
        out["theorem2"] = {"P_min": c.assumption1.p_min, "Ebar": c.energy} | S.decay(
            t, df["error_norm"].to_numpy(), c.zeta
        )
    else:
        out["theorem1"] = theorem1(df, c)
    return out


def theorem1(df: pd.DataFrame, c) -> dict:
    """Part I Theorem 1: with F = 0, kappa_a is conserved and v_a -> beta V_a, beta = sqrt(kappa_a/Ebar)."""
    kappa = df["stored_energy"].to_numpy()
    beta = math.sqrt(kappa[0] / c.energy)
    e1 = df["xdot"].to_numpy() - beta * df["v_desired"].to_numpy()
    e2 = df["flywheel_velocity"].to_numpy() - beta * df["flywheel_v_desired"].to_numpy()
    e_beta = np.hypot(e1, e2)
    # in Python floats: relative to an initial energy of a few 1e-310 J (a start from rest but for a subnormal
    # speed) the drift overflows to inf, which numpy's scalars would warn about
    drift, k0 = float(np.max(np.abs(kappa - kappa[0]))), float(kappa[0])
    return {
        "beta": beta,
        "energy_drift_relative": drift / k0 if k0 > 0 else 0.0,
        "e_beta_initial": float(e_beta[0]),
        "e_beta_final": float(e_beta[-1]),
    }
