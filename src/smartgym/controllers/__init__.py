"""The controller protocol: what the engine asks of every family's design (:class:`Controller`), and the error a
design raises when it breaks its paper's assumptions. The families themselves are in :mod:`smartgym.families`."""

from smartgym.controllers.base import Controller, DesignError

__all__ = ["Controller", "DesignError"]
