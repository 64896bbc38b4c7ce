"""Controllers of one's own, from a file or a module (:mod:`smartgym.plugins`): ``controller.kind = "plugin"``; and
user models of one's own (``user.kind = USER_KIND``, :mod:`smartgym.families.plugin.user_loader`)."""

from smartgym.families.registry import CRANK_MACHINES, CRANK_USERS, Family

#: the [user] kind of a plug-in user model (a user kind, loaded from this folder: not this family's controller kind)
USER_KIND = "plugin"

FAMILY = Family(
    name="plugin",
    kinds=("plugin",),
    schema="smartgym.families.plugin.scenario:SCHEMA",
    build="smartgym.families.plugin.scenario:build",
    summarize="smartgym.families.plugin.summary:summarize",
    accepts={"machine.kind": CRANK_MACHINES, "user.kind": CRANK_USERS},
    doc="A compiled controller of one's own, behind the same supervisor and passivity layer.",
)
