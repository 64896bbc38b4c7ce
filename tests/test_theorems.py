"""Li & Horowitz Part I, Theorems 1 and 2, on several machines and Hill surfaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import crank, dd_loop, hill_user
from smartgym.circle import PeriodicFunction as P
from smartgym.controllers import DesignError
from smartgym.engine import ClosedLoop, run
from smartgym.families.velocity_field.design import VelocityFieldController
from smartgym.machines import RotaryMachine
from smartgym.references import ConstantField, PeriodicField
from smartgym.results.summary import ERROR_FLOOR
from smartgym.users import DamperUser

MACHINES = {
    "fourier crank": crank(),
    "heavy crank": crank((0.9, 0.15), (0.05,)),
    "measured table": RotaryMachine(
        P.table(np.linspace(0, 2 * np.pi, 8, endpoint=False), [0.35, 0.42, 0.5, 0.44, 0.38, 0.31, 0.28, 0.3])
    ),
}
#: (a cos coefficients, a sin coefficients, b cos coefficients) of the affine Hill users F = a(x) - b(x) xd
USER_COEFFICIENTS = {
    "strong": ((20.0, 4.0), (2.0,), (4.0, 0.5)),
    "weak, shifted": ((8.0, 2.0), (-1.5,), (2.0, 0.4)),
}
USERS = {name: hill_user(*c) for name, c in USER_COEFFICIENTS.items()}
_X = np.linspace(0.0, 2.0 * np.pi, 2**18, endpoint=False)


def _fourier(cos, sin=()):
    return sum(c * np.cos(k * _X) for k, c in enumerate(cos)) + sum(c * np.sin((k + 1) * _X) for k, c in enumerate(sin))


def paper_zeta(machine, coefficients, margin=0.25):
    """Part I Theorem 2's rate zeta = P_min / Ebar for the power-optimal field of an affine Hill user, from the
    paper and not from the controller: with rho = 1, V_d = a/(2b) (eq. 6) and F_d = a - b V_d = a/2, so
    F_d V_d = a^2/(4b) and P_min = min_x a^2/(4b) (Assumption 1); Ebar = (1 + margin) max_x 1/2 M V_d^2 (eqs.
    13-14, with the controller's default margin 0.25). The extremes are taken on 2^18 points (the controller's
    1024-point grid is within 1e-5 relative of them: curvature times (pi/1024)^2/2)."""
    a_cos, a_sin, b_cos = coefficients
    a, b = _fourier(a_cos, a_sin), _fourier(b_cos)
    v = a / (2.0 * b)
    return float(np.min(a * a / (4.0 * b))) / ((1.0 + margin) * float(np.max(0.5 * machine.inertia(_X) * v * v)))


@pytest.mark.parametrize("xdot0,v2_0", [(0.5, 1.0), (3.0, 0.2), (-0.5, 2.0)])
def test_theorem1_energy_is_conserved_and_va_converges_to_beta_Va(xdot0, v2_0):
    """Theorem 1: with F = 0, d/dt kappa_a = F xd = 0 (eq. 24) and v_a -> beta V_a,
    beta = sqrt(kappa_a / Ebar), from every start but v_a(0) = -beta V_a."""
    machine = crank()
    field = PeriodicField(P.fourier([2.5, 0.3], [0.2]))
    c = VelocityFieldController.design("pvfc", machine, field, None, 1.0, None, 2.0, flywheel_v0=v2_0)
    loop = ClosedLoop(machine, DamperUser(0.0), c)
    tr = run(loop, 30.0, x0=0.3, xdot0=xdot0)
    kappa = tr.column("stored_energy")
    assert np.max(np.abs(kappa - kappa[0])) < 1e-9 * kappa[0]
    beta = math.sqrt(kappa[0] / c.energy)
    e1 = tr.column("xdot") - beta * tr.column("v_desired")
    e2 = tr.column("flywheel_velocity") - beta * tr.column("flywheel_v_desired")
    e = np.hypot(e1, e2)
    assert e[-1] < 1e-8 * max(1.0, e[0])
    assert np.all(np.diff(e[e > 1e-10]) < 1e-12)  # Lyapunov stable (eq. 27): W_beta never grows


@pytest.mark.parametrize("machine", MACHINES.values(), ids=MACHINES.keys())
@pytest.mark.parametrize("user", USERS.keys())
@pytest.mark.parametrize("xdot0", [0.5, 4.0])
def test_theorem2_error_decays_at_least_at_zeta_over_two(machine, user, xdot0):
    """Theorem 2.3 with zeta = P_min/Ebar (the statement; NOTES.md erratum on the proof's 'zeta = P_min'):
    ||e(t)||_Ma <= ||e(0)||_Ma exp(-zeta t / 2) for a user on the assumed Hill surface, with the controller's
    zeta equal to the paper's for this machine and user (:func:`paper_zeta`)."""
    loop = dd_loop(machine=machine, user=USERS[user])
    zeta = loop.controller.zeta
    assert zeta == pytest.approx(paper_zeta(machine, USER_COEFFICIENTS[user]), rel=1e-5)
    tr = run(loop, 12.0, x0=0.0, xdot0=xdot0)
    t, en = tr.column("t"), tr.column("error_norm")
    live = en > ERROR_FLOOR
    bound = en[0] * np.exp(-0.5 * zeta * t)
    assert np.all(en[live] <= bound[live] * (1 + 1e-6))
    assert en[-1] < 1e-6 * en[0] or en[-1] < ERROR_FLOOR


def test_theorem2_lyapunov_inequality_with_a_foreign_force():
    """Eq. 38: Wdot <= -zeta W + e1 (F - F_d) holds for any force, here a braking user."""
    base = dd_loop()
    loop = ClosedLoop(base.machine, DamperUser(1.5), base.controller)
    tr = run(loop, 5.0, control_rate=2000.0, x0=0.0, xdot0=2.0)
    W = 0.5 * tr.column("error_norm") ** 2
    t = tr.column("t")
    x, v = tr.column("x"), tr.column("v_desired")
    Fd = base.user.hill(x, v)
    rhs = -base.controller.zeta * W + tr.column("e1") * (tr.column("user_force") - Fd)
    Wdot = np.gradient(W, t)
    assert np.all(Wdot[2:-2] <= rhs[2:-2] + 1e-4 * (1 + np.abs(rhs[2:-2])))


def test_assumption1_is_checked_when_the_controller_is_designed():
    """Part I Assumption 1: V_d > 0, F_d V_d >= P_min > 0, and Ebar above max 1/2 M V_d^2 (eq. 14)."""
    machine, user = crank(), hill_user()
    with pytest.raises(DesignError, match="positive") as e:
        VelocityFieldController.design("dynamic_damping", machine, PeriodicField(P.fourier([0.5, 1.0])), user)
    assert e.value.key == "reference"
    with pytest.raises(DesignError, match="concentric"):  # a field faster than a/b: the user cannot push
        VelocityFieldController.design("dynamic_damping", machine, ConstantField(6.0), user)
    with pytest.raises(DesignError) as e:
        VelocityFieldController.design("dynamic_damping", machine, ConstantField(2.0), user, energy=0.5)
    assert e.value.key == "controller.energy"


@pytest.mark.parametrize(("m_cos", "m_sin"), [(0.08, 0.03), (0.15, -0.05), (0.0, 0.1)])
def test_energy_is_chosen_with_the_stated_margin(m_cos, m_sin):
    """Ebar = (1 + margin) max_x 1/2 M V_d^2 (Part I eqs. 13-14), analytic for a constant field V on the crank
    M(x) = 0.5 + m_c cos x + m_s sin x: max M = 0.5 + sqrt(m_c^2 + m_s^2), at x = atan2(m_s, m_c), mostly between
    two points of the controller's 1024-point grid (which loses at most sqrt(m_c^2 + m_s^2) (pi/1024)^2 / 2 =
    5e-7 relative). With margin 0.5 and V = 2 rad/s: Ebar = 1.5 (0.5 + sqrt(m_c^2 + m_s^2)) 2."""
    c = dd_loop(machine=crank((0.5, m_cos), (m_sin,)), field=ConstantField(2.0), energy_margin=0.5).controller
    assert c.energy == pytest.approx(1.5 * 0.5 * (0.5 + math.hypot(m_cos, m_sin)) * 2.0**2, rel=1e-5)


def _modulated_loop(kind, user=None):
    from smartgym.references import ModulatedField

    machine, user = crank(), user or hill_user()
    field = ModulatedField(P.fourier([2.2, 0.2], [0.1]), 0.15, 1.3)
    c = VelocityFieldController.design(kind, machine, field, hill_user(), 1.0, None, 2.0)
    return ClosedLoop(machine, user, c)


def test_theorem1_holds_for_a_field_that_varies_in_time():
    """With V_d(x, t), G of eq. 20 carries S_a (eq. 18) so that eq. 22 still holds: kappa_a is conserved
    (eq. 24) and v_a -> beta V_a(x, t). Without S_a the PVFC would not follow the modulation."""
    loop = _modulated_loop("pvfc", DamperUser(0.0))
    tr = run(loop, 30.0, control_rate=2000.0, x0=0.0, xdot0=0.8)
    kappa = tr.column("stored_energy")
    assert np.max(np.abs(kappa - kappa[0])) < 1e-9 * kappa[0]
    beta = math.sqrt(kappa[0] / loop.controller.energy)
    e = np.hypot(
        tr.column("xdot") - beta * tr.column("v_desired"),
        tr.column("flywheel_velocity") - beta * tr.column("flywheel_v_desired"),
    )
    assert e[-1] < 1e-7 and e[0] > 0.1
    assert np.ptp(tr.column("v_desired")[-4000:]) > 0.3  # the field really moved in time


def test_theorem2_holds_for_a_field_that_varies_in_time():
    """Theorem 2 with V_d(x, t): P_min is the minimum of F_d V_d over x and t (Assumption 1.3)."""
    loop = _modulated_loop("dynamic_damping")
    zeta = loop.controller.zeta
    tr = run(loop, 10.0, control_rate=2000.0, x0=0.0, xdot0=4.0)
    t, en = tr.column("t"), tr.column("error_norm")
    live = en > ERROR_FLOOR
    assert np.all(en[live] <= en[0] * np.exp(-0.5 * zeta * t[live]) * (1 + 1e-6))
    assert en[-1] < 1e-6 * en[0]


def test_theorem1_summary_from_a_subnormal_start():
    """A PVFC run from rest but for a subnormal speed (xdot0 = 1e-155 with the flywheel at rest, which the schema
    admits; tests/strategies.part1 drew such floats): relative to its initial energy of about 1e-311 J the energy
    drift overflows. The summary says inf, as numpy did, but without numpy's RuntimeWarning."""
    import warnings

    import smartgym
    from smartgym.scenarios import builtin_path, load_scenario

    sets = ["controller.kind=pvfc", "machine.xdot0=1e-155", "controller.flywheel_v0=0", "simulation.duration=1"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = smartgym.simulate(load_scenario(builtin_path("crank-part1"), sets))
    t1 = r.summary["theorem1"]
    assert 0.0 < r.summary["passivity"]["initial_stored_energy"] < 1e-300
    assert t1["energy_drift_relative"] == math.inf


def test_theorem2_bound_below_float_range_is_violated_without_a_warning():
    """An error that does not decay, over a run long enough that e0 exp(-zeta t / 2) underflows (zeta = 1, t up to
    2000 s: exp(-1000) < 1e-308): the bound is violated by more than any float (ratio inf, bound_holds False), and the
    summary says so without a RuntimeWarning on the user's terminal."""
    import warnings

    from smartgym.results.summary import decay

    t = np.linspace(0.0, 2000.0, 20001)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = decay(t, np.ones_like(t), 1.0)
    assert out["worst_ratio_to_bound"] == float("inf") and out["bound_holds"] is False
