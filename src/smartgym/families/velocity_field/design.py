"""Passive velocity field control and the dynamic damping controller (Li & Horowitz Part I, Sec. III).

:class:`VelocityFieldController` holds the design (flywheel inertia M2, energy Ebar, gain gamma, the
field V_d and the Hill surface and machine it assumes) and checks Assumption 1 once, when it is built.
The control law itself is the compiled kernel in :mod:`smartgym.families.velocity_field.kernels`.

- ``kind="pvfc"``: ``T_a = T_a1`` (eq. 19). Theorem 1: with F = 0 the augmented kinetic energy
  (eq. 11) is conserved and ``v_a -> beta V_a`` with ``beta^2 = kappa_a / Ebar``.
- ``kind="dynamic_damping"``: ``T_a = T_a1 - B v_a`` with B from eq. 32 (eq. 35). Theorem 2: passive for
  any user force; with the assumed Hill user, ``W = 1/2 e^T M_a e`` decays at a rate >= zeta =
  P_min/Ebar (the statement of Theorem 2; the proof's "zeta = P_min" is an erratum, see NOTES.md), so
  ``||e||`` decays at >= zeta/2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from smartgym.controllers.base import Controller, DesignError, LoopRecipe
from smartgym.families.velocity_field import kernels as k
from smartgym.machines import RotaryMachine
from smartgym.references import VelocityField
from smartgym.users import HillUser

OUTPUT_COLUMNS = (
    "flywheel_velocity",
    "error_norm",
    "e1",
    "flywheel_v_desired",
    "damping_D11",
    "damping_D12",
    "damping_D22",
)


@dataclass(frozen=True)
class Assumption1:
    """What Part I Assumption 1 asks of V_d and the Hill surface, measured on a grid of the circle."""

    v_min: float
    v_max: float
    p_min: float  # min_x F_d(x) V_d(x), W (only for dynamic damping)
    kinetic_max: float  # max_x 1/2 M(x) V_d(x)^2, J


@dataclass(frozen=True)
class VelocityFieldController(Controller):
    """PVFC / dynamic damping design. Build with :meth:`design`, which validates and fills Ebar.

    Parameters (units)
    ------------------
    kind : "pvfc" | "dynamic_damping"
    machine : the machine model the controller assumes (M(x), kg m^2)
    field : desired velocity field V_d(x, t), rad/s
    hill : the Hill surface the controller assumes (dynamic damping), N m
    flywheel_inertia : M2, kg m^2
    energy : Ebar, J (eq. 13)
    gamma : PVFC coupling gain, 1/(J s) (eq. 19)
    flywheel_v0 : initial flywheel velocity v2(0), rad/s; None starts on the field, v2(0) = V_d2(x0, 0)
    """

    kind: str
    machine: RotaryMachine
    field: VelocityField
    hill: HillUser | None
    flywheel_inertia: float
    energy: float
    gamma: float
    flywheel_v0: float | None = None
    assumption1: Assumption1 | None = field(default=None, compare=False)

    output_columns = OUTPUT_COLUMNS
    rhs = staticmethod(k.velocity_field_rhs)
    law = staticmethod(k.velocity_field_control)
    update = staticmethod(k.no_update)
    loop_recipe = LoopRecipe(k.__name__, "velocity_field_control", "no_update", applied="velocity_field_applied")
    continuous_loop = staticmethod(k.velocity_field_continuous)
    sampled_loop = staticmethod(k.velocity_field_sampled)
    period = staticmethod(k.velocity_field_period)

    @classmethod
    def design(
        cls,
        kind: str,
        machine: RotaryMachine,
        field: VelocityField,
        hill: HillUser | None,
        flywheel_inertia: float = 1.0,
        energy: float | None = None,
        gamma: float = 1.0,
        energy_margin: float = 0.25,
        flywheel_v0: float | None = None,
        grid: int = 1024,
    ) -> VelocityFieldController:
        """Check Assumption 1 on a grid of the circle and choose ``Ebar`` when it is not given.

        Ebar must exceed ``max_x 1/2 M(x) V_d(x)^2`` for eq. 14 to have a real V_d2; when absent it is
        chosen as ``(1 + energy_margin)`` times that maximum, so that V_d2 stays away from zero (its
        derivative, in eq. 17, grows like 1/V_d2) while zeta = P_min/Ebar stays as large as possible.
        """
        if kind not in ("pvfc", "dynamic_damping"):
            raise DesignError("controller.kind", f"must be 'pvfc' or 'dynamic_damping', not {kind!r}")
        x = np.linspace(0.0, 2 * math.pi, grid, endpoint=False)
        v_lo, v = field.envelope(x)  # a time-varying field is checked at its extremes over time
        if not np.all(np.isfinite(v)) or v_lo.min() <= 0.0:
            raise DesignError(
                "reference",
                f"the desired velocity field must be positive and bounded (Part I Assumption 1.2); "
                f"its minimum on the circle is {v_lo.min():.4g} rad/s",
            )
        m = machine.inertia(x)
        with np.errstate(over="ignore"):  # an overflow is refused below
            kinetic_max = float(np.max(0.5 * m * v * v))
        p_min = math.nan
        if kind == "dynamic_damping":
            if hill is None:
                raise DesignError("controller.hill", "dynamic damping needs the Hill surface it assumes")
            # F_h(x, V) V is concave in V on an affine surface: its minimum over the envelope is at an end.
            with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
                p = np.minimum(hill.hill(x, v) * v, hill.hill(x, v_lo) * v_lo)
            p_min = float(p.min())
            if not math.isfinite(p_min):
                raise DesignError(
                    "reference",
                    f"F_d V_d overflows on the circle ({p_min}): the field or the assumed Hill surface is out of range",
                )
            if not p_min > 0.0:
                i = int(np.argmin(p))
                raise DesignError(
                    "reference",
                    f"F_d V_d must stay >= P_min > 0 (Part I Assumption 1.3: a concentric exercise); "
                    f"at x = {x[i]:.3f} rad, F_d V_d = {p[i]:.4g} W; "
                    "lower the field there or assume a stronger user",
                )
        if not math.isfinite(kinetic_max):
            raise DesignError(
                "reference",
                f"max_x 1/2 M V_d^2 overflows (max M = {float(m.max()):.4g} kg m^2, max V_d = {float(v.max()):.4g} "
                "rad/s); give a velocity and an inertia of a physical size",
            )
        if energy is None:
            energy = (1.0 + energy_margin) * kinetic_max
            if not math.isfinite(energy):
                raise DesignError(
                    "controller.energy_margin",
                    f"(1 + energy_margin) max_x 1/2 M V_d^2 overflows (energy_margin = {energy_margin:.4g}); "
                    "give a margin of a moderate size, e.g. 0.25",
                )
        elif energy <= kinetic_max:
            raise DesignError(
                "controller.energy",
                f"Ebar = {energy:.4g} J must exceed max_x 1/2 M V_d^2 = {kinetic_max:.4g} J "
                "(Part I eqs. 13-14); "
                "give a larger energy or omit it to choose it automatically",
            )
        a1 = Assumption1(float(v_lo.min()), float(v.max()), p_min, kinetic_max)
        return cls(kind, machine, field, hill, flywheel_inertia, float(energy), gamma, flywheel_v0, a1)

    # -- what the engine needs ---------------------------------------------------------------------
    def pack(self) -> np.ndarray:
        ref = self.field.pack()
        hill = self.hill.without_effort().pack() if self.hill is not None else np.zeros(0)
        mach = self.machine.pack()
        head = 8
        ro, ho = head, head + len(ref)
        mo = ho + len(hill)
        kind = k.PVFC if self.kind == "pvfc" else k.DYNAMIC_DAMPING
        M2, E = self.flywheel_inertia, self.energy
        hdr = [kind, M2, E, self.gamma, ro, ho if len(hill) else -1, mo, 0.5 / E]
        return np.concatenate([hdr, ref, hill, mach])

    def initial_state(self, x0: float, xdot0: float) -> np.ndarray:
        if self.flywheel_v0 is not None:
            return np.array([self.flywheel_v0])
        return np.array([self.flywheel_desired(x0)])

    def state_names(self) -> tuple[str, ...]:
        """z = [v2], the flywheel's velocity (eq. 8)."""
        return ("flywheel_velocity",)

    # -- design quantities -------------------------------------------------------------------------
    def flywheel_desired(self, x: float, t: float = 0.0) -> float:
        """V_d2(x, t) of eq. 14."""
        m, dm = self.machine.inertia.value_and_derivative(x)
        v, vx, vt = self.field.evaluate(x, t)
        return float(k.flywheel_field(m, dm, v, vx, vt, self.flywheel_inertia, self.energy)[0])

    @property
    def zeta(self) -> float:
        """The Lyapunov decay rate zeta = P_min / Ebar of Theorem 2 (1/s); nan for plain PVFC."""
        if self.assumption1 is None or self.kind != "dynamic_damping":
            return math.nan
        return self.assumption1.p_min / self.energy
