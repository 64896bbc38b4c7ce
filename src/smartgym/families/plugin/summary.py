"""The summary of a plug-in's run: what every run reports (passivity, Part I eq. 7; the ledger), the plug-in and
its parameters, and the tracking of its desired velocity when it records ``e1``."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from smartgym.results import summary as S


def summarize(scenario, plan, df: pd.DataFrame, trajectory) -> dict:
    """summary.json of a plug-in's run."""
    c = plan.loop.controller
    t = df["t"].to_numpy()
    col = {k: df[k].to_numpy() for k in ("supplied_energy", "stored_energy", "dissipated_energy", "motor_work")}
    out = S.header(scenario, plan) | {
        "plugin": {"name": c.name, "params": c.params, "doc": " ".join(str(c.plugin_class.doc).split())},
        "passivity": S.passivity(t, col["supplied_energy"], col["stored_energy"]),
        "ledger": S.ledger(col["supplied_energy"], col["stored_energy"], col["dissipated_energy"], col["motor_work"]),
    }
    if "e1" in df.columns:
        out["tracking"] = S.tracking(t, df["e1"].to_numpy())
    limit = plan.loop.machine.torque_limit
    if math.isfinite(limit):
        out["saturated_samples"] = int(np.sum(np.abs(df["motor_torque"].to_numpy()) >= limit * (1 - 1e-12)))
    out["headline"] = [
        {"label": "plug-in", "value": c.name, "unit": ""},
        {"label": "passivity margin (Part I eq. 7)", "value": f"{out['passivity']['margin']:.4g}", "unit": "J"},
    ]
    out["figures"] = ["velocity_field", "torques", "energy_ledger"] + (["tracking_error"] if "e1" in df else [])
    return out
