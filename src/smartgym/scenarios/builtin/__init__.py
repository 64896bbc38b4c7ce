"""Scenario files shipped with smartgym (read with importlib.resources)."""
