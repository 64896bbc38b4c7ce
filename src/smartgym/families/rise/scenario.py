"""The RISE family in a scenario (Kapadia, Tatlicioglu & Dawson 2009): its [controller] table, the design from it
and its reference (a constant set-point or the online extremum search), and Theorem 1's gain condition (eq. 21)."""

from __future__ import annotations

from smartgym.scenarios import Scenario, ScenarioError
from smartgym.scenarios.schema import GAIN_CONDITION, POSITIVE, Field, Kind

SCHEMA = {
    "rise": Kind(
        "Robust (RISE) velocity tracking u = T - tau with the auxiliary input of eq. 18 (Kapadia, Tatlicioglu "
        "& Dawson). Knows neither the machine's inertia nor the user: tau is measured. Its reference is "
        "kind = 'extremum_search' or 'constant'.",
        (
            Field("ks", POSITIVE, "1/s", "Gain ks of eq. 18.", 5.0),
            Field("beta", POSITIVE, "N m/s", "beta1 + beta2 of eq. 18 (Theorem 1: beta1 > zeta1 + zeta2).", 2.0),
            GAIN_CONDITION,
        ),
    ),
}


def build(scenario: Scenario, parts):
    """The RISE design from [controller] and its reference; neither the machine nor the user is read here (J is
    unknown, tau is measured)."""
    from smartgym.families.rise.design import ConstantSetpoint, ExtremumSearch, RiseController
    from smartgym.references.registry import SET_POINT, SET_POINT_SEARCH, build_reference, provides

    c = scenario.data["controller"]
    ref = scenario.data.get("reference", {})
    if provides(ref.get("kind", "optimal"), SET_POINT_SEARCH):  # the search's settings (Sec. V)
        reference = ExtremumSearch(**build_reference(ref, SET_POINT_SEARCH))
    else:
        reference = ConstantSetpoint(build_reference(ref, SET_POINT))
    return RiseController.design(float(c["ks"]), float(c["beta"]), reference, parts.objective.rho)


def assumptions(scenario: Scenario, parts, controller) -> tuple:
    """Theorem 1 (eq. 21), ``beta1 + beta2 > zeta1 + zeta2`` for the simulated machine's inertia bound and the
    largest set-point step: refused or reported as ``controller.gain_condition`` says."""
    from smartgym.build import AssumptionCheck

    refuse = scenario.get("controller.gain_condition", "report") == "refuse"
    inertia = parts.machine.inertia_bounds()[1]
    t1 = controller.theorem1(inertia, float(scenario.data["machine"].get("xdot0", 0.0)))
    need = t1.zeta1 + t1.zeta2
    if refuse and not t1.holds:
        raise ScenarioError(
            "controller.beta",
            f"Theorem 1's gain condition (eq. 21) fails: beta = {t1.beta:.4g} <= zeta1 + zeta2 = {need:.4g} N m/s "
            f"for J <= {inertia:g} kg m^2 and set-point steps up to {t1.max_step:g} rad/s",
            f"give beta > {need:.4g}, smooth the set-point more (reference.smoothing), or set "
            "controller.gain_condition = 'report' (the condition is sufficient, not necessary)",
        )
    name = (
        f"Kapadia Theorem 1 (eq. 21), beta1 + beta2 > zeta1 + zeta2 = {t1.zeta1:.4g} + {t1.zeta2:.4g}, "
        f"for J <= {inertia:g} kg m^2 and set-point steps <= {t1.max_step:g} rad/s"
    )
    return (AssumptionCheck(name, t1.beta, ">", need, "N m/s", refuse),)
