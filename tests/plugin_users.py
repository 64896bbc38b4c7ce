"""What tests/test_user_plugins.py (the compiled plug-in user) and tests/test_python_users.py (the Python one) share:
the Part I user of crank-part1.toml as a built-in Hill table, the crank families both run it under, the scenario
they build around a user, and the comparisons of a plug-in user's run with the built-in user it restates."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import smartgym

ROOT = Path(__file__).resolve().parents[1]

#: the Part I user of crank-part1.toml, Part I eq. 4 with a = {cos = [20, 4], sin = [2]}, b = {cos = [4, 0.5]}:
#: what each test module's PART1_USER restates as a plug-in
PART1_HILL = {"kind": "hill", "a": {"cos": [20.0, 4.0], "sin": [2.0]}, "b": {"cos": [4.0, 0.5]}}

#: each crank family, with its [controller] table and the other tables it needs, that a plug-in user runs under
FAMILIES = {
    "dynamic_damping": ({"kind": "dynamic_damping", "flywheel_inertia": 1.0, "gamma": 1.0, "hill": PART1_HILL}, {}),
    "pvfc": ({"kind": "pvfc", "flywheel_inertia": 1.0, "hill": PART1_HILL}, {}),
    "isokinetic": (
        {"kind": "isokinetic", "kp": 20.0, "ki": 100.0, "torque_max": 25.0},
        {"reference": {"kind": "constant", "value": 2.0}},
    ),
    "isotonic": ({"kind": "isotonic", "torque": 6.0}, {}),
}

#: the columns in which a plug-in user's run must equal the built-in user's
MOTION = ("x", "xdot", "user_force", "motor_torque", "supplied_energy", "motor_work")


def write_plugin(tmp_path: Path, source: str) -> dict:
    """``source`` (a module defining ``Part1User``) written to tmp_path, and the [user] table naming it."""
    (tmp_path / "part1_user.py").write_text(source)
    return {"kind": "plugin", "file": str(tmp_path / "part1_user.py"), "class": "Part1User"}


def scenario(user: dict, controller: dict, *, duration=1.0, mode="continuous", machine=None, **extra) -> dict:
    machine = machine or {"kind": "rotary", "inertia": {"cos": [0.5, 0.08], "sin": [0.03]}, "xdot0": 1.0}
    return {"name": "u", "simulation": {"duration": duration, "control_rate": 1000.0, "mode": mode},
            "machine": machine, "user": user, "controller": controller, **extra}  # fmt: skip


def run(data: dict):
    return smartgym.simulate(smartgym.parse_scenario(data))


def assert_same_motion(a, b, columns=MOTION, why: str = "") -> None:
    """Time series ``a`` equals ``b`` to round-off (1e-9 of each column's largest value, at least 1): the two users
    evaluate cos and sin by different paths, nothing else."""
    for col in columns:
        ref = b[col].to_numpy()
        scale = max(1.0, float(np.max(np.abs(ref))))
        assert np.max(np.abs(a[col].to_numpy() - ref)) <= 1e-9 * scale, f"{why}: {col}" if why else col


def builtin_scenario_on(name: str, user: dict) -> tuple:
    """The built-in scenario ``name`` (0.5 s), run on PART1_HILL and on ``user``: the two results."""
    sc = smartgym.load_scenario(smartgym.builtin_path(name), ["simulation.duration=0.5"])
    data = json.loads(json.dumps(sc.data))
    data["user"] = {**PART1_HILL}
    builtin = run(data)
    data["user"] = user
    return builtin, run(data)


def closed_loop_matches_simulate(data: dict, steps: int = 500) -> None:
    """Runtime + VirtualMachine of the sampled scenario ``data``, closed in Python, reproduce simulate()'s velocity
    to the bit (both run the same compiled period and the same generated crank_advance)."""
    sc = smartgym.parse_scenario(data)
    rt, vm = smartgym.Runtime.from_scenario(sc), smartgym.VirtualMachine.from_scenario(sc)
    t, x, xd, f = vm.reset()
    rt.reset()
    xs = []
    for _ in range(steps):
        t, x, xd, f = vm.advance(rt.step(t, x, xd, f))
        xs.append(xd)
    ref = smartgym.simulate(sc).timeseries["xdot"].to_numpy()
    assert np.array_equal(np.array(xs), ref[1:])


#: examples/speed_limit_python.py's brake, the Python level of a plug-in controller
SPEED_LIMIT_PYTHON = {"kind": "plugin", "file": str(ROOT / "examples" / "speed_limit_python.py"),
                      "class": "SpeedLimitPython"}  # fmt: skip


def final_speed_at_constant_inertia(user: dict, controller: dict, mode: str) -> float:
    """The velocity after 10 s of ``user`` on J = 1 kg m^2 under ``controller``."""
    r = run(scenario(user, controller, duration=10.0, mode=mode, machine={"kind": "constant_inertia", "inertia": 1.0}))
    return float(r.timeseries["xdot"].iloc[-1])
