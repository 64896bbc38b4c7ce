"""Controllers of one's own, from a file or a module (:mod:`smartgym.plugins`): ``controller.kind = "plugin"``. (User
models of one's own are the user model of :mod:`smartgym.users.plugin`.)"""

from smartgym.families.registry import CRANK_MACHINES, CRANK_USERS, Family

FAMILY = Family(
    name="plugin",
    kinds=("plugin",),
    schema="smartgym.families.plugin.scenario:SCHEMA",
    build="smartgym.families.plugin.scenario:build",
    summarize="smartgym.families.plugin.summary:summarize",
    accepts={"machine.kind": CRANK_MACHINES, "user.kind": CRANK_USERS},
    doc="A compiled controller of one's own, behind the same supervisor and passivity layer.",
)
