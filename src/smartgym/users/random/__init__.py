"""A bounded random force, a sum of sinusoids: not a Hill user, a test of the passivity guarantee of Li & Horowitz
Part I eq. 7 against a user who pushes and pulls (Kapadia, Tatlicioglu & Dawson Sec. VI)."""

from smartgym.users.registry import CRANK, UserModel

USER_MODEL = UserModel(
    "random",
    ("random",),
    schema="smartgym.users.random.scenario:SCHEMA",
    build="smartgym.users.random.scenario:build",
    rates="smartgym.users.random.scenario:rates",
    acts_on=CRANK,
    doc="A band-limited random torque.",
)
