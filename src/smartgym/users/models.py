"""User models. A user acts on the machine only through the force it produces.

Hill users follow a force-velocity-position relation that is non-increasing in velocity (Li & Horowitz
Part I eqs. 2-4, Fig. 4; Kapadia et al. eq. 2). The others ignore any Hill model on purpose: they exist
to test the passivity guarantee of Part I eq. 7, which must hold for *any* user force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartgym.circle import PeriodicFunction
from smartgym.circle.packed import angle
from smartgym.users import kernels as k


@dataclass(frozen=True)
class Effort:
    """A time-varying effort factor on a Hill user (motivation, fatigue: Part I Sec. II-B, Part II Sec. IV).

    ``kind = "step"``: factor 1 before ``at`` (s), ``factor`` after. ``kind = "decay"``: 1 before ``start``,
    then ``floor + (1 - floor) exp(-rate (t - start))`` with ``rate`` in 1/s. ``kind = "fluctuating"``: a
    person asked to keep a constant effort (Part II Sec. V) who does not quite, ``1 + amplitude * sum_k w_k
    sin(2 pi f_k t + phi_k)`` with frequencies uniform on (0, bandwidth] Hz, phases uniform, weights
    Dirichlet (sum 1), all drawn from ``seed``: smooth, and within ``1 +- amplitude``.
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

    def pack(self) -> list[float]:
        """The four head slots ``[kind, p1, p2, p3]`` (for "fluctuating", p3 is filled in by the user's pack
        with the offset of :meth:`tail`)."""
        if self.kind == "step":
            return [k.EFFORT_STEP, self.at, self.factor, 0.0]
        if self.kind == "decay":
            return [k.EFFORT_DECAY, self.rate, self.floor, self.start]
        if self.kind == "fluctuating":
            return [k.EFFORT_FLUCTUATING, self.amplitude, self.components, 0.0]
        raise ValueError(f"effort kind must be 'step', 'decay' or 'fluctuating', not {self.kind!r}")

    def tail(self) -> np.ndarray:
        """Slots packed after the user's body: the fluctuation's frequencies, phases and weights."""
        if self.kind != "fluctuating":
            return np.zeros(0)
        rng = np.random.default_rng(self.seed)
        n = self.components
        freqs = rng.uniform(0.0, self.bandwidth, n) + self.bandwidth * 1e-3
        phases = rng.uniform(0.0, 2 * math.pi, n)
        weights = rng.dirichlet(np.ones(n))
        return np.concatenate([freqs, phases, weights])


def _head(kind: int, effort: Effort | None) -> list[float]:
    return [kind] + (effort.pack() if effort else [k.NO_EFFORT, 0.0, 0.0, 0.0])


def _pack_hill(kind: int, effort: Effort | None, body: np.ndarray) -> np.ndarray:
    """Head, body, then the effort's tail, whose offset the head's last effort slot points to."""
    head = _head(kind, effort)
    tail = effort.tail() if effort else np.zeros(0)
    if len(tail):
        head[4] = len(head) + len(body)
    return np.concatenate([head, body, tail])


class User:
    """Protocol of a user: ``pack()`` for the kernels, ``force(t, x, xd)`` for inspection."""

    is_hill = False

    def pack(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def force(self, t: float, x: float, xd: float) -> float:
        return float(k.user_force(self.pack(), t, angle(x), xd))


class HillUser(User):
    """A user on a Hill surface; ``hill(x, v)`` is F_h without the effort factor."""

    is_hill = True

    def hill(self, x, v):
        """F_h(x, v) without the effort factor, broadcast over arrays x (rad) and v (rad/s)."""
        xs, vs = np.broadcast_arrays(np.asarray(x, float), np.asarray(v, float))
        out = np.empty(xs.size)
        k.hill_force_many(self.pack(), 0, np.ascontiguousarray(xs.ravel()), np.ascontiguousarray(vs.ravel()), out)
        return out.reshape(xs.shape) if xs.ndim else float(out[0])

    def hill_slope(self, x, v):
        p = self.pack()
        return np.vectorize(lambda xi, vi: k.hill_slope(p, 0, angle(xi), vi), otypes=[float])(x, v)

    def without_effort(self) -> HillUser:  # pragma: no cover - overridden
        raise NotImplementedError


@dataclass(frozen=True)
class AffineHillUser(HillUser):
    """Part I eq. 4: ``F = a(x) - b(x) xd`` with a > 0 (N m) and b > 0 (N m s/rad) on the circle."""

    a: PeriodicFunction
    b: PeriodicFunction
    effort: Effort | None = None

    def pack(self) -> np.ndarray:
        return _pack_hill(k.AFFINE_HILL, self.effort, np.concatenate([self.a.packed, self.b.packed]))

    def without_effort(self) -> AffineHillUser:
        return AffineHillUser(self.a, self.b)


@dataclass(frozen=True)
class ExponentialHillUser(HillUser):
    """Kapadia, Tatlicioglu & Dawson eq. 2 (their simulation): ``tau = b exp(-a qd)``.

    ``a`` in s/rad, ``b`` in N m."""

    a: float
    b: float
    effort: Effort | None = None

    def pack(self) -> np.ndarray:
        return _pack_hill(k.EXPONENTIAL_HILL, self.effort, np.array([self.a, self.b]))

    def without_effort(self) -> ExponentialHillUser:
        return ExponentialHillUser(self.a, self.b)


@dataclass(frozen=True)
class DamperUser(User):
    """A braking user, ``F = -c xd`` (c >= 0, N m s/rad): only ever takes energy out of the machine."""

    c: float

    def pack(self) -> np.ndarray:
        return np.array(_head(k.DAMPER, None) + [self.c])


@dataclass(frozen=True)
class RandomUser(User):
    """A bounded random force: ``amplitude * sum_k w_k sin(2 pi f_k t + phi_k)``, ``sum w_k = 1``.

    Frequencies are uniform on (0, bandwidth] Hz, phases uniform, weights Dirichlet; all drawn from
    ``seed``. The force is smooth (so adaptive and fixed-step integrators agree), independent of the
    step size, and never exceeds ``amplitude`` (N m) in magnitude.
    """

    amplitude: float
    bandwidth: float
    seed: int = 0
    components: int = 16

    def pack(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        n = self.components
        freqs = rng.uniform(0.0, self.bandwidth, n) + self.bandwidth * 1e-3
        phases = rng.uniform(0.0, 2 * math.pi, n)
        weights = rng.dirichlet(np.ones(n))
        return np.concatenate([_head(k.RANDOM, None), [self.amplitude, n], freqs, phases, weights])


#: what a recorded force does after its last row (the loader's default, "refuse", is a refusal of a recording
#: shorter than the run, so that the engine never extends one silently)
AFTER_END = ("hold", "zero", "repeat")


@dataclass(frozen=True)
class RecordedUser(User):
    """A force replayed from a record of (t, F): linear in between, the first value before the first row, and
    after the last row, by ``after_end``: ``"hold"`` the last value; ``"zero"`` a linear ramp to 0 over one more
    interval of the last two rows', then 0; ``"repeat"`` a linear ramp back to the first value over that interval,
    then the record again, with period t_last - t_first + (t_last - t_prev). The ramps keep the force continuous,
    with its kinks at the rows' times (and their repeats), where the integrator's steps can start
    (smartgym.build checks that they do)."""

    t: tuple[float, ...]
    F: tuple[float, ...]
    source: str = ""
    after_end: str = "hold"

    def __post_init__(self):
        if self.after_end not in AFTER_END:
            raise ValueError(f"after_end must be one of {AFTER_END}, not {self.after_end!r}")

    @classmethod
    def from_csv(cls, path: str | Path, after_end: str = "hold") -> RecordedUser:
        """The recording of a CSV file, read by the loader's own reader (:mod:`smartgym.users.recorded`)."""
        from smartgym.users.recorded import read_recording

        t, F = read_recording(path)
        return cls(t, F, str(path), after_end)

    def knots(self) -> tuple[list[float], list[float]]:
        """The rows the force interpolates, with the ramp of ``after_end``."""
        t, F = list(self.t), list(self.F)
        if self.after_end != "hold":
            t.append(t[-1] + (t[-1] - t[-2]))
            F.append(0.0 if self.after_end == "zero" else F[0])
        return t, F

    def pack(self) -> np.ndarray:
        t, F = self.knots()
        mode = k.AFTER_REPEAT if self.after_end == "repeat" else k.AFTER_HOLD
        return np.concatenate([_head(k.RECORDED, None), [len(t), mode], t, F])


@dataclass(frozen=True)
class FesMuscle(User):
    """A muscle driven by functional electrical stimulation (Allen, Stubbs & Dixon eqs. 4-5): torque
    ``tau_m = b_m u_m`` for a delivered pulse width u_m (us), with the effectiveness ``b_m`` (N m/us, unknown to
    the controller) times the effort factor of ``fatigue`` (an :class:`Effort`, e.g. a decay: the muscle
    tires). The stimulator delivers ``clip(command, 0, pulse_width_max)``: a negative command gives no
    stimulation, a larger one the largest pulse (``smartgym.users.kernels.applied_pulse_width``).

    Its torque depends on the stimulation, not on the motion, so :meth:`force` is not defined: use
    :meth:`torque`."""

    effectiveness: float
    pulse_width_max: float
    fatigue: Effort | None = None

    def pack(self) -> np.ndarray:
        return _pack_hill(k.FES_MUSCLE, self.fatigue, np.array([self.effectiveness, self.pulse_width_max]))

    def force(self, t: float, x: float, xd: float) -> float:
        raise TypeError("a stimulated muscle's torque depends on the stimulation: use FesMuscle.torque(t, command)")

    def torque(self, t: float, command: float) -> float:
        """Torque (N m) at time t (s) for a commanded pulse width (us)."""
        return float(k.muscle_torque(self.pack(), t, command))

    def effectiveness_at(self, t: float) -> float:
        """b_m times the fatigue factor at time t (N m/us)."""
        return float(self.effectiveness * k.effort_factor(self.pack(), t))

    def least_effectiveness(self, duration: float, samples: int = 2001) -> float:
        """The least b_m over a session of ``duration`` s (N m/us): the c_b of Allen et al. Property 2 and eq.
        43. Sampled on a grid that includes both ends, which is exact for a step or a decay (monotone)."""
        up = self.pack()
        return float(self.effectiveness * min(k.effort_factor(up, t) for t in np.linspace(0.0, duration, samples)))
