"""Controllers. Each is a design object that packs itself for a compiled control-law kernel."""

from smartgym.controllers.self_optimizing import SelfOptimizingController
from smartgym.controllers.velocity_field import DesignError, VelocityFieldController

__all__ = ["DesignError", "SelfOptimizingController", "VelocityFieldController"]
