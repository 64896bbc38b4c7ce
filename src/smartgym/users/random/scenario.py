"""The random user in a scenario: its [user] kind, the model, and its rate (smartgym.build's step rule)."""

from __future__ import annotations

import math

import numpy as np

from smartgym.scenarios.schema import COMPONENTS, NONNEGATIVE, POSITIVE, SEED, Field, Kind, Ref

SCHEMA = {
    "random": Kind(
        "Band-limited random torque: a sum of sinusoids of random phase.",
        (
            Field("amplitude", NONNEGATIVE, "N m", "Bound of the torque's magnitude (never exceeded)."),
            Field("bandwidth", POSITIVE, "Hz", "Highest frequency of the components."),
            Field("components", COMPONENTS, "", "Number of sinusoids.", 16),
            Field("seed", SEED, "", "Seed of the phases and frequencies.", Ref("simulation.seed")),
        ),
    ),
}


def build(d: dict, seed: int, base_dir):
    """The random user of [user] (its seed, else the simulation's)."""
    from smartgym.users.random.model import RandomUser

    return RandomUser(float(d["amplitude"]), float(d["bandwidth"]), int(d.get("seed", seed)), int(d["components"]))


def rates(d: dict, user, least_inertia: float) -> list[tuple[str, float, str]]:
    """The angular frequency 2 pi f of its fastest component."""
    f = float(np.max(user.frequencies()))
    return [("user.bandwidth", 2.0 * math.pi * f, f"the random force's component at {f:.4g} Hz")]
