"""Reference generators: the desired velocity fields V_d(x, t) a controller tracks."""

from smartgym.references.fields import ConstantField, ModulatedField, PeriodicField, RatioField, VelocityField

__all__ = ["ConstantField", "ModulatedField", "PeriodicField", "RatioField", "VelocityField"]
