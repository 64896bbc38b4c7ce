"""Passive mechanical realization of the dynamic damping controller (Li & Horowitz Part I, Sec. IV)."""

from smartgym.realization.passive_dampers import (
    Assumption2Report,
    PowerBalance,
    Realization,
    RealizationError,
    check_assumption2,
    d_dagger,
    mechanism_power_balance,
    proposition1,
    realize,
    simulate_mechanism,
)

__all__ = [
    "Assumption2Report",
    "PowerBalance",
    "Realization",
    "RealizationError",
    "check_assumption2",
    "d_dagger",
    "mechanism_power_balance",
    "proposition1",
    "realize",
    "simulate_mechanism",
]
