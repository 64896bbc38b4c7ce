"""``simulate(scenario) -> Result``: the one entry point from a scenario to a saved-able run."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd

from smartgym.build import Plan, build
from smartgym.engine import run
from smartgym.results import Result, decimation, exercise
from smartgym.scenarios import Scenario, load_scenario

GRID = 256


def run_plan(plan: Plan, progress: Callable[[float], None] | None = None):
    """The engine's run of a built plan (:func:`smartgym.build.build`), every setting from the plan: the
    :class:`~smartgym.engine.simulator.Trajectory`, without the summary. A controller design that runs its own
    loop (a Python plug-in, :mod:`smartgym.families.plugin.python_loop`) has a ``run(plan, progress)`` returning the
    same Trajectory; the engine runs every other."""
    own = getattr(plan.loop.controller, "run", None)
    if own is not None:
        return own(plan, progress)
    return run(
        plan.loop,
        plan.duration,
        mode=plan.mode,
        control_rate=plan.control_rate,
        substeps=plan.substeps,
        x0=plan.x0,
        xdot0=plan.xdot0,
        progress=progress,
        torque_noise=plan.torque_noise,
        seed=plan.seed,
        record_every=plan.record_every,
        safety=plan.safety,
        faults=list(plan.faults),
        sensors=plan.sensors,
    )


def simulate(
    scenario: Scenario | str, progress: Callable[[float], None] | None = None, *, plan: Plan | None = None
) -> Result:
    """Run a scenario (a :class:`Scenario` or the path of a TOML file) and summarize it. ``plan``: the scenario's
    plan built already (:func:`smartgym.build.build`), for a caller that also reads it (a study's row: its user);
    a plan runs once."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if plan is None:
        plan = build(scenario)
    # before the run: its record is taken at the output rate, which output.record_rate must divide
    decimation.check_record_rate(scenario.data.get("output") or {}, _record_rate(plan))
    traj = run_plan(plan, progress)
    df = pd.DataFrame(traj.data, columns=list(traj.columns), copy=False)
    summary = plan.family.load("summarize")(scenario, plan, df, traj)
    summary["exercise"] = exercise.of_run(scenario, plan, df)
    user_summary = getattr(plan.loop.user, "record_summary", None)  # a user with a state reports it (its columns)
    if user_summary is not None:
        summary["user_model"] = user_summary(df)  # not "user": that is the profile's id
    if plan.safety is not None or plan.faults:
        from smartgym.results import summary_safety

        summary["safety"] = summary_safety.safety(plan, df, traj.io)
        stops = [e for e in summary["safety"]["events"] if e["cause"] not in ("reset", "start")]
        for key in ("theorem1", "theorem2"):
            if stops and isinstance(summary.get(key), dict) and "measured_rate" in summary[key]:
                summary[key]["note"] = (
                    f"the supervisor stopped the controller at t = {stops[0]['time']:g} s ({stops[0]['cause']}): "
                    "the theorem covers no run with a stop"
                )
    if df["tank_energy"].isna().all():
        # no passivity layer: its level is no number, and a column of NaN is no result (the engine's record keeps
        # the slot, NaN, so that every loop writes the same row)
        df = df.drop(columns="tank_energy")
    from smartgym.engine.closed_loop import N_PLANT

    kept, summary["record"] = decimation.record_rows(scenario, df, _record_rate(plan), plan.faults, summary)
    return Result(scenario, df, summary, fields(plan), final_state=np.array(traj.final_state[N_PLANT:]), kept=kept)


def _record_rate(plan: Plan) -> float:
    """The rate (Hz) a simulation records at: one row every ``record_every`` control periods."""
    return plan.control_rate / plan.record_every


def fields(plan: Plan) -> dict[str, np.ndarray]:
    """Static curves for the figures: V_d, the user's true V* and Hill surface (when it has one: ``is_hill``, the
    :class:`~smartgym.users.User` protocol's flag)."""
    x = np.linspace(0.0, 2 * math.pi, GRID, endpoint=False)
    field = getattr(plan.loop.controller, "field", None)  # Part II has no fixed field
    out = {"x_grid": x} | ({"v_desired": field(x)} if field is not None else {})
    user = plan.loop.user
    if getattr(user, "is_hill", False):
        truth = user.without_effort()
        v_star = plan.objective.optimal_field(truth)(x)
        out["v_star"] = v_star
        hx = np.linspace(0.0, 2 * math.pi, 96)
        hv = np.linspace(0.0, 2.0 * float(np.max(v_star)), 80)
        X, V = np.meshgrid(hx, hv)
        out |= {"hill_x": hx, "hill_v": hv, "hill_F": truth.hill(X, V)}
    return out
