"""Hypothesis strategies that draw whole scenarios: the machine, the user (a Hill surface, or an adversary who
pushes, pulls, brakes or oscillates), the controller's gains and the control rate, for every controller.

Each strategy edits a deep copy of a built-in scenario's data and returns the dict, for ``parse_scenario`` and
``smartgym.simulate``, so that every draw goes through the loader's checks as a user's file would. The draws stay
inside the region the loader accepts: where a condition depends on other draws, it is computed here from the
drawn values (``smartgym.build``, the designs' checks in ``smartgym.controllers``):

- Part I and Part II, the PVFC coupling's rate: ``4 gamma Ebar / rate <= MAX_RATE_STEP`` (``build._check_step``),
  with Ebar = (1 + energy_margin) max 1/2 M V_d^2, or a given energy above that maximum (Part I eqs. 13-14);
- Part II, Theorem 1's band: ``v_low < v_high < (a_min - f_min)/b_max`` (Part II Theorem 1), V_d there;
- RISE, eq. 21: ``beta > zeta1 + zeta2 = J D (omega^2 max|g'| + omega^3 max|g''|)`` for the drawn inertia J and
  the largest set-point step D (``RiseController.theorem1``, docs/rise.md), or ``gain_condition = "report"``;
- ICL, eq. 43: ``k2 > 1/(2 b_m,min k_m)`` for the drawn muscle's least effectiveness, a window of a whole number
  of control periods shorter than half a curl, and a stack interval of at least one period (``icl.design``).

A draw the loader refuses anyway is the caller's to count and reject (``hypothesis.assume``). The continuous mode
is ``mode="continuous"`` (``[safety]`` then holds only the passivity layer, when asked for; the PVFC rate is then
checked against the integration step).
"""

from __future__ import annotations

import copy
import math
from functools import cache

import numpy as np
from hypothesis import strategies as st

from smartgym.build import MAX_RATE_STEP
from smartgym.circle import PeriodicFunction
from smartgym.families.rise.design import ConstantSetpoint
from smartgym.scenarios import builtin_path, load_scenario

#: the supervisor of the drawn runs and of tests/test_safety.py, per built-in: limits above what a run needs,
#: a sensor range that covers every drawn user, and a 5 ms watchdog
SAFETY = {
    "crank-part1": dict(torque_limit=30.0, velocity_limit=30.0, force_range=60.0),
    "crank-part2": dict(torque_limit=30.0, velocity_limit=30.0, force_range=60.0),
    "kapadia-sec6": dict(torque_limit=60.0, velocity_limit=60.0, force_range=40.0),
    "elbow-icl": dict(torque_limit=10.0, velocity_limit=6.0, force_range=20.0),
}
WATCHDOG = 0.005
RATES = (2000.0, 1000.0, 500.0, 200.0)
#: the strongest adversary, as a fraction of the sensor's range (the layer's acceleration bound assumes the
#: user stays within it: docs/reliability.md, "Assumptions")
USER_SHARE = 0.95
GRID = np.linspace(0.0, 2.0 * math.pi, 1024, endpoint=False)  # as VelocityFieldController.design's grid


@cache
def _builtin(name: str) -> dict:
    return load_scenario(builtin_path(name)).data


def base(name: str) -> dict:
    """A deep copy of a built-in's normalized data, to edit."""
    return copy.deepcopy(_builtin(name))


def log_uniform(lo: float, hi: float):
    """A float whose logarithm is uniform on [log lo, log hi] (gains spanning decades)."""
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


def fraction(lo: float = 0.0, hi: float = 1.0):
    return st.floats(lo, hi)


# -- the simulation -----------------------------------------------------------------------------------------
def apply_simulation(d: dict, name: str, rate: float, duration: float, mode: str, passivity: str) -> None:
    """Sampled (or continuous) at ``rate``, the plant integrated at 0.5 ms or finer (its energy error, which the
    tests allow, stays small), no record decimation; in the sampled mode the supervisor with the passivity
    layer ``passivity`` ("tank" or "off"); in the continuous mode that layer alone."""
    duration = round(duration * rate) / rate  # a whole number of control periods (build._check_time)
    d["simulation"].update(mode=mode, duration=duration, control_rate=rate, substeps=int(math.ceil(2000.0 / rate)))
    d["simulation"].pop("output_rate", None)
    d.pop("safety", None)
    d["faults"] = []
    if mode == "sampled":
        d["safety"] = dict(SAFETY[name], watchdog_timeout=WATCHDOG, passivity=passivity)
    elif passivity == "tank":
        d["safety"] = {"torque_limit": SAFETY[name]["torque_limit"], "passivity": "tank"}  # engine.safety.tank_torque


def _step(d: dict) -> float:
    """The step the PVFC coupling's rate is checked against (build._check_step)."""
    s = d["simulation"]
    return 1.0 / (s["control_rate"] * (s["substeps"] if s["mode"] == "continuous" else 1))


# -- machines -----------------------------------------------------------------------------------------------
@st.composite
def crank_inertia(draw) -> dict:
    """M(x) = m0 (1 + sum of up to two harmonics), positive: the harmonics' amplitudes sum to at most 0.8 m0
    (the schema wants min M > 0; the built-in's 0.08 + 0.03 of 0.5 is 0.22 m0)."""
    m0 = draw(st.floats(0.2, 2.0))
    n = draw(st.integers(0, 2))
    coef = [draw(st.floats(-1.0, 1.0)) for _ in range(2 * n)]
    scale = draw(fraction(0.0, 0.8)) / max(1.0, sum(abs(c) for c in coef))
    cos = [m0] + [m0 * scale * c for c in coef[:n]]
    sin = [m0 * scale * c for c in coef[n:]]
    return {"cos": cos, "sin": sin}


def crank_machine(inertia: dict, x0: float, xdot0: float) -> dict:
    return {"kind": "rotary", "inertia": inertia, "x0": x0, "xdot0": xdot0}


# -- users --------------------------------------------------------------------------------------------------
@st.composite
def hill_surface(draw) -> dict:
    """An affine Hill surface a(x) - b(x) xd (Part I eq. 4): a of 5-30 N m with up to 50% of harmonics (at most
    45 N m, within the cranks' 60 N m sensor), b of 1.5-6 N m s/rad with up to 30%: V* = a/2b stays below
    about 21 rad/s, under the 30 rad/s velocity limit."""
    a0 = draw(st.floats(5.0, 30.0))
    ha = [draw(st.floats(-1.0, 1.0)) for _ in range(3)]
    sa = draw(fraction(0.0, 0.5)) * a0 / max(1.0, sum(map(abs, ha)))
    b0 = draw(st.floats(1.5, 6.0))
    hb = draw(st.floats(-0.3, 0.3))
    return {
        "kind": "hill",
        "a": {"cos": [a0, sa * ha[0], sa * ha[1]], "sin": [sa * ha[2]]},
        "b": {"cos": [b0, hb * b0]},
    }


def efforts():
    """How a Hill user's force changes: none, a person wandering about a constant effort (Part II Sec. V), a step
    (motivation, fatigue) or a decay."""
    return st.one_of(
        st.none(),
        st.fixed_dictionaries(
            {
                "kind": st.just("fluctuating"),
                "amplitude": st.floats(0.0, 0.1),
                "bandwidth": st.floats(0.01, 1.0),
                "seed": st.integers(0, 10**6),
            }
        ),
        st.fixed_dictionaries({"kind": st.just("step"), "at": st.floats(0.0, 4.0), "factor": st.floats(0.5, 1.0)}),
        st.fixed_dictionaries(
            {
                "kind": st.just("decay"),
                "rate": st.floats(0.0, 2.0),
                "floor": st.floats(0.3, 1.0),
                "start": st.floats(0.0, 3.0),
            }
        ),
    )


def with_effort(user: dict, effort: dict | None) -> dict:
    return user if effort is None else dict(user, effort=effort)


def sine_user(amplitude: float, frequency: float, seed: int) -> dict:
    """A user who oscillates at ``frequency`` Hz: a random user of one component, ``amplitude sin(2 pi f t +
    phi)``, whose frequency is ``bandwidth (u + 1e-3)`` for the first uniform draw u of its seed
    (users.RandomUser); so the bandwidth that gives f is f / (u + 1e-3). The phase is the seed's."""
    u = float(np.random.default_rng(seed).uniform(0.0, 1.0))
    return {"kind": "random", "amplitude": amplitude, "bandwidth": frequency / (u + 1e-3), "components": 1,
            "seed": seed}  # fmt: skip


def adversaries(force_range: float, speed: float):
    """Bounded users outside any Hill surface (Part I eq. 7 must hold for any user force): random forces that push
    and pull, up to 30 Hz; brakes (dampers); and oscillations at one frequency up to 30 Hz, which target() can
    steer towards the worst. Their force stays within the sensor's range: a brake's at the ``speed`` the
    controller commands at most (beyond the range, the supervisor faults, docs/reliability.md)."""
    top = USER_SHARE * force_range
    return st.one_of(
        st.fixed_dictionaries(
            {
                "kind": st.just("random"),
                "amplitude": st.floats(0.5, top),
                "bandwidth": st.floats(0.1, 30.0),
                "components": st.integers(2, 16),
                "seed": st.integers(0, 10**6),
            }
        ),
        st.fixed_dictionaries({"kind": st.just("damper"), "c": st.floats(0.0, min(20.0, top / speed))}),
        st.builds(sine_user, st.floats(0.5, top), st.floats(0.1, 30.0), st.integers(0, 10**6)),
    )


@st.composite
def crank_run(draw, name: str, mode: str, passivity: str):
    """(scenario, rate, inertia, Hill surface) of a drawn crank run of built-in ``name``: the rate and a short
    duration (:func:`apply_simulation`), the crank's inertia and initial state, and a Hill surface."""
    d = base(name)
    rate = draw(st.sampled_from(RATES))
    apply_simulation(d, name, rate, draw(st.sampled_from([2.0, 3.0, 4.0])), mode, passivity)
    inertia = draw(crank_inertia())
    d["machine"] = crank_machine(inertia, draw(st.floats(0.0, 2 * math.pi)), draw(st.floats(0.0, 3.0)))
    return d, rate, inertia, draw(hill_surface())


def _values(spec) -> np.ndarray:
    return PeriodicFunction.from_spec(spec)(GRID)


# -- Part I -------------------------------------------------------------------------------------------------
@st.composite
def part1(
    draw, mode: str = "sampled", passivity: str = "tank", kinds=("pvfc", "dynamic_damping"), gamma_share=(0.0, 1.0)
) -> dict:
    """Part I (crank-part1): the crank, a Hill surface (the user's, or, for an adversary, the one the controller
    assumes), and the velocity field controller's gains: kind (PVFC or dynamic damping), flywheel inertia M2,
    the energy Ebar (given, or chosen with a drawn margin), gamma within the rate's bound, rho, flywheel_v0."""
    d, rate, inertia, hill = draw(crank_run("crank-part1", mode, passivity))
    rho = draw(st.floats(0.5, 2.0))
    v = rho / (rho + 1.0) * _values(hill["a"]) / _values(hill["b"])  # V* (Part I eq. 6)
    user = draw(st.one_of(st.just(None), adversaries(SAFETY["crank-part1"]["force_range"], float(v.max()))))
    d["objective"] = {"rho": rho}
    d["reference"] = {"kind": "optimal"}
    c = {"kind": draw(st.sampled_from(kinds)), "flywheel_inertia": draw(log_uniform(0.1, 5.0))}
    # Ebar above max 1/2 M V*^2 (Part I eqs. 13-14)
    kinetic = float(np.max(0.5 * _values(inertia) * v * v))
    margin = draw(st.floats(0.05, 2.0))
    if draw(st.booleans()):
        c["energy"] = (1.0 + margin) * kinetic
    else:
        c["energy_margin"] = margin
    energy = (1.0 + margin) * kinetic
    if draw(st.booleans()):
        c["flywheel_v0"] = draw(st.floats(-5.0, 5.0))
    c["gamma"] = draw(fraction(*gamma_share)) * min(20.0, 0.99 * MAX_RATE_STEP / (4.0 * energy * _step(d)))
    if user is None:
        d["user"] = with_effort(hill, draw(efforts()))
    else:
        d["user"] = user
        c["hill"] = {"kind": "hill", "a": hill["a"], "b": hill["b"]}  # the surface the design assumes
    d["controller"] = c
    return d


# -- Part II ------------------------------------------------------------------------------------------------
@st.composite
def part2(draw, mode: str = "sampled", passivity: str = "tank") -> dict:
    """Part II (crank-part2): the crank; a Hill surface, which sets the projection's bounds (Assumption 1,
    drawn around it) and is the user's unless an adversary is drawn; and the self-optimizing controller's
    gains: M2, Ebar (or its margin), gamma within the rate's bound, the bounds a_min, b_min, b_max (f_min), the
    observer rate, forgetting and adaptation gain, the training levels inside Theorem 1's band, turns and filter
    rate, the supervisor's rule, threshold, gamma1, seed, spline and dwell, and a small basis."""
    d, rate, inertia, hill = draw(crank_run("crank-part2", mode, passivity))
    a, b = _values(hill["a"]), _values(hill["b"])
    bounds = {"a_min": float(a.min()) * draw(fraction(0.5, 1.0)), "b_min": float(b.min()) * draw(fraction(0.5, 0.99))}
    bounds["b_max"] = max(float(b.max()), bounds["b_min"]) * draw(fraction(1.01, 1.5))
    f_min = 0.05 * bounds["a_min"]
    if draw(st.booleans()):
        f_min = bounds["f_min"] = bounds["a_min"] * draw(fraction(0.01, 0.5))
    band = (bounds["a_min"] - f_min) / bounds["b_max"]  # Theorem 1: V_d below it
    user = draw(st.one_of(st.just(None), adversaries(SAFETY["crank-part2"]["force_range"], band)))
    d["user"] = with_effort(hill, draw(efforts())) if user is None else user
    d["objective"] = {"rho": draw(st.floats(0.5, 2.0))}
    v_high = band * draw(fraction(0.3, 0.97))
    training = {"v_high": v_high, "v_low": v_high * draw(fraction(0.2, 0.9)), "turns": draw(st.floats(0.5, 5.0)),
                "filter_rate": draw(st.floats(1.0, 20.0))}  # fmt: skip
    kind = draw(st.sampled_from(["fourier", "bspline"]))
    basis = {"kind": kind, "size": draw(st.integers(1, 5) if kind == "fourier" else st.integers(4, 6))}
    adaptation = {"observer_rate": draw(log_uniform(2.0, 100.0)), "forgetting": draw(log_uniform(1e-3, 1.0)),
                  "gain": draw(log_uniform(0.01, 10.0))}  # fmt: skip
    supervisor = {"rule": draw(st.sampled_from(["stochastic", "deterministic"])),
                  "threshold": draw(log_uniform(0.01, 5.0)), "gamma1": draw(st.floats(0.1, 2.0)),
                  "seed": draw(st.integers(0, 10**6)), "spline_time": draw(st.floats(0.0, 2.0)),
                  "dwell_turns": draw(st.floats(0.5, 5.0))}  # fmt: skip
    c = {"kind": "self_optimizing", "flywheel_inertia": draw(log_uniform(0.1, 5.0)), "basis": basis,
         "bounds": bounds, "adaptation": adaptation, "training": training, "supervisor": supervisor}  # fmt: skip
    # Ebar above max 1/2 M V^2 over Theorem 1's band (SelfOptimizingController.design)
    kinetic = 0.5 * float(_values(inertia).max()) * band * band
    margin = draw(st.floats(0.05, 2.0))
    if draw(st.booleans()):
        c["energy"] = (1.0 + margin) * kinetic
    else:
        c["energy_margin"] = margin
    c["gamma"] = draw(fraction()) * min(20.0, 0.99 * MAX_RATE_STEP / (4.0 * (1.0 + margin) * kinetic * _step(d)))
    d["controller"] = c
    return d


# -- RISE ---------------------------------------------------------------------------------------------------
_U = np.linspace(0.0, 40.0, 400001)
#: max |g'| and max |g''| of g(u) = u^3 exp(-u)/6, the four-lag filter's impulse response (docs/rise.md), on a
#: grid: at most the closed forms rise_kernels.smoothing_derivative_bounds gives the loader (1e-9 relative below
#: them), so that a beta drawn 1% above this bound is above the loader's
G1 = float(np.max(np.abs((0.5 * _U**2 - _U**3 / 6.0) * np.exp(-_U))))
G2 = float(np.max(np.abs((_U - _U**2 + _U**3 / 6.0) * np.exp(-_U))))


def rise_beta_bound(inertia: float, step: float, smoothing: float) -> float:
    """zeta1 + zeta2 of eq. 21 for J <= inertia and set-point steps up to ``step`` through the four lags of time
    constant ``smoothing`` (docs/rise.md: ``N_d = -J qd_d''``, so D omega^2 max|g'| and D omega^3 max|g''|,
    times J)."""
    w = 1.0 / smoothing
    return inertia * step * (w**2 * G1 + w**3 * G2)


@st.composite
def rise(draw, mode: str = "sampled", passivity: str = "tank") -> dict:
    """RISE (kapadia-sec6): the machine's inertia J and initial speed; the user an exponential Hill surface
    b exp(-a qd) (its Theorem 2's cooperative user) or an adversary; the gains ks and beta (above eq. 21's bound
    for the drawn J and the search's steps, or any beta with gain_condition = "report"); and the reference: the
    online extremum search's bracket, settle and average times, tolerance, smoothing and evaluations, or a
    constant set-point."""
    d = base("kapadia-sec6")
    rate = draw(st.sampled_from(RATES))
    apply_simulation(d, "kapadia-sec6", rate, draw(st.sampled_from([2.0, 3.0, 4.0])), mode, passivity)
    inertia = draw(st.floats(0.2, 3.0))
    xdot0 = draw(st.floats(0.0, 3.0))
    d["machine"] = {"kind": "constant_inertia", "inertia": inertia, "x0": 0.0, "xdot0": xdot0}
    smoothing = draw(log_uniform(0.3, 3.0))
    if draw(st.integers(0, 4)):  # mostly the paper's online search
        lo = draw(st.floats(0.5, 5.0))
        hi = lo + draw(st.floats(1.0, 25.0))
        d["reference"] = {"kind": "extremum_search", "method": "brent", "bracket": [lo, hi],
                          "settle_time": draw(st.floats(0.1, 1.5)), "average_time": draw(st.floats(0.1, 1.0)),
                          "tolerance": draw(log_uniform(0.01, 1.0)), "smoothing": smoothing,
                          "max_evaluations": draw(st.integers(1, 30))}  # fmt: skip
        step, speed = max(abs(hi - xdot0), abs(lo - xdot0), hi - lo), max(hi, xdot0)
    else:
        value = draw(st.floats(0.5, 20.0))
        d["reference"] = {"kind": "constant", "value": value}
        step, speed = abs(value - xdot0), max(value, xdot0)
        smoothing = ConstantSetpoint(value).smoothing  # a constant set-point's filter is not a scenario key
    top = USER_SHARE * SAFETY["kapadia-sec6"]["force_range"]
    hill = {"kind": "exponential", "a": draw(st.floats(0.03, 0.5)), "b": draw(st.floats(2.0, top))}
    user = draw(st.one_of(st.just(None), adversaries(SAFETY["kapadia-sec6"]["force_range"], speed)))
    d["user"] = with_effort(hill, draw(efforts())) if user is None else user
    d["objective"] = {"rho": draw(st.floats(0.5, 2.0))}
    c = {"kind": "rise", "ks": draw(log_uniform(0.5, 30.0))}
    if draw(st.integers(0, 3)):  # mostly within Theorem 1
        c["gain_condition"] = "refuse"
        c["beta"] = max(rise_beta_bound(inertia, step, smoothing) * draw(fraction(1.01, 3.0)), 1e-3)
    else:
        c["gain_condition"] = "report"
        c["beta"] = draw(log_uniform(0.1, 50.0))
    d["controller"] = c
    return d


# -- ICL ----------------------------------------------------------------------------------------------------
PAPER_GAMMA_MOTOR = (210.0, 5.0, 0.05, 0.01, 2.0)  # Allen et al. Sec. V (NOTES.md)
PAPER_GAMMA_FES = (95.0, 20.0, 0.05, 0.05, 15.0)


@st.composite
def icl(draw, mode: str = "sampled", passivity: str = "tank") -> dict:
    """ICL (elbow-icl): the elbow's J, mgl, theta0, k_e1, k_e2, b_v, b_d, motor gain and initial state; the
    muscle's effectiveness, stimulator range and fatigue (its torque within the sensor's range); the curl's
    offset, amplitude and period (the run covers flexion and at least a part of the motor's extension); and the
    gains k1, k2 (above eq. 43's bound for the drawn muscle), k3, k4, k_m, alpha, Gamma_e and Gamma_m (the
    paper's within a decade), the initial estimates, the eigenvalue threshold, the window, the stacks' size and
    interval."""
    d = base("elbow-icl")
    rate = draw(st.sampled_from(RATES[:3]))  # the built-in's motor is lost below 500 Hz (docs/reliability.md)
    period = draw(st.floats(2.0, 8.0))
    duration = min(6.0, period * draw(fraction(0.7, 1.25)))
    apply_simulation(d, "elbow-icl", rate, duration, mode, passivity)
    offset = draw(st.floats(0.1, 0.6))
    d["reference"] = {"kind": "trajectory", "offset": offset, "amplitude": draw(st.floats(0.2, 0.8)), "period": period}
    d["machine"] = {"kind": "elbow", "inertia": draw(st.floats(0.03, 0.3)), "mgl": draw(st.floats(0.0, 5.0)),
                    "theta0": 0.5 * math.pi + draw(st.floats(-0.3, 0.3)), "k_e1": draw(st.floats(-0.5, 2.0)),
                    "k_e2": draw(st.floats(0.5, 2.0)), "b_v": draw(st.floats(0.0, 1.0)),
                    "b_d": draw(st.floats(0.0, 0.5)), "motor_gain": draw(st.floats(0.5, 2.0)),
                    "x0": offset + draw(st.floats(-0.1, 0.1)), "xdot0": draw(st.floats(-0.3, 0.3))}  # fmt: skip
    effectiveness = draw(st.floats(0.01, 0.08))
    top = USER_SHARE * SAFETY["elbow-icl"]["force_range"]
    muscle = {"kind": "fes_muscle", "effectiveness": effectiveness,
              "pulse_width_max": draw(st.floats(100.0, min(400.0, top / effectiveness)))}  # fmt: skip
    floor = 1.0
    if draw(st.booleans()):
        floor = draw(st.floats(0.3, 1.0))
        muscle["fatigue"] = {"kind": "decay", "rate": draw(st.floats(0.0, 2.0)), "floor": floor,
                             "start": draw(st.floats(0.0, 3.0))}  # fmt: skip
    d["user"] = muscle
    k_m = draw(st.floats(5.0, 40.0))
    # eq. 43: k2 > 1/(2 b_m k_m) for the least effectiveness, at most effectiveness * floor
    need = 1.0 / (2.0 * effectiveness * floor * k_m)
    n_window = max(1, int(draw(fraction(0.05, min(0.5, 0.45 * period))) * rate))
    n_stack = max(1, int(draw(fraction(1.0 / rate, 0.05)) * rate))
    d["controller"] = {
        "kind": "icl_switched", "k1": draw(st.floats(1.0, 40.0)), "k2": need * draw(log_uniform(1.05, 100.0)),
        "k3": draw(st.floats(0.5, 10.0)), "k4": draw(st.floats(0.5, 20.0)), "k_m": k_m,
        "alpha": draw(st.floats(0.55, 5.0)),
        "gamma_motor": [g * draw(log_uniform(0.1, 3.0)) for g in PAPER_GAMMA_MOTOR],
        "gamma_fes": [g * draw(log_uniform(0.1, 3.0)) for g in PAPER_GAMMA_FES],
        "theta_motor0": [draw(st.floats(-1.0, 3.0)) for _ in range(5)],
        "theta_fes0": [draw(st.floats(-1.0, 3.0)) for _ in range(5)],
        "eigen_threshold": draw(log_uniform(1e-3, 0.1)), "window": n_window / rate,
        "stack_size": draw(st.integers(5, 40)), "stack_interval": n_stack / rate, "gain_condition": "refuse",
    }  # fmt: skip
    return d


def builtin(name: str, rate: float, duration: float, user: dict | None = None, passivity: str = "tank") -> dict:
    """A built-in's machine, user and gains, sampled at ``rate`` with the supervisor (for explicit examples)."""
    d = base(name)
    apply_simulation(d, name, rate, duration, "sampled", passivity)
    if user is not None:
        if d["controller"]["kind"] in ("pvfc", "dynamic_damping") and d["user"]["kind"] == "hill":
            d["controller"]["hill"] = {"kind": "hill", "a": d["user"]["a"], "b": d["user"]["b"]}  # as designed
        d["user"] = user
    return d


#: the strategy of each built-in controller's drawn scenarios
CONTROLLERS = {"part1": part1, "part2": part2, "rise": rise, "icl": icl}
