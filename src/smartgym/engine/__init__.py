"""The simulation engine: compiled closed loops, the Simulator, and the adaptive oracle for tests."""

from smartgym.engine.simulator import ClosedLoop, DivergenceError, Trajectory, run

__all__ = ["ClosedLoop", "DivergenceError", "Trajectory", "run"]
