"""The damper in a scenario: its [user] kind, the model, and its rate (smartgym.build's step rule)."""

from __future__ import annotations

from smartgym.scenarios.schema import NONNEGATIVE, Field, Kind

SCHEMA = {
    "damper": Kind(
        "A passive viscous load F = -c xdot (not a person: a test load).",
        (Field("c", NONNEGATIVE, "N m s/rad", "Damping coefficient."),),
    ),
}


def build(d: dict, seed: int, base_dir):
    """The damper of [user]."""
    from smartgym.users.damper.model import DamperUser

    return DamperUser(float(d["c"]))


def rates(d: dict, user, least_inertia: float) -> list[tuple[str, float, str]]:
    """The decay rate c / M of M v' = -c v, at the least inertia M."""
    m = least_inertia
    return [("user.c", float(d["c"]) / m, f"the damping c / M_min = {d['c']:.4g} / {m:.4g}")]
