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


#: the most substeps a refusal offers as the remedy of a too-fast loop, beside a lower kp: beyond, the run would cost
#: that many times the integration work of the default, for a gain no dynamometer has
SUBSTEPS_OFFERED = 1000


def assumptions(scenario: Scenario, parts, controller) -> tuple:
    """The velocity loop's fastest rate, about ``K_p / M_min`` (the proportional action on the least inertia),
    must be resolved by the step as every rate of the plant is (:data:`smartgym.build.MAX_RATE_STEP`). A kp
    beyond is refused naming controller.kp, its loop's rate and the step's limit in numbers, and the largest kp
    the step resolves (with, in the continuous mode, the substeps that would resolve this kp, when they are few)."""
    from smartgym.build import MAX_RATE_STEP, _least_inertia, check_controller_rate

    least = _least_inertia(parts.machine)
    sim = scenario.data["simulation"]
    continuous = sim["mode"] == "continuous"
    step = 1.0 / (float(sim["control_rate"]) * (int(sim["substeps"]) if continuous else 1))
    fastest, limit = controller.kp / least, MAX_RATE_STEP / step
    if not fastest <= limit:
        need = fastest / limit * int(sim["substeps"]) if continuous else math.inf
        substeps = f", or simulation.substeps >= {math.ceil(need)}" if need <= SUBSTEPS_OFFERED else ""
        raise ScenarioError(
            "controller.kp",
            f"{controller.kp:.4g} N m s/rad makes the velocity loop's rate K_p/M_min = {fastest:.4g} 1/s "
            f"(M_min = {least:.4g} kg m^2), above the {limit:.4g} 1/s limit of the {step:.3g} s step "
            f"(rate x step <= {MAX_RATE_STEP})",
            f"give kp <= {limit * least:.4g} N m s/rad{substeps}, or a higher simulation.control_rate",
        )

    def fix(continuous, step, need):  # not reached: refused above
        return "controller.kp", f"give kp <= {MAX_RATE_STEP / step * least:.4g} N m s/rad"

    return (
        check_controller_rate(
            scenario,
            fastest,
            "the velocity loop's rate K_p/M_min",
            "velocity loop rate K_p/M_min resolved by the step",
            fix,
            ("controller.kp", "the velocity loop's rate K_p/M_min overflows", "give a kp of a moderate size"),
        ),
    )
