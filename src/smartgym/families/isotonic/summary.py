"""The summary of an isotonic run: passivity (Part I eq. 7) and the ledger, the load, and the speed the user
settled at against it."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from smartgym.results import summary as S


def summarize(scenario, plan, df: pd.DataFrame, trajectory) -> dict:
    """summary.json: the header, passivity, the ledger, the design and the final window's speed."""
    c = plan.loop.controller
    t = df["t"].to_numpy()
    col = {k: df[k].to_numpy() for k in ("supplied_energy", "stored_energy", "dissipated_energy", "motor_work")}
    out = S.header(scenario, plan) | {
        "passivity": S.passivity(t, col["supplied_energy"], col["stored_energy"]),
        "ledger": S.ledger(col["supplied_energy"], col["stored_energy"], col["dissipated_energy"], col["motor_work"]),
    }
    limit = plan.loop.machine.torque_limit
    if math.isfinite(limit):
        out["saturated_samples"] = int(np.sum(np.abs(df["motor_torque"].to_numpy()) >= limit * (1 - 1e-12)))
    out["design"] = {"torque": c.torque, "v_eps": c.v_eps}
    n = len(df)
    tail = slice(n - max(1, int(S.FINAL_FRACTION * n)), n)
    v = df["xdot"].to_numpy()[tail]
    out["isotonic"] = {
        "velocity_final_mean": float(np.mean(v)),
        "velocity_final_std": float(np.std(v)),
        "mean_power_final": float(np.mean(-df["motor_torque"].to_numpy()[tail] * v)),
    }
    out["headline"] = [
        {"label": "resisting torque", "value": f"{c.torque:.4g}", "unit": "N m"},
        {"label": "speed, final mean", "value": f"{out['isotonic']['velocity_final_mean']:.4g}", "unit": "rad/s"},
        {
            "label": "power against the load, final mean",
            "value": f"{out['isotonic']['mean_power_final']:.4g}",
            "unit": "W",
        },  # fmt: skip
    ]
    out["figures"] = ["velocity_field", "torques", "energy_ledger"]
    return out
