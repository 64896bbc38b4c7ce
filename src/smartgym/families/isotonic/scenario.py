"""The isotonic family in a scenario: [controller] gives the resisting torque and the linear zone; the step must
resolve the zone's rate ``T_0 / (v_eps M_min)``."""

from __future__ import annotations

from smartgym.scenarios import Scenario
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
    from smartgym.build import MAX_RATE_STEP, _least_inertia, check_controller_rate

    fastest = controller.torque / controller.v_eps / _least_inertia(parts.machine)  # inf, not 0/0, for a tiny v_eps

    def fix(continuous, step, need):
        wider = controller.v_eps * fastest * step / MAX_RATE_STEP
        return "controller.v_eps", f"give v_eps >= {wider:.4g} rad/s, or a smaller step" + (
            f" (substeps >= {need})" if continuous else ""
        )

    return (
        check_controller_rate(
            scenario,
            fastest,
            "the linear zone's rate T_0/(v_eps M_min)",
            "linear zone rate T_0/(v_eps M_min) resolved by the step",
            fix,
            (
                "controller.v_eps",
                "the linear zone's rate T_0/(v_eps M_min) overflows",
                "give a v_eps of a moderate size",
            ),
        ),
    )
