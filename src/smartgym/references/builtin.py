"""The built-in reference kinds: their [reference] tables and builds, one :class:`ReferenceModel` each
(:mod:`smartgym.references.registry`).

``optimal`` provides ``self``: the controller's own reference, V* of the Hill surface it assumes (Li & Horowitz
Part I eq. 6) for a velocity field controller, or the one it generates (Part II Sec. IV). ``constant`` provides a
velocity field (V(x) = value) and a set-point; ``field`` a given periodic V(x) (Part I Sec. II-C);
``trajectory`` the biceps curl of Allen, Stubbs & Dixon Sec. V; ``extremum_search`` the online search for the
set-point that maximizes the measured objective (Kapadia, Tatlicioglu & Dawson Sec. V).
"""

from __future__ import annotations

from smartgym.references.registry import (
    SELF,
    SET_POINT,
    SET_POINT_SEARCH,
    TRAJECTORY,
    VELOCITY_FIELD,
    ReferenceModel,
)
from smartgym.scenarios.schema import ANY, POSITIVE, ArrayOf, Choice, Field, Integer, Kind, Periodic

SCHEMA = {
    "optimal": Kind("The velocity field that optimizes the objective on the Hill surface the controller assumes."),
    "constant": Kind("A constant velocity.", (Field("value", POSITIVE, "rad/s", "The velocity."),)),
    "field": Kind("A given velocity field V(x).", (Field("v", Periodic(), "rad/s", "The velocity field V(x)."),)),
    "trajectory": Kind(
        "A position trajectory, the biceps curl q_d = offset + amplitude (1 - cos(2 pi t / period)) (Allen, "
        "Stubbs & Dixon Sec. V: pi/9 + 7 pi/36 (1 - cos(pi t / 10))); for the icl_switched controller.",
        (
            Field("offset", ANY, "rad", "Angle at the start and the end of each curl.", 0.3490658503988659),
            Field("amplitude", POSITIVE, "rad", "Half the curl's range.", 0.6108652381980153),
            Field("period", POSITIVE, "s", "Duration of one curl (flexion then extension).", 20.0),
        ),
    ),
    "extremum_search": Kind(
        "The set-point that maximizes the measured objective tau xdot^rho, found online by experiments on "
        "the running machine (Kapadia et al. Sec. V; for the rise controller).",
        (
            Field("method", Choice(("brent",)), "", "Brent's minimization of minus the objective.", "brent"),
            Field(
                "bracket",
                ArrayOf(POSITIVE, 2, 2),
                "rad/s",
                "[lo, hi], 0 < lo < hi: the interval searched.",
            ),
            Field("settle_time", POSITIVE, "s", "Wait after each new set-point before measuring.", 20.0),
            Field("average_time", POSITIVE, "s", "Length of each measurement of the average objective.", 5.0),
            Field("tolerance", POSITIVE, "rad/s", "Brent's absolute tolerance on the set-point.", 0.05),
            Field(
                "smoothing",
                POSITIVE,
                "s",
                "Time constant of each of the four lags from set-point to desired velocity.",
                1.5,
            ),
            Field("max_evaluations", Integer(ge=1), "", "Most experiments the search may run.", 40),
        ),
    ),
}


def constant_field(d: dict):
    """V(x) = value (rad/s)."""
    from smartgym.references.fields import ConstantField

    return ConstantField(float(d["value"]))


def constant_set_point(d: dict) -> float:
    """The set-point, value (rad/s)."""
    return float(d["value"])


def periodic_field(d: dict):
    """The given V(x) on the circle."""
    from smartgym.circle import PeriodicFunction
    from smartgym.references.fields import PeriodicField

    return PeriodicField(PeriodicFunction.from_spec(d["v"]))


def curl(d: dict):
    """The curl of Allen, Stubbs & Dixon Sec. V."""
    from smartgym.references.trajectory import CurlTrajectory

    return CurlTrajectory(float(d["offset"]), float(d["amplitude"]), float(d["period"]))


def search(d: dict) -> dict:
    """The search's settings (units of the schema), by the names of ``families.rise.design.ExtremumSearch``."""
    return {
        "bracket": (float(d["bracket"][0]), float(d["bracket"][1])),
        "settle_time": float(d["settle_time"]),
        "average_time": float(d["average_time"]),
        "tolerance": float(d["tolerance"]),
        "smoothing": float(d["smoothing"]),
        "max_evaluations": int(d["max_evaluations"]),
        "method": d["method"],
    }


_HERE = "smartgym.references.builtin"

OPTIMAL = ReferenceModel("optimal", f"{_HERE}:SCHEMA", {SELF: None}, doc=SCHEMA["optimal"].doc)
CONSTANT = ReferenceModel(
    "constant",
    f"{_HERE}:SCHEMA",
    {VELOCITY_FIELD: f"{_HERE}:constant_field", SET_POINT: f"{_HERE}:constant_set_point"},
    value_key="reference.value",
)
FIELD = ReferenceModel("field", f"{_HERE}:SCHEMA", {VELOCITY_FIELD: f"{_HERE}:periodic_field"}, value_key="reference.v")
TRAJECTORY_CURL = ReferenceModel("trajectory", f"{_HERE}:SCHEMA", {TRAJECTORY: f"{_HERE}:curl"})
EXTREMUM_SEARCH = ReferenceModel("extremum_search", f"{_HERE}:SCHEMA", {SET_POINT_SEARCH: f"{_HERE}:search"})
