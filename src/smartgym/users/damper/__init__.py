"""A braking load ``F = -c xdot``: not a person, a test of Li & Horowitz Part I eq. 7 (it only ever takes energy
out of the machine)."""

from smartgym.users.registry import CRANK, UserModel

USER_MODEL = UserModel(
    "damper",
    ("damper",),
    schema="smartgym.users.damper.scenario:SCHEMA",
    build="smartgym.users.damper.scenario:build",
    rates="smartgym.users.damper.scenario:rates",
    acts_on=CRANK,
    doc="A passive viscous load.",
)
