"""Exercise objectives: the modified power criterion of Li & Horowitz Part I eq. 5."""

from smartgym.objectives.modified_power import ForceVelocity, ModifiedPower

__all__ = ["ForceVelocity", "ModifiedPower"]
