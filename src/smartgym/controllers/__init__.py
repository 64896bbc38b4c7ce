"""Controllers. Each is a design object that packs itself for a compiled control-law kernel."""

from smartgym.controllers.velocity_field import DesignError, VelocityFieldController

__all__ = ["DesignError", "VelocityFieldController"]
