"""From a validated scenario to the systems it describes: the edge where design assumptions are checked.

The scenario loader checks types, ranges and shapes; this module builds the models and checks what
needs them (Part I Assumption 1, the energy condition of eqs. 13-14). Every failure is a
:class:`~smartgym.scenarios.ScenarioError` naming the scenario key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from smartgym.circle import PeriodicFunction
from smartgym.controllers.base import DesignError
from smartgym.engine import ClosedLoop
from smartgym.engine.closed_loop import BASE_COLUMNS
from smartgym.engine.safety import CONTINUOUS_SAFETY_KEYS, TANK_THRESHOLD_DEFAULT
from smartgym.families.plugin import USER_KIND as PLUGIN_USER
from smartgym.machines import ConstantInertiaMachine, ElbowMachine, RotaryMachine
from smartgym.objectives import ModifiedPower
from smartgym.scenarios import Scenario, ScenarioError
from smartgym.users import (
    AffineHillUser,
    DamperUser,
    Effort,
    ExponentialHillUser,
    FesMuscle,
    HillUser,
    RandomUser,
    RecordedUser,
    User,
)


@dataclass(frozen=True)
class AssumptionCheck:
    """One assumption of the controller's paper as :func:`build` checked it: ``value`` against ``bound``.

    ``relation`` is ``">"`` (the assumption is value > bound) or ``"<"``; ``margin`` is how far inside the
    assumption the value lies (negative: it does not hold). ``refused`` says whether a failure refuses the
    scenario (False for a sufficient condition reported only, ``controller.gain_condition = "report"``).
    """

    name: str
    value: float
    relation: str
    bound: float
    unit: str = ""
    refused: bool = True

    @property
    def margin(self) -> float:
        return self.value - self.bound if self.relation == ">" else self.bound - self.value

    @property
    def holds(self) -> bool:
        return self.margin > 0.0


@dataclass(frozen=True)
class Plan:
    """Everything a run needs: the closed loop, the objective and the time settings."""

    loop: ClosedLoop
    objective: ModifiedPower
    duration: float
    mode: str
    control_rate: float
    substeps: int
    x0: float
    xdot0: float
    torque_noise: float = 0.0
    seed: int = 0
    record_every: int = 1
    safety: dict | None = None  # the supervisor's settings (engine.safety.make_io), None: no supervisor
    faults: tuple = ()
    assumptions: tuple[AssumptionCheck, ...] = ()  # what build checked, with its margins (smartgym validate)
    family: Any = None  # the controller's family (smartgym.families.Family)


def build_machine(d: dict) -> RotaryMachine | ElbowMachine:
    """The true machine of [machine]: rotary (Part I eq. 1), constant inertia (Kapadia eq. 1) or an elbow
    (Allen et al. eqs. 1-5)."""
    limit = float(d.get("torque_limit", math.inf))
    if d["kind"] == "elbow":
        names = ("inertia", "mgl", "theta0", "k_e1", "k_e2", "b_v", "b_d", "motor_gain")
        return ElbowMachine(*(float(d[n]) for n in names), torque_limit=limit)
    if d["kind"] == "constant_inertia":
        return ConstantInertiaMachine.from_inertia(float(d["inertia"]), limit)
    return RotaryMachine(PeriodicFunction.from_spec(d["inertia"]), limit)


def build_hill(d: dict, effort: Effort | None = None) -> HillUser:
    """A Hill surface from a table with kind "hill" (a(x), b(x), Part I eq. 4) or "exponential"."""
    if d.get("kind", "hill") == "exponential":
        return ExponentialHillUser(float(d["a"]), float(d["b"]), effort)
    return AffineHillUser(PeriodicFunction.from_spec(d["a"]), PeriodicFunction.from_spec(d["b"]), effort)


def build_user(d: dict, seed: int, base_dir: Path) -> User:
    """The simulated user of [user]: the truth, which the controller never reads."""
    kind = d["kind"]
    if kind in ("hill", "exponential"):
        effort = Effort(**d["effort"]) if "effort" in d else None
        return build_hill(d, effort)
    if kind == "damper":
        return DamperUser(float(d["c"]))
    if kind == "fes_muscle":
        fatigue = Effort(**d["fatigue"]) if "fatigue" in d else None
        return FesMuscle(float(d["effectiveness"]), float(d["pulse_width_max"]), fatigue)
    if kind == "random":
        return RandomUser(float(d["amplitude"]), float(d["bandwidth"]), int(d.get("seed", seed)), int(d["components"]))
    if kind == PLUGIN_USER:
        return build_plugin_user(d, base_dir)
    if kind == "recorded":
        path = Path(d["file"])
        after = d.get("after_end", "refuse")
        return RecordedUser.from_csv(
            path if path.is_absolute() else base_dir / path, "hold" if after == "refuse" else after
        )
    raise ScenarioError("user.kind", f"unknown user kind {kind!r}")


def build_plugin_user(d: dict, base_dir: Path) -> User:
    """A plug-in user (:class:`smartgym.plugins.CompiledUser`): loaded, probed and compiled; any breach of the
    protocol is one ScenarioError naming it and the [user] key at fault."""
    from smartgym.families.plugin.user_loader import build_user as build_plugin
    from smartgym.plugins import PluginError

    key = "user.file" if "file" in d else ("user.module" if "module" in d else "user.class")
    try:
        return build_plugin(d, base_dir)
    except PluginError as err:
        raise ScenarioError(f"user.{err.field}" if err.field else key, str(err)) from None


@dataclass(frozen=True)
class Parts:
    """What a family's ``build`` is given besides the scenario: the true machine (what the controller knows of it
    is the family's to say), the simulated user (the truth: a family reads only what a machine would know of
    its user, e.g. a stimulator's range), the objective and the control rate (Hz)."""

    machine: RotaryMachine | ElbowMachine
    user: User
    objective: ModifiedPower
    control_rate: float


#: the scenario keys a family declares what it takes of (Family.accepts), in the order errors name them
_PART_KEYS = ("machine.kind", "user.kind", "reference.kind")


def _family(scenario: Scenario):
    """The family of ``controller.kind``, once the machine, the user and the reference are kinds it takes. A
    mismatch names the key to change: the one kind the family does not take, or, when several do not fit and
    another family takes them all, the controller."""
    from smartgym.families import families, family_of

    kind = scenario.get("controller.kind")
    family = family_of(kind)
    given = {key: scenario.get(key, "optimal" if key == "reference.kind" else None) for key in _PART_KEYS}
    wrong = [key for key in _PART_KEYS if key in family.accepts and given[key] not in family.accepts[key]]
    if not wrong:
        return family
    fitting = [k for f in families() if all(given[key] in f.accepts.get(key, (given[key],)) for key in _PART_KEYS)
               for k in f.kinds]  # fmt: skip
    if len(wrong) > 1 and fitting:
        raise ScenarioError(
            "controller.kind",
            f"is {kind!r}, but the "
            + ", ".join(f"{key} = {given[key]!r}" for key in wrong)
            + " are those of controller.kind = "
            + " or ".join(map(repr, fitting)),
            f"set controller.kind to one of {', '.join(map(repr, fitting))}, or change those kinds",
        )
    key = wrong[0]
    accepted = family.accepts[key]
    why = family.why.get(key)
    takers = [k for f in families() if given[key] in f.accepts.get(key, ()) for k in f.kinds]
    other = f"; {given[key]!r} is taken by controller.kind = " + " or ".join(map(repr, takers)) if takers else ""
    raise ScenarioError(
        key,
        f"is {given[key]!r}, but controller.kind = {kind!r} takes "
        + " or ".join(map(repr, accepted))
        + (f": {why}" if why else ""),
        f"set {key} to one of {', '.join(map(repr, accepted))}{other}",
    )


def build(scenario: Scenario) -> Plan:
    """Build the closed loop of a scenario, checking the assumptions of the controller's paper. The controller is
    its family's (:mod:`smartgym.families`): built, and its assumptions checked, by the family."""
    sim = scenario.data["simulation"]
    family = _family(scenario)
    machine = build_machine(scenario.data["machine"])
    user = build_user(scenario.data["user"], int(sim.get("seed", 0)), scenario.base_dir)
    objective = ModifiedPower(float(scenario.get("objective.rho", 1.0)))
    parts = Parts(machine, user, objective, float(sim["control_rate"]))
    try:
        controller = family.load("build")(scenario, parts)
    except DesignError as err:  # a design that breaks its paper's assumption names its key
        raise ScenarioError(err.key, err.problem) from None
    _check_time(float(sim["duration"]), float(sim["control_rate"]))
    record_every = _record_every(sim)
    _check_budget(scenario, controller, user, len(BASE_COLUMNS) + len(controller.output_columns), record_every)
    _check_plant_step(scenario, machine, user)
    if isinstance(user, RecordedUser):
        _check_recording(scenario, user)
    check = family.load("assumptions")
    assumptions = tuple(check(scenario, parts, controller)) if check is not None else ()
    noise = float(sim.get("torque_noise", 0.0))
    if noise and not family.measures_force:
        raise ScenarioError(
            "simulation.torque_noise",
            f"the {family.name} controller measures no user torque",
            "remove simulation.torque_noise",
        )
    if noise and sim["mode"] != "sampled":
        raise ScenarioError(
            "simulation.torque_noise",
            "a noisy measurement needs samples: it applies in the sampled mode only",
            "set simulation.mode = 'sampled', or torque_noise = 0",
        )
    m = scenario.data["machine"]
    safety, faults = _safety(scenario, machine, float(sim["control_rate"]))
    return Plan(
        ClosedLoop(machine, user, controller, _user_loops(family, controller, user)),
        objective,
        float(sim["duration"]),
        sim["mode"],
        float(sim["control_rate"]),
        int(sim["substeps"]),
        float(m.get("x0", 0.0)),
        float(m.get("xdot0", 0.0)),
        noise,
        int(sim.get("seed", 0)),
        record_every,
        safety,
        faults,
        assumptions,
        family,
    )


def _user_loops(family, controller, user: User):
    """The loops of the controller's family on a plug-in user (None for a built-in user: the family's own), built
    from the design's :class:`~smartgym.controllers.base.LoopRecipe`. A Python plug-in controller closes its loop
    in Python on the user's kernels (:func:`smartgym.families.plugin.user_loader.user_kernels`): no loops."""
    from smartgym.families.plugin.user_loader import PluginUser, family_loops
    from smartgym.plugins import PluginError

    if not isinstance(user, PluginUser) or getattr(controller, "run", None) is not None:
        return None
    try:
        return family_loops(controller.loop_recipe, user, family.name)
    except PluginError as err:
        raise ScenarioError("controller.kind" if err.field == "kind" else "user.class", str(err)) from None


#: the plausibility checks allow this multiple of the largest acceleration the machine can reach
PLAUSIBILITY_MARGIN = 2.0


#: the [safety] keys that act on samples (the sensors, the supervisor's checks and states, the encoder), with
#: the value that asks nothing of them (the schema's default; None: any value asks), which the continuous mode
#: therefore refuses; it takes the torque limit (a saturation) and the passivity layer (engine.safety
#: CONTINUOUS_SAFETY_KEYS)
SAMPLED_ONLY = {"velocity_limit": None, "force_range": None, "torque_rate_limit": None, "watchdog_timeout": None,
                "safe_state": "zero_torque", "brake_gain": 1.0, "reset_times": [], "start_times": [],
                "encoder_resolution": None}  # fmt: skip
#: the keys of the continuous layer, which the sampled one (a worst case per period) has no use for
CONTINUOUS_ONLY = ("tank_threshold",)


def _safety(scenario: Scenario, machine, control_rate: float) -> tuple[dict | None, tuple]:
    """The supervisor's settings from [safety], with the bounds its plausibility checks derive from the machine,
    and the [[faults]]; in the continuous mode, which has no samples, only the torque limit and the passivity
    layer (:func:`_continuous_safety`)."""
    d = scenario.data.get("safety")
    faults = tuple({"duration": math.inf, **f} for f in scenario.data.get("faults", []))
    if scenario.data["simulation"]["mode"] != "sampled":
        return _continuous_safety(d, faults), faults
    if d is not None:
        for key in ("velocity_limit", "force_range"):
            if key not in d:
                raise ScenarioError(
                    f"safety.{key}",
                    "is required in the sampled mode: the supervisor's plausibility checks are bounded by it",
                    f"give safety.{key}",
                )
        for key in CONTINUOUS_ONLY:
            if key in d:
                raise ScenarioError(
                    f"safety.{key}",
                    "belongs to the continuous mode's passivity layer; the sampled layer bounds each period's "
                    "worst-case work instead (docs/reliability.md)",
                    f"remove safety.{key}, or set simulation.mode = 'continuous'",
                )
    for i, f in enumerate(faults):
        if f["kind"] == "torque_saturation" and f["signal"] not in ("torque", "all"):
            raise ScenarioError(
                f"faults[{i}].signal", "torque_saturation acts on the actuator's torque", "use 'torque'"
            )
        if f["kind"] != "torque_saturation" and f["signal"] == "torque":
            raise ScenarioError(f"faults[{i}].signal", "the torque is the actuator's, not a sensor's", "use position, "
                                "velocity, force or all")  # fmt: skip
        if f["kind"] in ("delay", "quantization", "torque_saturation") and not f["size"] >= 0.0:
            raise ScenarioError(f"faults[{i}].size", f"must be >= 0 for {f['kind']}, got {f['size']}")
    if d is None:
        if faults:
            # without the supervisor nothing stands between a corrupted sensor and the law: a nan fault reaches
            # the plant as a nan torque
            raise ScenarioError(
                "faults",
                f"{len(faults)} injected fault(s) but no [safety] table: without the supervisor a faulty "
                "measurement reaches the actuator unchecked (a nan one as a nan torque)",
                "add a [safety] table (torque_limit, velocity_limit, force_range; docs/reliability.md), or remove "
                "the [[faults]]",
            )
        return None, faults
    s = dict(d)
    dt = 1.0 / control_rate
    m_min, passive = _inertia_and_passive_torque(machine, float(s["velocity_limit"]))
    # how far the velocity can move in one period: every torque at its bound (the machine's own included)
    s["accel_max"] = PLAUSIBILITY_MARGIN * (s["torque_limit"] + s["force_range"] + passive) / m_min
    q_x = max([f["size"] for f in faults if f["kind"] == "quantization" and f["signal"] in ("position", "all")] + [0.0])
    q_v = max([f["size"] for f in faults if f["kind"] == "quantization" and f["signal"] in ("velocity", "all")] + [0.0])
    # the trapezoid rule's error on x over a period, plus what the encoders' steps add to it
    s["position_tolerance"] = s["accel_max"] * dt * dt + 2.0 * q_x + q_v * dt
    s["accel_max"] += 2.0 * q_v / dt
    # the encoder the passivity layer books displacements with: as given, else the injected quantization's
    s.setdefault("encoder_resolution", q_x)
    # what bounds the acceleration in the passivity layer: the least inertia and every torque but the motor's
    s["inertia_min"] = m_min
    s["force_bound"] = s["force_range"] + passive
    return s, faults


def _continuous_safety(d: dict | None, faults: tuple) -> dict | None:
    """[safety] in the continuous mode: the torque limit and the passivity layer, with the layer's defaults
    filled in (so the summary shows them); a key that acts on samples, and any [[faults]], are refused."""
    for key, inert in SAMPLED_ONLY.items():
        if d is not None and key in d and (inert is None or d[key] != inert):
            raise ScenarioError(
                f"safety.{key}",
                "acts on samples (sensors and a supervisor at the control rate): the continuous mode has none, and "
                "its [safety] takes only torque_limit, passivity and tank_threshold",
                f"remove safety.{key}, or set simulation.mode = 'sampled'",
            )
    if faults:
        raise ScenarioError(
            "faults",
            "injected faults act on samples (the sensors, the actuator at the control rate): the continuous mode "
            "has none",
            "set simulation.mode = 'sampled', or remove the [[faults]]",
        )
    if d is None:
        return None
    s = {k: d[k] for k in CONTINUOUS_SAFETY_KEYS if k in d}
    if s.get("passivity", "off") == "tank":
        s.setdefault("tank_threshold", TANK_THRESHOLD_DEFAULT)
    return s


def _inertia_and_passive_torque(machine, v_max: float) -> tuple[float, float]:
    """The least inertia and the largest torque of the machine's own dynamics at speeds up to v_max: the
    Coriolis term |C| v^2 of a crank (Part I eq. 1), gravity, elasticity and damping of an elbow (eqs. 1-3)."""
    if isinstance(machine, ElbowMachine):
        passive = machine.mgl + abs(machine.k_e1) * 2.0 * math.pi + (machine.b_v + machine.b_d) * v_max
        return machine.inertia, passive
    c = 0.5 * np.abs(machine.inertia.derivative(np.linspace(0.0, 2.0 * math.pi, 256, endpoint=False)))
    return machine.inertia_bounds()[0], float(np.max(c)) * v_max * v_max


def _record_every(sim: dict) -> int:
    """Control periods per recorded sample: control_rate / output_rate, a whole number that divides the run."""
    rate, out = float(sim["control_rate"]), float(sim.get("output_rate", sim["control_rate"]))
    every = rate / out
    if out > rate or abs(every - round(every)) > 1e-9 * every:
        raise ScenarioError(
            "simulation.output_rate",
            f"must divide control_rate = {rate:g} Hz (a whole number of control periods per sample), got {out:g} Hz",
            f"use e.g. {rate / max(1, math.ceil(every)):g} Hz",
        )
    periods = round(float(sim["duration"]) * rate)
    if periods % round(every):
        raise ScenarioError(
            "simulation.output_rate",
            f"the duration is not a whole number of output periods (1/{out:g} s)",
            "choose a duration that is",
        )
    return int(round(every))


#: the most memory a run may allocate for what grows with the input (the record, its decimation buffer, the torque
#: noise, a delay fault's buffer, a recording, the extremum search's log): 4 GiB, about 3.5 h recorded at 1 kHz
#: and 40 columns, so that a duration, a rate or a size off by orders of magnitude is refused rather than a
#: MemoryError
MAX_RECORD_BYTES = 2**32
#: the most RK4 steps of the plant a run may take, control periods x substeps (an 8 h session at 1 kHz is
#: 2.9e7): measured 0.7-2 us a step on top of the controller's update (2-14 us a control period, Part II the
#: slowest), 1e8 steps are one to a few minutes; beyond, a substeps or a rate off by orders of magnitude would
#: seem to hang, so it is refused
MAX_INTEGRATION_STEPS = 10**8


def _check_time(duration: float, rate: float) -> None:
    """The engine records one row per control period: the duration must hold a whole number of them (as the
    engine demands). What that costs is :func:`_check_budget`'s."""
    rows = duration * rate
    if not math.isfinite(rows) or rows > 2**62:
        raise ScenarioError(
            "simulation.duration",
            f"{duration:g} s at {rate:g} Hz are {rows:.3g} control periods, more than the "
            f"{MAX_INTEGRATION_STEPS:.3g} integration steps a run may take",
            "shorten simulation.duration or lower simulation.control_rate",
        )
    n = int(round(rows))
    if n < 1 or not math.isclose(n * (1.0 / rate), duration, rel_tol=1e-9, abs_tol=1e-12):
        raise ScenarioError(
            "simulation.duration",
            f"must be a positive whole number of control periods (1/{rate:g} s), got {duration:g} s",
            f"give e.g. {max(n, 1) / rate:g} s, or another simulation.control_rate",
        )


def _gib(n_bytes: float) -> str:
    return f"{n_bytes / 2**30:.3g} GiB"


def _check_budget(scenario: Scenario, controller, user: User, columns: int, every: int) -> None:
    """The run's time and memory, known before it starts, within :data:`MAX_INTEGRATION_STEPS` and
    :data:`MAX_RECORD_BYTES`: the plant's RK4 steps (control periods x substeps, in both modes), and the arrays
    the engine allocates (engine.simulator.run, engine.safety.make_io): the record of one row per output sample
    (``simulation.output_rate``) and, when decimated, a full-rate buffer of at most DECIMATION_CHUNK rows; the
    torque noise, one value per control period; a delay fault's buffer, 3 values per period of delay; the
    recording, 2 values per row; the extremum search's log, 2 values per experiment."""
    from smartgym.engine.simulator import DECIMATION_CHUNK

    sim = scenario.data["simulation"]
    duration, rate, substeps = float(sim["duration"]), float(sim["control_rate"]), int(sim["substeps"])
    n_steps = int(round(duration * rate))
    steps = n_steps * substeps
    if steps > MAX_INTEGRATION_STEPS:
        key, fix = (
            ("simulation.substeps", "give fewer substeps (0.5 ms steps or finer rarely need more than a few)")
            if substeps > 1
            else ("simulation.duration", "shorten simulation.duration or lower simulation.control_rate")
        )
        raise ScenarioError(
            key,
            f"{n_steps:.3g} control periods x {substeps:g} substeps are {steps:.3g} integration steps, more than "
            f"the {MAX_INTEGRATION_STEPS:.3g} a run may take",
            fix,
        )
    # (bytes, key, what, fix) of every array that grows with the input
    items = [
        (
            (n_steps // every + 1) * columns * 8.0,
            "simulation.duration",
            f"the record ({n_steps // every + 1:.3g} rows of {columns} columns at {rate / every:g} Hz)",
            "shorten simulation.duration, or record less often (simulation.output_rate)",
        )
    ]
    if every > 1:
        items.append(((min(DECIMATION_CHUNK, n_steps) + 1) * columns * 8.0, "simulation.output_rate", "", ""))
    if float(sim.get("torque_noise", 0.0)) and sim["mode"] == "sampled":
        items.append(((n_steps + 1) * 8.0, "simulation.torque_noise", "the torque noise (one value per period)",
                      "shorten simulation.duration or lower simulation.control_rate"))  # fmt: skip
    for i, f in enumerate(scenario.data.get("faults", [])):
        if f["kind"] != "delay":
            continue
        size = float(f["size"])
        if size > duration:
            raise ScenarioError(
                f"faults[{i}].size",
                f"a delay of {size:g} s is longer than the run ({duration:g} s): no delayed sample would arrive",
                "give a delay shorter than simulation.duration (a sensor that never delivers is a dropout fault)",
            )
        n_delay = math.ceil(size * rate) + 2
        items.append((3.0 * n_delay * 8.0, f"faults[{i}].size", f"the buffer of a {size:g} s delay",
                      "give a shorter delay"))  # fmt: skip
    if isinstance(user, RecordedUser):
        items.append((2.0 * len(user.t) * 8.0, "user.file", f"the recording ({len(user.t)} rows)",
                      "give a shorter recording"))  # fmt: skip
    items += controller.memory_items()
    total = sum(b for b, *_ in items)
    if total > MAX_RECORD_BYTES:
        size, key, what, fix = max(items, key=lambda item: item[0])
        raise ScenarioError(
            key,
            f"the run would allocate {_gib(total)}, {what} {_gib(size)} of it, more than the "
            f"{_gib(MAX_RECORD_BYTES)} a run may",
            fix,
        )


def _least_inertia(machine) -> float:
    return machine.inertia if isinstance(machine, ElbowMachine) else machine.inertia_bounds()[0]


def _plant_rates(scenario: Scenario, machine, user: User) -> list[tuple[str, float, str]]:
    """The fastest rates (1/s) of the plant's own dynamics, each with its key and what it is: a damping d over
    the least inertia M (d / M: the decay rate of M v' = -d v), a stiffness k (sqrt(k / M): the frequency of
    M x'' = -k x), and the angular frequency 2 pi f of a force that varies in time. The damping of a Hill user
    is its slope b(x) (Part I eq. 4), or a b at rest for tau = b exp(-a v) (Kapadia et al. eq. 2), times the
    largest effort factor."""
    m = _least_inertia(machine)
    u = scenario.data["user"]
    out: list[tuple[str, float, str]] = []
    effort = u.get("effort")
    e_max = 1.0
    if effort is not None:
        if effort["kind"] == "step":
            e_max = max(1.0, float(effort["factor"]))
        elif effort["kind"] == "fluctuating":
            e_max = 1.0 + float(effort["amplitude"])
            f = float(np.max(Effort(**effort).tail()[: int(effort["components"])]))
            out.append(("user.effort.bandwidth", 2.0 * math.pi * f, f"the effort's fluctuation at {f:.4g} Hz"))
    if u["kind"] == "damper":
        out.append(("user.c", float(u["c"]) / m, f"the damping c / M_min = {u['c']:.4g} / {m:.4g}"))
    elif u["kind"] == "hill":
        b = float(np.max(PeriodicFunction.from_spec(u["b"])(np.linspace(0.0, 2 * math.pi, 1024, endpoint=False))))
        out.append(("user.b", e_max * b / m, f"the Hill slope max b(x) / M_min = {e_max * b:.4g} / {m:.4g}"))
    elif u["kind"] == "exponential":
        ab = e_max * float(u["a"]) * float(u["b"])
        out.append(("user.b", ab / m, f"the slope a b / M_min = {ab:.4g} / {m:.4g} at rest"))
    elif u["kind"] == PLUGIN_USER:
        # the engine cannot know a plug-in's dynamics: the rates it declares (smartgym.plugins.CompiledUser.rates)
        rates = user.rates()
        if rates["damping"] > 0.0:
            d = rates["damping"]
            out.append(("user.class", d / m, f"the damping its rates() declare / M_min = {d:.4g} / {m:.4g}"))
        if rates["bandwidth_hz"] > 0.0:
            f = rates["bandwidth_hz"]
            out.append(("user.class", 2.0 * math.pi * f, f"the bandwidth its rates() declare, {f:.4g} Hz"))
    elif u["kind"] == "random":
        n = int(u["components"])
        f = float(np.max(user.pack()[7 : 7 + n]))  # the frequencies, after head, amplitude and count
        out.append(("user.bandwidth", 2.0 * math.pi * f, f"the random force's component at {f:.4g} Hz"))
    if isinstance(machine, ElbowMachine):
        damping = machine.b_v + machine.b_d
        key = "machine.b_v" if machine.b_v >= machine.b_d else "machine.b_d"
        out.append((key, damping / m, f"the damping (b_v + b_d) / J = {damping:.4g} / {m:.4g}"))
        out.append(("machine.k_e1", math.sqrt(abs(machine.k_e1) / m), "the stiffness sqrt(|k_e1| / J)"))
        out.append(("machine.mgl", math.sqrt(machine.mgl / m), "gravity's stiffness sqrt(mgl / J)"))
    return out


#: how far (in steps) a recording's row may lie from the integration grid and still count as on it
GRID_TOLERANCE = 1e-6


def _off_grid(times: np.ndarray, step: float) -> np.ndarray:
    """The entries of ``times`` that do not lie on the grid of multiples of ``step``."""
    n = times / step
    return np.abs(n - np.round(n)) > GRID_TOLERANCE * np.maximum(1.0, 1e-9 * np.abs(n))


def _check_recording(scenario: Scenario, user: RecordedUser) -> None:
    """A recording covers the run, from t = 0 to its end, or says what follows it (user.after_end); and its
    kinks, the rows' times, fall on the plant's step grid. RK4 integrates a force that is linear over each step
    exactly in time (its stages at t, t + h/2, t + h); a kink inside a step breaks its order: measured, a 1 kHz
    recording whose rows lie mid-step integrates with a ledger residual 86 times that of the same rows on the
    grid (docs/reliability.md)."""
    sim = scenario.data["simulation"]
    duration, rate, substeps = float(sim["duration"]), float(sim["control_rate"]), int(sim["substeps"])
    after = scenario.get("user.after_end", "refuse")
    name = Path(user.source).name
    if user.t[0] > 0.0:
        raise ScenarioError(
            "user.file",
            f"{name} starts at t = {user.t[0]:.9g} s, after the run's start: the force before it is unknown",
            "shift its times so that the first row is at t = 0 (or before)",
        )
    if user.t[-1] < duration and after == "refuse":
        raise ScenarioError(
            "user.file",
            f"{name} ends at t = {user.t[-1]:.9g} s, before the run's end at {duration:.9g} s",
            "give a recording of the whole run, or say what follows its end: user.after_end = 'hold', 'zero' or "
            "'repeat'",
        )
    t, _ = user.knots()
    times = np.asarray(t)
    if after == "repeat" and times[-1] < duration:
        times = np.append(times, times[-1] - times[0])  # the period: the repeated rows then lie on the grid too
    else:
        times = times[(times > 0.0) & (times < duration)]
    bad = _off_grid(times, 1.0 / (rate * substeps))
    if not bad.any():
        return
    first = float(times[np.argmax(bad)])
    fits = [s for s in range(substeps + 1, 65) if not _off_grid(times, 1.0 / (rate * s)).any()]
    fix = (
        f"use simulation.substeps = {fits[0]} (a step of {1.0 / (rate * fits[0]):.4g} s), or resample the recording"
        if fits
        else f"resample the recording onto multiples of the integration step {1.0 / (rate * substeps):.4g} s"
    )
    raise ScenarioError(
        "user.file",
        f"{name} has a row at t = {first:.9g} s, inside an integration step of {1.0 / (rate * substeps):.4g} s: RK4 "
        "cannot resolve the force's kink there",
        fix,
    )


def _check_plant_step(scenario: Scenario, machine, user: User) -> None:
    """Every rate of the plant's own dynamics (:func:`_plant_rates`) times the RK4 step of the plant,
    1 / (control_rate substeps) in both modes, is at most :data:`MAX_RATE_STEP`, the rule of the PVFC coupling
    (``families.velocity_field.scenario.check_step``): beyond, the step neither resolves the motion nor keeps
    the energy ledger (RK4 is unstable from about 2.8 for a damping, 2.83 for a stiffness)."""
    sim = scenario.data["simulation"]
    rate, substeps = float(sim["control_rate"]), int(sim["substeps"])
    step = 1.0 / (rate * substeps)
    for key, r, what in _plant_rates(scenario, machine, user):
        if not math.isfinite(r * step):
            raise ScenarioError(key, f"{what} overflows", "give a value of a moderate size")
        if r * step > MAX_RATE_STEP:
            need = math.ceil(r / (MAX_RATE_STEP * rate))
            raise ScenarioError(
                key,
                f"{what} is a rate of {r:.4g} 1/s, too fast for the integration step of {step:.3g} s "
                f"(rate x step = {r * step:.3g} > {MAX_RATE_STEP})",
                f"use simulation.substeps >= {need} (or a higher control_rate), or a smaller value",
            )


#: largest (fastest controller rate) x (integration step) accepted; RK4 is accurate well inside its
#: stability limit of about 2.8, and the energy ledger needs that accuracy
MAX_RATE_STEP = 0.5
