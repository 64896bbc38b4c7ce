"""The isotonic family in a scenario: [controller] gives the resisting torque and the linear zone; the step must
resolve the zone's rate ``T_0 / (v_eps M_min)``."""

from __future__ import annotations

import math

from smartgym.scenarios import Scenario, ScenarioError
from smartgym.scenarios.schema import POSITIVE, Field, Kind

SCHEMA = {
    "isotonic": Kind(
        "Isotonic (constant torque) exercise, as a weight stack or a braked ergometer: T = -T_0 sat(xd / v_eps), "
        "a constant torque resisting the motion, linear below v_eps; passive by construction (T xd <= 0). It "
        "follows no reference.",
        (
            Field("torque", POSITIVE, "N m", "T_0: the resisting torque."),
            Field("v_eps", POSITIVE, "rad/s", "Half-width of the linear zone at rest.", 0.2),
        ),
    ),
}


def build(scenario: Scenario, parts):
    """The design from [controller]."""
    from smartgym.families.isotonic.design import IsotonicController

    c = scenario.data["controller"]
    return IsotonicController(float(c["torque"]), float(c["v_eps"]))


def assumptions(scenario: Scenario, parts, controller) -> tuple:
    """In its linear zone the load is a damper ``T_0 / v_eps`` on the least inertia: its rate must be resolved by
    the step as every rate of the plant is (:data:`smartgym.build.MAX_RATE_STEP`)."""
    from smartgym.build import MAX_RATE_STEP, AssumptionCheck, _least_inertia

    sim = scenario.data["simulation"]
    rate, substeps = float(sim["control_rate"]), int(sim["substeps"])
    step = 1.0 / (rate * (substeps if sim["mode"] == "continuous" else 1))
    fastest = controller.torque / (controller.v_eps * _least_inertia(parts.machine))
    if not fastest * step <= MAX_RATE_STEP:
        need = fastest * step / MAX_RATE_STEP
        raise ScenarioError(
            "controller.v_eps",
            f"the linear zone's rate T_0/(v_eps M_min) = {fastest:.4g} 1/s is too fast for a step of {step:.3g} s "
            f"(rate x step = {fastest * step:.3g} > {MAX_RATE_STEP})",
            f"give v_eps >= {controller.v_eps * need:.4g} rad/s, or a smaller step"
            + (f" (substeps >= {math.ceil(substeps * need)})" if sim["mode"] == "continuous" else ""),
        )
    return (
        AssumptionCheck(
            f"linear zone rate T_0/(v_eps M_min) resolved by the step (step {step:.3g} s)",
            fastest * step,
            "<",
            MAX_RATE_STEP,
        ),  # fmt: skip
    )
