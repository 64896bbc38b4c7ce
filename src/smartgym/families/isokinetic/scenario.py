"""The isokinetic family in a scenario: the set speed is [reference] kind = "constant" (value V_c), the loop's
gains and resisting limit are [controller]'s; the step must resolve the loop's rate."""

from __future__ import annotations

import math

from smartgym.scenarios import Scenario, ScenarioError
from smartgym.scenarios.schema import OPTIONAL, POSITIVE, Field, Kind

SCHEMA = {
    "isokinetic": Kind(
        "Isokinetic (constant velocity) exercise as dynamometers run it in concentric mode: a PI velocity loop "
        "that only resists, T = -min(max(K_p e + K_i int e, 0), T_max) while xd > 0 (e = xd - V_c), free below "
        "V_c; passive by construction (T xd <= 0). The set speed V_c is reference.value (kind = 'constant').",
        (
            Field("kp", POSITIVE, "N m s/rad", "Proportional gain K_p of the velocity loop.", 20.0),
            Field("ki", POSITIVE, "N m/rad", "Integral gain K_i of the velocity loop.", 100.0),
            Field(
                "torque_max",
                POSITIVE,
                "N m",
                "T_max: the most torque the loop resists with (absent: no limit of its own; the actuator's "
                "machine.torque_limit still applies).",
                OPTIONAL,
            ),
        ),
    ),
}


def build(scenario: Scenario, parts):
    """The design from [controller] and the set speed of [reference] (kind = 'constant')."""
    from smartgym.families.isokinetic.design import IsokineticController

    c = scenario.data["controller"]
    from smartgym.references.registry import SET_POINT, build_reference

    velocity = build_reference(scenario.data["reference"], SET_POINT)
    if not velocity > 0.0:
        raise ScenarioError("reference.value", f"must be > 0 (the set speed V_c, rad/s), got {velocity:g}")
    return IsokineticController(velocity, float(c["kp"]), float(c["ki"]), float(c.get("torque_max", math.inf)))


def assumptions(scenario: Scenario, parts, controller) -> tuple:
    """The velocity loop's fastest rate, about ``K_p / M_min`` (the proportional action on the least inertia),
    must be resolved by the step as every rate of the plant is (:data:`smartgym.build.MAX_RATE_STEP`)."""
    from smartgym.build import MAX_RATE_STEP, AssumptionCheck, _least_inertia

    sim = scenario.data["simulation"]
    rate, substeps = float(sim["control_rate"]), int(sim["substeps"])
    step = 1.0 / (rate * (substeps if sim["mode"] == "continuous" else 1))
    fastest = controller.kp / _least_inertia(parts.machine)
    if fastest * step > MAX_RATE_STEP:
        key, fix = (
            ("simulation.substeps", f"use substeps >= {math.ceil(fastest * step * substeps / MAX_RATE_STEP)}")
            if sim["mode"] == "continuous"
            else ("controller.kp", f"give kp <= {MAX_RATE_STEP / step * _least_inertia(parts.machine):.4g}")
        )
        raise ScenarioError(
            key,
            f"the velocity loop's rate K_p/M_min = {fastest:.4g} 1/s is too fast for a step of {step:.3g} s "
            f"(rate x step = {fastest * step:.3g} > {MAX_RATE_STEP})",
            fix + ", or a higher control_rate",
        )
    return (
        AssumptionCheck(
            f"velocity loop rate K_p/M_min resolved by the step (step {step:.3g} s)", fastest * step, "<", MAX_RATE_STEP
        ),  # fmt: skip
    )
