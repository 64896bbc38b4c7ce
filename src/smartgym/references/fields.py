"""Desired velocity fields for the velocity field controllers of Li & Horowitz Part I (Sec. III).

A velocity field V_d(x, t) encodes an exercise: the velocity the user should have at each position
(Part I Sec. II-C). Fields here are time-invariant; the time-varying reference generator of Part II
(training and optimal fields with spline transitions) builds on the same kernel interface, whose
``dV_d/dt`` feeds the S_a term of Part I eq. 18.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartgym.circle import PeriodicFunction
from smartgym.references import kernels as k


class VelocityField:
    """Protocol: ``pack()`` for the kernels, ``evaluate(x, t)`` for inspection."""

    def pack(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def evaluate(self, x, t: float = 0.0):
        """(V_d, dV_d/dx, dV_d/dt) at angle(s) x (rad) and time t (s)."""
        xs = np.ascontiguousarray(np.atleast_1d(np.asarray(x, float)).ravel())
        out = np.empty((3, xs.size))
        k.reference_eval_many(self.pack(), 0, float(t), xs, out)
        shape = np.shape(x)
        return tuple(o.reshape(shape) if shape else float(o[0]) for o in out)

    def __call__(self, x, t: float = 0.0):
        return self.evaluate(x, t)[0]

    def envelope(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(min over t, max over t) of V_d(x, t) at each angle; a time-invariant field is its own."""
        v = self(x)
        return v, v

    def bounds(self, samples: int = 2048) -> tuple[float, float]:
        x = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
        v = self(x)
        return float(v.min()), float(v.max())


@dataclass(frozen=True)
class ConstantField(VelocityField):
    """V_d(x) = value (rad/s)."""

    value: float

    def pack(self) -> np.ndarray:
        return np.array([k.CONSTANT, self.value])


@dataclass(frozen=True)
class PeriodicField(VelocityField):
    """V_d(x) = v(x), any positive periodic function (rad/s)."""

    v: PeriodicFunction

    def pack(self) -> np.ndarray:
        return np.concatenate([[k.FIELD], self.v.packed])


@dataclass(frozen=True)
class ModulatedField(VelocityField):
    """V_d(x, t) = v(x) (1 + eps sin(omega t)) (rad/s; omega in rad/s): a field that varies in time.

    It exercises the time-variation term S_a of Part I eq. 18, which Part II's reference generator needs;
    |eps| < 1 keeps it positive."""

    v: PeriodicFunction
    eps: float
    omega: float

    def pack(self) -> np.ndarray:
        return np.concatenate([[k.MODULATED, self.eps, self.omega], self.v.packed])

    def envelope(self, x):
        v = self.v(x)
        return v * (1.0 - abs(self.eps)), v * (1.0 + abs(self.eps))


@dataclass(frozen=True)
class RatioField(VelocityField):
    """V_d(x) = gain a(x) / b(x): Part I eq. 6, ``V* = rho/(rho+1) a/b``, exact with its derivative."""

    gain: float
    a: PeriodicFunction
    b: PeriodicFunction

    def pack(self) -> np.ndarray:
        return np.concatenate([[k.RATIO, self.gain], self.a.packed, self.b.packed])
