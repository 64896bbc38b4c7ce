"""A user's effort over a session (motivation, fatigue: Li & Horowitz Part I Sec. II-B, Part II Secs. IV-V), shared
by the Hill users (their force's factor) and the stimulated muscle (its effectiveness' factor, Allen, Stubbs &
Dixon Property 2): the :class:`Effort` model, its compiled factor, its [user.effort] schema and its rates.

Packed in the head of the user's array (:mod:`smartgym.users.base`): ``up[1]`` the effort's code, ``up[2:5]`` its
parameters, a fluctuation's sinusoids after the user's body (their offset at ``up[4]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smartgym._jit import kernel
from smartgym.scenarios.schema import (
    COMPONENTS,
    FRACTION,
    NONNEGATIVE,
    OPTIONAL,
    POSITIVE,
    SEED,
    Field,
    Integer,
    Kind,
    KindTable,
    Number,
    Ref,
)
from smartgym.users.sines import sine_sum, sine_sum_given, sine_sums

NO_EFFORT = 0
EFFORT_STEP = 1
EFFORT_DECAY = 2
EFFORT_FLUCTUATING = 3
EFFORT_SETS = 4


@dataclass(frozen=True)
class Effort:
    """A time-varying effort factor on a Hill user (motivation, fatigue: Part I Sec. II-B, Part II Sec. IV).

    ``kind = "step"``: factor 1 before ``at`` (s), ``factor`` after. ``kind = "decay"``: 1 before ``start``,
    then ``floor + (1 - floor) exp(-rate (t - start))`` with ``rate`` in 1/s. ``kind = "fluctuating"``: a
    person asked to keep a constant effort (Part II Sec. V) who does not quite, ``1 + amplitude * sum_k w_k
    sin(2 pi f_k t + phi_k)`` with frequencies uniform on (0, bandwidth] Hz, phases uniform, weights
    Dirichlet (sum 1), all drawn from ``seed``: smooth, and within ``1 +- amplitude``. ``kind = "sets"``: sets and
    rests, ``level`` for ``work`` s then 0 for ``rest`` s, ``sets`` times from ``start`` (0 before and after): the
    schedule of a training session, and the rests in which a fatiguing user recovers
    (:mod:`smartgym.users.fatigue`).
    """

    kind: str
    at: float = 0.0
    factor: float = 1.0
    rate: float = 0.0
    floor: float = 1.0
    start: float = 0.0
    amplitude: float = 0.0
    bandwidth: float = 1.0
    components: int = 16
    seed: int = 0
    level: float = 1.0
    work: float = 0.0
    rest: float = 0.0
    sets: int = 1

    def pack(self) -> list[float]:
        """The four head slots ``[kind, p1, p2, p3]`` (for "fluctuating", p3 is filled in by the user's pack
        with the offset of :meth:`tail`)."""
        if self.kind == "step":
            return [EFFORT_STEP, self.at, self.factor, 0.0]
        if self.kind == "decay":
            return [EFFORT_DECAY, self.rate, self.floor, self.start]
        if self.kind == "fluctuating":
            return [EFFORT_FLUCTUATING, self.amplitude, self.components, 0.0]
        if self.kind == "sets":
            return [EFFORT_SETS, self.level, 0.0, 0.0]
        raise ValueError(f"effort kind must be 'step', 'decay', 'fluctuating' or 'sets', not {self.kind!r}")

    def tail(self) -> np.ndarray:
        """Slots packed after the user's body: the fluctuation's frequencies, phases and weights; the sets' work,
        rest, number and start."""
        if self.kind == "sets":
            return np.array([self.work, self.rest, float(self.sets), self.start])
        if self.kind != "fluctuating":
            return np.zeros(0)
        rng = np.random.default_rng(self.seed)
        n = self.components
        freqs = rng.uniform(0.0, self.bandwidth, n) + self.bandwidth * 1e-3
        phases = rng.uniform(0.0, 2 * math.pi, n)
        weights = rng.dirichlet(np.ones(n))
        return np.concatenate([freqs, phases, weights])


def effort_of(d: dict | None) -> Effort | None:
    """The :class:`Effort` of a validated [user.effort] (or [user.fatigue]) table, None when absent."""
    return Effort(**d) if d is not None else None


@kernel(inline=True)
def effort_factor(up, t):
    """The user's effort multiplier at time t: a step, an exponential decay to a floor (fatigue), or a
    smooth fluctuation around 1 (its sinusoids packed after the body, at ``up[4]``)."""
    kind = int(up[1])
    if kind == EFFORT_STEP:
        return 1.0 if t < up[2] else up[3]
    if kind == EFFORT_DECAY:
        start = up[4]
        if t < start:
            return 1.0
        floor = up[3]
        return floor + (1.0 - floor) * math.exp(-up[2] * (t - start))
    if kind == EFFORT_FLUCTUATING:
        return 1.0 + up[2] * sine_sum(up, int(up[4]), int(up[3]), t)
    if kind == EFFORT_SETS:
        return _sets_factor(up, int(up[4]), t)
    return 1.0


@kernel
def effort_factors(up, t, out):
    """:func:`effort_factor` at every time of ``t`` into ``out`` (a record's samples, judged after the run); a
    fluctuation's sinusoids by rotation along the samples (:func:`smartgym.users.sines.sine_sums`)."""
    if int(up[1]) == EFFORT_FLUCTUATING:
        sine_sums(up, int(up[4]), int(up[3]), t, out)
        for i in range(t.shape[0]):
            out[i] = 1.0 + up[2] * out[i]
        return
    for i in range(t.shape[0]):
        out[i] = effort_factor(up, t[i])


@kernel(inline=True)
def _sets_factor(up, o, t):
    """``level`` within a work bout, 0 in a rest, before the first set and after the last (the tail at o: work,
    rest, sets, start). Sets of no length (work = rest = 0: an ``Effort("sets")`` built without them; a scenario's
    ``work`` must be positive, refused at loading) are no work bout at all: 0, not a division by zero."""
    tau = t - up[o + 3]
    if tau < 0.0:
        return 0.0
    period = up[o] + up[o + 1]
    if not period > 0.0:
        return 0.0
    k = math.floor(tau / period)
    if k >= up[o + 2]:
        return 0.0
    return up[2] if tau - k * period < up[o] else 0.0


@kernel(inline=True)
def effort_sinusoids(up):
    """``(n, o)`` of a fluctuating effort's sinusoids (:mod:`smartgym.users.sines`); ``(0, 0)`` for any other."""
    if int(up[1]) == EFFORT_FLUCTUATING:
        return int(up[3]), int(up[4])
    return 0, 0


@kernel(inline=True)
def effort_from_sines(up, n, o, sines):
    """:func:`effort_factor` of a fluctuating effort from its sinusoids' values (:func:`effort_sinusoids`)."""
    return 1.0 + up[2] * sine_sum_given(up, o, n, sines)


EFFORT = KindTable(
    {
        "step": Kind(
            "The user's force is multiplied by factor from time at on.",
            (
                Field("at", NONNEGATIVE, "s", "Time of the step."),
                Field("factor", NONNEGATIVE, "1", "Multiplier of the force after the step."),
            ),
        ),
        "decay": Kind(
            "Fatigue: the force multiplier decays exponentially from 1 towards floor, from time start.",
            (
                Field("rate", NONNEGATIVE, "1/s", "Decay rate of the multiplier."),
                Field("floor", FRACTION, "1", "Multiplier reached in the long run."),
                Field("start", NONNEGATIVE, "s", "Time the decay begins.", 0),
            ),
        ),
        "fluctuating": Kind(
            "A person holding a 'constant' effort (Part II Sec. V): the force multiplier wanders smoothly "
            "around 1, 1 + amplitude * (a sum of sinusoids of random frequency and phase, weights summing to 1).",
            (
                Field("amplitude", Number(ge=0, lt=1), "1", "Largest relative departure of the multiplier from 1."),
                Field("bandwidth", POSITIVE, "Hz", "Highest frequency of the fluctuation."),
                Field("components", COMPONENTS, "", "Number of sinusoids.", 16),
                Field("seed", SEED, "", "Seed of the frequencies, phases and weights.", Ref("simulation.seed")),
            ),
        ),
        "sets": Kind(
            "Sets and rests: the multiplier is level for work seconds, then 0 for rest seconds, sets times from start "
            "(0 before the first set and after the last).",
            (
                Field("level", POSITIVE, "1", "Multiplier during a set (a fatiguing user's demand, at most 1 counts)."),
                Field("work", POSITIVE, "s", "Length of a set."),
                Field("rest", NONNEGATIVE, "s", "Length of the rest after each set."),
                Field("sets", Integer(ge=1), "", "Number of sets."),
                Field("start", NONNEGATIVE, "s", "Time the first set begins.", 0),
            ),
        ),
    }
)

#: the optional [user.effort] of a Hill user
EFFORT_FIELD = Field("effort", EFFORT, "", "How the user's force changes over the session.", OPTIONAL)


def effort_rates(d: dict | None, key: str) -> tuple[float, list[tuple[str, float, str]]]:
    """``(e_max, rates)`` of the effort table ``d`` at ``key``: its largest factor (which scales the user's
    damping), and the angular frequency 2 pi f of a fluctuation's fastest component (smartgym.build's step rule)."""
    if d is None:
        return 1.0, []
    if d["kind"] == "step":
        return max(1.0, float(d["factor"])), []
    if d["kind"] == "sets":
        return max(1.0, float(d["level"])), []
    if d["kind"] == "fluctuating":
        f = float(np.max(Effort(**d).tail()[: int(d["components"])]))
        return 1.0 + float(d["amplitude"]), [
            (f"{key}.bandwidth", 2.0 * math.pi * f, f"the effort's fluctuation at {f:.4g} Hz")
        ]
    return 1.0, []
