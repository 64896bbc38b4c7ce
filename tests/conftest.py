"""Shared builders for the tests: small, realistic arm-crank loops."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

from smartgym.circle import PeriodicFunction as P
from smartgym.engine import ClosedLoop
from smartgym.families.velocity_field.design import VelocityFieldController
from smartgym.machines import RotaryMachine
from smartgym.objectives import ModifiedPower
from smartgym.users import AffineHillUser

# Heavy property runs live behind a profile; CI still tries hundreds of cases.
settings.register_profile("ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("deep", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def crank(m=(0.5, 0.08), ms=(0.03,)):
    return RotaryMachine(P.fourier(list(m), list(ms)))


def hill_user(a=(20.0, 4.0), a_s=(2.0,), b=(4.0, 0.5)):
    return AffineHillUser(P.fourier(list(a), list(a_s)), P.fourier(list(b)))


def dd_loop(machine=None, user=None, kind="dynamic_damping", field=None, gamma=1.0, flywheel_inertia=1.0, **kw):
    machine = machine or crank()
    user = user or hill_user()
    field = field or ModifiedPower(1.0).optimal_field(user)
    c = VelocityFieldController.design(kind, machine, field, user, flywheel_inertia, None, gamma, **kw)
    return ClosedLoop(machine, user, c)


@pytest.fixture
def loop():
    return dd_loop()
