"""A user model of one's own, from a file or a module (:class:`smartgym.plugins.CompiledUser` or ``PythonUser``):
``user.kind = "plugin"``. Its force does not go through the built-in dispatch (:mod:`smartgym.users.kernels`):
the loops of the scenario's family are generated on it (:mod:`smartgym.users.plugin.loader`)."""

from smartgym.users.registry import CRANK, UserModel

USER_MODEL = UserModel(
    "plugin",
    ("plugin",),
    schema="smartgym.users.plugin.scenario:SCHEMA",
    build="smartgym.users.plugin.scenario:build",
    rates="smartgym.users.plugin.scenario:rates",
    loops="smartgym.users.plugin.loader:family_loops",
    acts_on=CRANK,
    doc="A user model of one's own: a compiled force kernel force(p, t, x, xd), or a Python force(self, t, x, xd).",
)
