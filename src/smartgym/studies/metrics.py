"""One row per case: who, what, and how it went (issue 17 item 2).

The columns, every one a number, a boolean, a string or missing (None), never NaN:

- the case: ``case_id``, ``controller``, ``user``, ``replicate``, ``seed``, ``digest`` (the scenario's hash),
  ``status`` ("ok" or "failed"), ``reason`` (why it failed), ``attempts``, ``wall_s`` (its run's wall time);
- the user: ``p.<dotted key>``, the population's values;
- the league's metrics (:data:`LEAGUE`): the exercise of issue 10 (``work_kJ``, ``mean_power_W``,
  ``peak_power_W``, ``cadence_rpm``, ``time_in_zone_s``), the passivity margin (J: Part I eq. 7's
  ``min_t int_0^t F xd + c^2``, which depends on the energy the machine starts with, so the league ranks the share
  of passive runs instead) and whether the run was passive, the safety events, the time in training (as the
  controller's family reads its summary), the optimality gap against the user's V* (:func:`power_gap`), and the
  tracking errors of the summary (the crank's velocity error e1 against its reference, the elbow's position error);
- the controller's own figures: every finite scalar of its summary, ``s.<dotted path>``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

#: the league's metrics: (column, label, unit, better: "higher" or "lower")
LEAGUE = (
    ("mean_power_W", "mean power", "W", "higher"),
    ("power_gap", "power lost against the user's V*", "1", "lower"),
    ("work_kJ", "work", "kJ", "higher"),
    ("time_in_zone_s", "time within 5% of V*", "s", "higher"),
    ("time_in_training_s", "time in training", "s", "lower"),
    ("passive", "share of passive runs", "1", "higher"),
    ("safety_events", "safety events", "1", "lower"),
    ("s.tracking.e1_rms", "velocity tracking error, RMS (crank)", "rad/s", "lower"),
    ("s.tracking.position_error_deg.rms", "position tracking error, RMS (elbow)", "deg", "lower"),
)
#: league metrics that are a yes or no per case: their mean is a share, and they have no distribution to draw
SHARES = ("passive",)

#: how deep into a summary the controller's own figures are taken (deeper: arrays' worth of detail)
DEPTH = 4


def flatten(summary: Mapping, prefix: str = "s", depth: int = DEPTH) -> dict[str, Any]:
    """The summary's finite scalars (numbers, booleans) as ``s.<dotted path>`` columns; lists and strings left out
    (they are the figures' and the report's), NaN and infinities left out (a column holds no NaN)."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        name = f"{prefix}.{k}"
        if isinstance(v, bool):
            out[name] = v
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            if math.isfinite(float(v)):
                out[name] = float(v)
        elif isinstance(v, Mapping) and depth > 1:
            out |= flatten(v, name, depth - 1)
    return out


def power_gap(user, df) -> float | None:
    """``1 - P / P*``: the user's mean power over the run, ``P = mean(F xdot)``, against the mean over the run's
    samples of the user's best power at the angle they were at, ``P*(x) = F(x, V*(x)) V*(x)`` (V* the power's
    maximizer on the user's own surface, Li & Horowitz Part I eq. 6 for a Hill user; the numerical search
    otherwise, :func:`smartgym.families.self_optimizing.metrics.true_optimum`), on the user's current surface
    (:func:`current_scale`: a tired user is judged by the power they can still give). 0: the user gave their best
    power all along; None for a user without a force-velocity surface (a muscle, a recorded force)."""
    if not getattr(user, "is_hill", False) or "user_force" not in df:
        return None
    from smartgym.families.self_optimizing.metrics import true_optimum

    x, xd, f = (df[c].to_numpy(float) for c in ("x", "xdot", "user_force"))
    fresh = user.without_effort()
    from smartgym.users.hill.kernels import power_along_many

    # V* (a velocity field, packed: closed form or searched) and the force at it in one pass, one angle per sample
    x = np.ascontiguousarray(np.mod(x, 2.0 * math.pi))
    best = np.empty_like(x)
    power_along_many(fresh.pack(), true_optimum(user, 1.0).pack(), x, best)
    best *= current_scale(user, df)
    p_best = float(np.mean(best))
    if not (math.isfinite(p_best) and p_best > 0.0):
        return None
    gap = 1.0 - float(np.mean(f * xd)) / p_best
    return gap if math.isfinite(gap) else None


def current_scale(user, df) -> np.ndarray | float:
    """The user's current surface over the fresh one, at each sample: a fatiguing user's own scale (its M_A, the
    truth Part II judges by: :func:`smartgym.families.self_optimizing.metrics.truth_scale`), otherwise the effort's
    factor (a step, a decay, sets, a fluctuation: :func:`smartgym.users.effort.effort_factors`, whatever its kind),
    1 for no effort. V* does not move with it (Part I eq. 6 does not see a factor), the best power does."""
    from smartgym.families.self_optimizing.metrics import truth_scale

    scale = truth_scale(user, df)
    if scale is not None:
        return scale
    if getattr(user, "effort", None) is None:
        return 1.0
    from smartgym.users.effort import effort_factors

    t = np.ascontiguousarray(df["t"].to_numpy(float))
    factors = np.empty_like(t)
    effort_factors(np.asarray(user.effort_array(), float), t, factors)
    return factors


def case_row(case, result, user, wall_s: float, attempts: int) -> dict[str, Any]:
    """The row of a case that ran (``user``: its user model, for the optimality gap)."""
    from smartgym.families.registry import time_in_training

    s = result.summary
    ex = s.get("exercise") or {}
    passivity = s.get("passivity") or {}
    safety = s.get("safety") or {}
    events = [e for e in safety.get("events", []) if e.get("cause") not in ("reset", "start")]
    kind = result.scenario.data.get("controller", {}).get("kind")
    row = identity(case, "ok", None, attempts, wall_s) | {
        "work_kJ": ex.get("work_kJ"),
        "mean_power_W": ex.get("mean_power_W"),
        "peak_power_W": ex.get("peak_power_W"),
        "cadence_rpm": ex.get("cadence_rpm"),
        "time_in_zone_s": ex.get("time_in_zone_s"),
        "passive": passivity.get("passive"),
        "passivity_margin_J": passivity.get("margin"),
        "safety_events": len(events),
        "time_in_training_s": time_in_training(kind, s),
        "power_gap": power_gap(user, result.timeseries),
    }
    row |= flatten(s)
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def failed_row(case, reason: str, attempts: int, wall_s: float | None = None) -> dict[str, Any]:
    """The row of a case that did not run to its end (refused, diverged, raised, its worker died)."""
    return identity(case, "failed", " ".join(str(reason).splitlines())[:2000], attempts, wall_s)


def identity(case, status: str, reason: str | None, attempts: int, wall_s: float | None) -> dict[str, Any]:
    """The columns that say which case a row is and how its run went, and the user's values."""
    return {
        "case_id": case.id,
        "controller": case.controller.name,
        "user": case.user,
        "replicate": case.replicate,
        "seed": case.seed,
        "digest": case.digest if status == "ok" else _digest_or_none(case),
        "status": status,
        "reason": reason,
        "attempts": attempts,
        "wall_s": wall_s,
    } | {f"p.{k}": v for k, v in case.values}


def _digest_or_none(case) -> str | None:
    try:
        return case.digest
    except Exception:  # a refused scenario has no resolved TOML to hash
        return None
