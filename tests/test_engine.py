"""The fixed-step engine against the adaptive oracle, its order of convergence, ledger and modes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import smartgym
from conftest import dd_loop
from smartgym.build import build
from smartgym.engine import ClosedLoop, run
from smartgym.engine.oracle import oracle
from smartgym.users import RandomUser


def _final_error(loop, rate, duration=2.0):
    tr = run(loop, duration, control_rate=rate, x0=0.0, xdot0=1.0)
    ref = oracle(loop, np.array([0.0, duration]), 0.0, 1.0)[-1]
    return abs(tr.final_state[1] - ref[1]) + abs(tr.final_state[0] - ref[0])


def test_rk4_matches_the_adaptive_oracle(loop):
    """At 1 kHz the RK4 trajectory equals a DOP853 (rtol 1e-11) solution of the same ODE to ~1e-10."""
    t = np.linspace(0.0, 5.0, 5001)
    tr = run(loop, 5.0, control_rate=1000.0, x0=0.0, xdot0=1.0)
    ref = oracle(loop, t, 0.0, 1.0)
    np.testing.assert_allclose(tr.column("x"), ref[:, 0], atol=1e-9)
    np.testing.assert_allclose(tr.column("xdot"), ref[:, 1], atol=1e-9)
    np.testing.assert_allclose(tr.column("supplied_energy"), ref[:, 2], atol=1e-8)


def test_observed_order_of_convergence_is_four():
    """RK4 is fourth order: halving the step divides the global error by ~16 (log2 ratio ~ 4).

    A large initial error (xdot0 = 1 rad/s, V* ~ 2.5) and a slow field make the error measurable at
    coarse steps before round-off takes over."""
    loop = dd_loop(gamma=5.0)
    errs = [_final_error(loop, r) for r in (50.0, 100.0, 200.0)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), (errs, orders)


def test_ledger_balances_in_continuous_mode(loop):
    """stored(t) - stored(0) = supplied(t) - dissipated(t) (Theorem 2 proof, item 1), to RK4 accuracy."""
    tr = run(loop, 20.0, x0=0.0, xdot0=1.0)
    stored, supplied, dissipated = (tr.column(c) for c in ("stored_energy", "supplied_energy", "dissipated_energy"))
    residual = stored - stored[0] - supplied + dissipated
    assert np.max(np.abs(residual)) < 1e-8 * max(1.0, supplied[-1])
    assert np.all(np.diff(dissipated) >= -1e-12)  # B is positive definite (eq. 32)


def test_sampled_mode_converges_to_continuous_as_the_rate_rises(loop):
    """A zero-order hold perturbs the loop by O(dt): the sampled velocity approaches the continuous one."""
    common = 250.0  # compare on the 250 Hz grid that every run below samples
    cont = run(loop, 3.0, control_rate=4000.0, x0=0.0, xdot0=1.0).column("xdot")[:: int(4000 / common)]
    gaps = []
    for rate in (250.0, 500.0, 1000.0):
        s = run(loop, 3.0, mode="sampled", control_rate=rate, substeps=int(64000 / rate), x0=0.0, xdot0=1.0)
        gaps.append(np.max(np.abs(s.column("xdot")[:: int(rate / common)] - cont)))
    assert gaps[0] > gaps[1] > gaps[2]
    assert 1.6 < gaps[0] / gaps[1] < 2.5 and 1.6 < gaps[1] / gaps[2] < 2.5  # first order in dt


def test_same_seed_same_run():
    loop = dd_loop()
    loop = ClosedLoop(loop.machine, RandomUser(10.0, 2.0, seed=3), loop.controller)
    a = run(loop, 2.0, x0=0.0, xdot0=1.0).data
    b = run(loop, 2.0, x0=0.0, xdot0=1.0).data
    assert np.array_equal(a, b, equal_nan=True)  # tank_energy is NaN without a passivity layer


@pytest.mark.slow
def test_pure_python_path_equals_the_compiled_one(tmp_path):
    """SMARTGYM_PURE_PYTHON=1 runs the same kernels uncompiled; results agree to round-off."""
    code = (
        "import json, sys; sys.path.insert(0, 'tests'); from conftest import dd_loop;"
        "from smartgym.engine import run;"
        "tr = run(dd_loop(), 0.05, x0=0.0, xdot0=1.0); print(json.dumps(tr.data[-1].tolist()))"
    )
    env = dict(os.environ, SMARTGYM_PURE_PYTHON="1")
    root = os.path.dirname(os.path.dirname(__file__))
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, check=True)
    pure = np.array(json.loads(out.stdout))
    compiled = run(dd_loop(), 0.05, x0=0.0, xdot0=1.0).data[-1]
    np.testing.assert_allclose(pure, compiled, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("crank-part1", ["simulation.mode='sampled'"]),
        ("crank-part2", []),
        ("crank-part2", ["simulation.mode='sampled'"]),
        ("kapadia-sec6", []),
        ("kapadia-sec6", ["simulation.mode='sampled'", "simulation.torque_noise=0.5"]),
    ],
)
def test_pure_python_path_equals_the_compiled_one_for_every_family(name, overrides):
    """Every controller family's loops (continuous and sampled, with a noisy sensor) give the same samples
    uncompiled as compiled, to round-off: the compiled path is the readable source, not a second one."""
    ov = ["simulation.duration=0.05", *overrides]
    code = (
        "import json, smartgym; from smartgym.build import build; from smartgym.engine import run;"
        f"sc = smartgym.load_scenario(smartgym.builtin_path({name!r})).with_overrides({ov!r}); p = build(sc);"
        "tr = run(p.loop, p.duration, mode=p.mode, control_rate=p.control_rate, substeps=p.substeps, x0=p.x0,"
        " xdot0=p.xdot0, torque_noise=p.torque_noise, seed=p.seed); print(json.dumps(tr.data.tolist()))"
    )
    env = dict(os.environ, SMARTGYM_PURE_PYTHON="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    pure = np.array(json.loads(out.stdout.strip().splitlines()[-1]))
    sc = smartgym.load_scenario(smartgym.builtin_path(name)).with_overrides(ov)
    p = build(sc)
    compiled = run(p.loop, p.duration, mode=p.mode, control_rate=p.control_rate, substeps=p.substeps, x0=p.x0,
                   xdot0=p.xdot0, torque_noise=p.torque_noise, seed=p.seed).data  # fmt: skip
    np.testing.assert_allclose(pure, compiled, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("name", "overrides", "every"),
    [
        ("crank-part2", ["simulation.duration=30"], 20),  # the supervisor's events split the chunks
        # the noise is read by crank-safety's supervisor (force_range), not by the dynamic damping law
        ("crank-safety", ["simulation.duration=10", "simulation.torque_noise=0.1"], 10),
        ("elbow-icl", ["simulation.duration=30"], 10),  # the switching events, the elbow's own loops
    ],
)
def test_decimated_record_is_the_full_record_subsampled(name, overrides, every):
    """simulation.output_rate only thins the record: the run is the same, so the decimated time series is every
    ``every``-th row of the full-rate one (to rounding: a chunk's times are k dt from its own start), its last
    row the final state."""
    import smartgym

    rate = 1000.0
    full = smartgym.simulate(
        smartgym.load_scenario(smartgym.builtin_path(name), [*overrides, f"simulation.output_rate={rate}"])
    )
    thin = smartgym.simulate(
        smartgym.load_scenario(smartgym.builtin_path(name), [*overrides, f"simulation.output_rate={rate / every}"])
    )
    a, b = full.timeseries.iloc[::every].reset_index(drop=True), thin.timeseries
    assert len(b) == len(a) and b["t"].iloc[-1] == pytest.approx(full.timeseries["t"].iloc[-1])
    for col in ("t", "x", "xdot", "supplied_energy", "stored_energy"):
        np.testing.assert_allclose(b[col].to_numpy(), a[col].to_numpy(), rtol=1e-12, atol=1e-12)
