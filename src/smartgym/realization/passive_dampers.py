"""Passive realization of the dynamic damping controller (Li & Horowitz Part I, Sec. IV, eqs. 40-42).

The dynamic damping controller (eq. 35) is ``[T; M2 v2dot] = -D(t) [xdot; v2]`` with D positive
definite and, when B follows eq. 32, skew off-diagonals (``D21 = -D12``). Proposition 1 says that it can
be built from one spring K and four tunable dampers d1..d4 (their Fig. 7). The figure is not in our copy
of the paper; the topology below is derived from eq. 42 and is the only bridge that reproduces it.
The full derivation is in ``docs/passive-realization.md``.

Topology (Fig. 7, derived). Terminal X moves with the machine (velocity ``u = xdot``), G is the frame::

    X --d3-- a --d1-- G        branch 1
    X --d2-- b --d4-- G        branch 2
         a --K--  b            spring between the two middle nodes (massless plates a, b)

f is the spring's compressive force (a on the negative side, so ``fdot = K (v_a - v_b)``). Force
balance at the massless nodes gives ``v_a = (d3 u - f)/(d1 + d3)`` and ``v_b = (d2 u + f)/(d2 + d4)``,
and the force on the machine is ``T = -[d3 (u - v_a) + d2 (u - v_b)]``. With ``f' := f/delta``::

    (T, M2 f'dot) = -Ddag (u, f'),   KM2 = delta^2                                (eq. 42)
    Ddag11 = d1 d3/(d1+d3) + d2 d4/(d2+d4)        Ddag22 = delta^2 (1/(d1+d3) + 1/(d2+d4))
    Ddag12 = delta (d3/(d1+d3) - d2/(d2+d4)) = -Ddag21

Two corrections to the printed text, both forced by the paper's own statements:

- Eq. 42 as printed has ``Ddag12 = delta (d2/(d1+d3) - d3/(d2+d4))``. That entry is not minus Ddag21 (the
  paper says Ddag has skew off-diagonals; a reciprocal spring-damper network must have them), and with
  Proposition 1's dampers it does not equal D12. The printed Ddag21 is the correct Ddag12.
- "f' := delta f" cannot be right: with Proposition 1's dampers, ``T = -(D11 u + (D12/delta) f)``, so
  matching eq. 35 requires ``v2 = f/delta``. Units agree: delta has the units of D12 (eq. 40), so f/delta
  has the units of v2. Hence the map between the controller and the mechanism is ``f = delta v2`` and a
  controller started at v2(0) is reproduced by the mechanism started at ``f0 = delta v2(0)``.

Proposition 1 (with the NOTES.md erratum ``d3 = delta D11/(delta - |D12|)``) in closed form, a = |D12|::

    near = delta D11/(delta - a)           finite and > 0 iff delta > a              (eq. 40, left)
    far  = delta^2 D11/(D11 D22 - a (delta - a))  finite and > 0 iff delta < (D11 D22 + a^2)/a  (right)
    rigid = delta D11/a
    D12 > 0:  d1 = rigid, d2 = 0,    d3 = near, d4 = far
    D12 <= 0: d1 = far,   d2 = near, d3 = 0,    d4 = rigid

``far`` is the paper's ``delta^2 (d1+d3)/(D22 (d1+d3) - delta^2)`` (resp. with d2 + d4) after substituting
the other two dampers; the closed form has no removable singularity at D12 = 0. There the paper's
branch gives ``d4 = rigid = inf``: a rigid link pins node b to the frame. The limit is exact:
``d1 = delta^2/D22``, ``d2 = D11`` and Ddag = diag(D11, D22) = D. This module stores ``np.inf`` for it
and treats it by its limit everywhere (a node joined to the frame by an infinite damper has v = 0).

Energy (passivity is a property of the hardware): with ``P_in = -T u`` the power the machine delivers
to the device, ``d/dt f^2/(2K) = P_in - sum_i d_i (velocity across d_i)^2``, and ``f^2/(2K) =
M2 v2^2/2`` is the flywheel's kinetic energy. The dissipation equals ``D11 u^2 + D22 f'^2 >= 0``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

FloatArray = NDArray[np.float64]

__all__ = [
    "Assumption2Report",
    "PowerBalance",
    "Realization",
    "RealizationError",
    "check_assumption2",
    "d_dagger",
    "mechanism_power_balance",
    "proposition1",
    "realize",
    "simulate_mechanism",
]


class RealizationError(ValueError):
    """No constant delta (Assumption 2) exists, or the given one leaves the interval of eq. 40."""


def _readonly(x: ArrayLike) -> FloatArray:
    a = np.array(x, dtype=float)
    a.flags.writeable = False
    return a


def _as_1d(name: str, x: ArrayLike) -> FloatArray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite entries (first at sample {int(np.argmin(np.isfinite(a)))})")
    return a


def _at(i: int | None, t: FloatArray | None) -> str:
    if i is None:
        return "-"
    return f"sample {i}" + ("" if t is None else f" (t = {t[i]:.6g})")


# --------------------------------------------------------------------------------------- Assumption 2


@dataclass(frozen=True)
class Assumption2Report:
    """Assumption 2 (eqs. 40-41) measured on samples of D(t).

    ``holds`` is eq. 41 (``min_ratio > max_abs_D12``) together with D11, D22 > 0 (D positive definite;
    its symmetric part is diag(D11, D22)). It is exactly the condition for a constant delta with every
    damper of Proposition 1 finite and positive, apart from the rigid link at samples with D12 = 0.
    ``delta`` is the geometric mean of the interval's ends (None when it fails): it equalizes the worst
    blow-up factors ``1/(1 - max|D12|/delta)`` of the near dampers and ``1/(1 - delta/min_ratio)`` of the
    far dampers, so it is the minimax choice (derivation in docs/passive-realization.md).
    """

    n_samples: int
    max_abs_D12: float
    min_ratio: float  # inf when D12 == 0 at every sample (eq. 40 then has no upper bound)
    holds: bool
    delta: float | None
    positive_definite: bool
    argmax_abs_D12: int
    argmin_ratio: int | None
    first_break: int | None  # first sample k at which samples 0..k admit no constant delta
    first_break_gap: float  # running max|D12| - running min ratio at first_break (> 0 when it breaks)
    first_not_pd: int | None
    t: FloatArray | None = field(default=None, repr=False, compare=False)

    def explain(self) -> str:
        """Human-readable verdict: where the condition breaks and by how much, or the delta chosen."""
        t = self.t
        lines = []
        if not self.positive_definite:
            lines.append(
                f"D is not positive definite at {_at(self.first_not_pd, t)}: D11 and D22 must be > 0 "
                "(eq. 35); dampers would be negative."
            )
        hi = self.min_ratio
        lo = self.max_abs_D12
        lines.append(f"max|D12| = {lo:.6g} at {_at(self.argmax_abs_D12, t)} (delta lower bound, eq. 40).")
        if np.isinf(hi):
            lines.append("D12 = 0 at every sample: eq. 40 puts no upper bound on delta.")
        else:
            lines.append(
                f"min ratio (D11 D22 + D12^2)/|D12| = {hi:.6g} at {_at(self.argmin_ratio, t)}"
                " (delta upper bound, eq. 40)."
            )
        if self.min_ratio > self.max_abs_D12:
            lines.append(f"Eq. 41 holds: delta may be chosen in ({lo:.6g}, {hi:.6g}).")
        else:
            gap = lo - hi
            lines.append(
                f"Eq. 41 FAILS: the upper bound is below the lower bound by {gap:.6g} "
                f"({gap / lo:.3%} of max|D12|); no constant delta, hence no constant spring K = delta^2/M2, "
                "reproduces D(t) (each sample alone admits a delta: the conflict is between times)."
            )
            lines.append(
                f"The condition first breaks at {_at(self.first_break, t)}: up to there the running "
                f"max|D12| exceeds the running min ratio by {self.first_break_gap:.6g}."
            )
        if self.delta is not None:
            near = 1.0 / (1.0 - lo / self.delta)
            far = 1.0 / (1.0 - self.delta / hi) if np.isfinite(hi) else 1.0
            lines.append(
                f"delta = {self.delta:.6g} (geometric mean of the bounds); worst damper blow-up factors: "
                f"near {near:.4g} x D11, far {far:.4g} x delta^2/D22."
            )
        return "\n".join(lines)


def check_assumption2(
    D11: ArrayLike, D12: ArrayLike, D22: ArrayLike, *, t: ArrayLike | None = None
) -> Assumption2Report:
    """Check Assumption 2 (eq. 40) via its sufficient condition eq. 41 on samples of D; pick delta.

    ``t`` (optional, same length) only labels samples in :meth:`Assumption2Report.explain`.
    """
    d11, d12, d22 = (_as_1d(n, x) for n, x in (("D11", D11), ("D12", D12), ("D22", D22)))
    n = d11.size
    if d12.size != n or d22.size != n:
        raise ValueError(f"D11, D12, D22 must have equal lengths, got {n}, {d12.size}, {d22.size}")
    tt = None if t is None else _as_1d("t", t)
    if tt is not None and tt.size != n:
        raise ValueError(f"t has {tt.size} samples, D has {n}")

    a = np.abs(d12)
    # Samples with D12 == 0 impose no upper bound in eq. 40 (the ratio is +inf there).
    with np.errstate(divide="ignore"):
        ratio = np.where(a > 0, (d11 * d22 + a * a) / np.where(a > 0, a, 1.0), np.inf)
    i_max = int(np.argmax(a))
    max_a = float(a[i_max])
    i_min = int(np.argmin(ratio))
    min_r = float(ratio[i_min])
    i_min_opt = None if np.isinf(min_r) else i_min

    not_pd = ~((d11 > 0) & (d22 > 0))
    pd = not bool(np.any(not_pd))
    first_not_pd = None if pd else int(np.argmax(not_pd))

    # Running form of eq. 41: the first sample at which the prefix 0..k admits no constant delta.
    gap_run = np.maximum.accumulate(a) - np.minimum.accumulate(ratio)
    broken = gap_run >= 0
    first_break = int(np.argmax(broken)) if np.any(broken) else None
    first_gap = float(gap_run[first_break]) if first_break is not None else 0.0

    holds = pd and min_r > max_a
    delta: float | None = None
    if holds:
        if max_a > 0:
            delta = float(np.sqrt(max_a) * np.sqrt(min_r))  # sqrt of each: no overflow of the product
        else:
            # D12 == 0 everywhere: any delta > 0 works and only sizes the spring (K = delta^2/M2) and f.
            # Per sample, sqrt(det D) is the geometric mean of |D12| and the ratio; take the geometric
            # mean of its extremes so the choice is continuous with the D12 != 0 case.
            sdet = np.sqrt(d11 * d22)
            delta = float(np.sqrt(sdet.min() * sdet.max()))
    return Assumption2Report(
        n_samples=n,
        max_abs_D12=max_a,
        min_ratio=min_r,
        holds=holds,
        delta=delta,
        positive_definite=pd,
        argmax_abs_D12=i_max,
        argmin_ratio=i_min_opt,
        first_break=first_break,
        first_break_gap=first_gap,
        first_not_pd=first_not_pd,
        t=None if tt is None else _readonly(tt),
    )


# ------------------------------------------------------------------------------- Proposition 1, eq. 42


def proposition1(
    delta: float, D11: ArrayLike, D12: ArrayLike, D22: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Damper coefficients d1..d4 of Proposition 1 (with the d3 erratum), vectorized, closed form.

    Valid where ``|D12| < delta < (D11 D22 + D12^2)/|D12|``; d1 (D12 > 0) or d4 (D12 <= 0) is ``inf``
    exactly where D12 == 0 (rigid link, see module docstring). No range check here: see :func:`realize`.
    """
    d11, d12, d22 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (D11, D12, D22)))
    a = np.abs(d12)
    with np.errstate(divide="ignore"):
        near = delta * d11 / (delta - a)
        # = delta^2 (d_r + d_n)/(D22 (d_r + d_n) - delta^2) of Prop. 1 with the two other dampers
        # substituted: no 0/0 at D12 = 0, and the form shows where eq. 40's upper bound comes from.
        far = delta**2 * d11 / (d11 * d22 - a * (delta - a))
        rigid = np.where(a > 0, delta * d11 / np.where(a > 0, a, 1.0), np.inf)
    pos = d12 > 0
    zero = np.zeros_like(a)
    d1 = np.where(pos, rigid, far)
    d2 = np.where(pos, zero, near)
    d3 = np.where(pos, near, zero)
    d4 = np.where(pos, far, rigid)
    return d1, d2, d3, d4


def _series(p: FloatArray, q: FloatArray) -> FloatArray:
    """p q/(p + q) for conductances in [0, inf]: inf in series with q is q; 0 in series is 0."""
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(np.isinf(p), q, np.where(np.isinf(q), p, p * q / (p + q)))
    return np.where((p == 0) | (q == 0), 0.0, s)


def _divider(p: FloatArray, q: FloatArray) -> FloatArray:
    """p/(p + q): the node velocity (in units of u) of X --p-- node --q-- G; a rigid q pins it (0)."""
    with np.errstate(invalid="ignore"):
        r = np.where(np.isinf(q), 0.0, np.where(np.isinf(p), 1.0, p / (p + q)))
    return r


def d_dagger(
    delta: float, d1: ArrayLike, d2: ArrayLike, d3: ArrayLike, d4: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Eq. 42 (off-diagonals corrected, see module docstring): returns (Dd11, Dd12, Dd21, Dd22).

    Vectorized over the d_i; infinite dampers (rigid links, D12 == 0) are taken by their limits.
    """
    p1, p2, p3, p4 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (d1, d2, d3, d4)))
    dd11 = _series(p1, p3) + _series(p2, p4)
    dd12 = delta * (_divider(p3, p1) - _divider(p2, p4))
    with np.errstate(divide="ignore"):
        dd22 = delta**2 * (1.0 / (p1 + p3) + 1.0 / (p2 + p4))  # 1/inf = 0 is the rigid limit
    return dd11, dd12, -dd12, dd22


@dataclass(frozen=True, eq=False)
class Realization:
    """Spring K = delta^2/M2 and damper schedules d1..d4 at the samples t (Proposition 1).

    ``D11, D12, D22`` are kept so that :func:`simulate_mechanism` can rebuild the schedules between
    samples. The spring force is ``f = delta v2`` (see :meth:`spring_force`).
    """

    t: FloatArray
    D11: FloatArray
    D12: FloatArray
    D22: FloatArray
    M2: float
    delta: float
    K: float
    d1: FloatArray
    d2: FloatArray
    d3: FloatArray
    d4: FloatArray
    report: Assumption2Report

    def spring_force(self, v2: ArrayLike) -> FloatArray:
        """Spring compressive force f matching flywheel velocity v2: ``f = delta v2`` (f' = f/delta = v2)."""
        return self.delta * np.asarray(v2, dtype=float)

    def flywheel_velocity(self, f: ArrayLike) -> FloatArray:
        """Inverse map, ``v2 = f/delta``."""
        return np.asarray(f, dtype=float) / self.delta


def realize(
    t: ArrayLike,
    D11: ArrayLike,
    D12: ArrayLike,
    D22: ArrayLike,
    M2: float,
    delta: float | None = None,
) -> Realization:
    """Proposition 1: constant spring K = delta^2/M2 and dampers d1..d4(t) with Ddag(t) = D(t).

    ``delta=None`` takes the report's geometric-mean choice. A given delta must lie strictly inside
    eq. 40's interval at every sample (on its ends a damper becomes rigid, which is supported only for
    the D12 = 0 link). Raises :class:`RealizationError` carrying :meth:`Assumption2Report.explain`.
    """
    tt = _as_1d("t", t)
    if tt.size > 1 and not np.all(np.diff(tt) > 0):
        raise ValueError("t must be strictly increasing")
    if not (np.isfinite(M2) and M2 > 0):
        raise ValueError(f"M2 must be a positive flywheel inertia, got {M2}")
    report = check_assumption2(D11, D12, D22, t=tt)
    if not report.holds:
        raise RealizationError("Assumption 2 (eq. 41) fails:\n" + report.explain())
    d11, d12, d22 = (np.asarray(x, dtype=float) for x in (D11, D12, D22))
    if delta is None:
        delta = report.delta
    assert delta is not None
    delta = float(delta)
    if not (report.max_abs_D12 < delta < report.min_ratio) or not delta > 0:
        raise RealizationError(
            f"delta = {delta:.6g} is not strictly inside ({report.max_abs_D12:.6g}, {report.min_ratio:.6g}) "
            "(eq. 40): a damper would be infinite or negative.\n" + report.explain()
        )
    ds = proposition1(delta, d11, d12, d22)
    return Realization(
        t=_readonly(tt),
        D11=_readonly(d11),
        D12=_readonly(d12),
        D22=_readonly(d22),
        M2=float(M2),
        delta=delta,
        K=delta**2 / float(M2),
        d1=_readonly(ds[0]),
        d2=_readonly(ds[1]),
        d3=_readonly(ds[2]),
        d4=_readonly(ds[3]),
        report=report,
    )


# ------------------------------------------------------------------------------------ the mechanism


@dataclass(frozen=True)
class _Nodes:
    """Solution of the force balance of the massless nodes a, b for given (u, f, d1..d4)."""

    va: FloatArray
    vb: FloatArray
    T: FloatArray  # force on the machine
    fdot_over_K: FloatArray  # spring compression rate v_a - v_b
    diss: FloatArray  # (4, ...) d_i (velocity across d_i)^2; a rigid link dissipates nothing


def _solve_nodes(u: FloatArray, f: FloatArray, d: tuple[FloatArray, ...]) -> _Nodes:
    d1, d2, d3, d4 = d
    # Node a: d3 (u - va) = d1 va + f;  node b: d2 (u - vb) + f = d4 vb.  A rigid (inf) ground-side
    # damper pins its node (v = 0): x/inf = 0 gives that limit directly since the near dampers are finite.
    va = (d3 * u - f) / (d1 + d3)
    vb = (d2 * u + f) / (d2 + d4)
    T = -(d3 * (u - va) + d2 * (u - vb))

    def _p(d: FloatArray, dv: FloatArray) -> FloatArray:
        # A rigid link carries force at zero relative velocity: it dissipates nothing (and inf*0 = nan).
        return np.where(np.isinf(d), 0.0, d) * dv * dv

    diss = np.stack([_p(d1, va), _p(d2, u - vb), _p(d3, u - va), _p(d4, vb)])
    return _Nodes(va=va, vb=vb, T=T, fdot_over_K=va - vb, diss=diss)


def _schedule(real: Realization) -> Callable[[float], tuple[FloatArray, ...]]:
    """Damper schedules between samples: Proposition 1 applied to a cubic interpolant of D(t).

    The d_i themselves are not interpolated: they jump where D12 changes sign (the realization switches
    branch) and d1 or d4 is unbounded as D12 -> 0, so interpolating them would break Ddag = D between
    samples. D(t) is smooth; this is also what the damper tuner of the hardware would do in real time.
    """
    if real.t.size < 2:
        raise ValueError("the realization needs at least two samples to be simulated")
    spl = CubicSpline(real.t, np.stack([real.D11, real.D12, real.D22], axis=-1))
    lo, hi = real.report.max_abs_D12, real.report.min_ratio

    def sched(tau: float | FloatArray) -> tuple[FloatArray, ...]:
        d11, d12, d22 = np.moveaxis(spl(tau), -1, 0)
        a = np.abs(d12)
        ok = (d11 > 0) & (d22 > 0) & (a < real.delta) & (d11 * d22 - a * (real.delta - a) > 0)
        if not np.all(ok):
            bad = float(np.asarray(tau).flat[int(np.argmin(ok.ravel()))])
            raise RealizationError(
                f"the interpolated D(t = {bad:.6g}) leaves Assumption 2 for delta = {real.delta:.6g} "
                f"(sampled bounds {lo:.6g} < delta < {hi:.6g}); sample D(t) more densely."
            )
        return proposition1(real.delta, d11, d12, d22)

    return sched


def _integrate(
    t: ArrayLike,
    xdot: ArrayLike,
    real: Realization,
    f0: float,
    *,
    energy: bool,
    rtol: float,
    method: str,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Integrate the spring force (and, if ``energy``, the input work and dissipated energy)."""
    tt = _as_1d("t", t)
    u_s = _as_1d("xdot", xdot)
    if u_s.size != tt.size or tt.size < 2 or not np.all(np.diff(tt) > 0):
        raise ValueError("t and xdot must be equal-length (>= 2), with t strictly increasing")
    # Tiny tolerance on the span: the engine's t and the realization's t may be the same array.
    if tt[0] < real.t[0] - 1e-12 * abs(real.t[0]) or tt[-1] > real.t[-1] + 1e-12 * abs(real.t[-1]):
        raise ValueError("t must lie within the realization's time span")
    u_spl = CubicSpline(tt, u_s)
    sched = _schedule(real)
    K = real.K

    def rhs(tau: float, y: FloatArray) -> FloatArray:
        u = u_spl(tau)
        nodes = _solve_nodes(u, np.asarray(y[0]), sched(tau))
        fdot = K * nodes.fdot_over_K
        if not energy:
            return np.array([fdot])
        return np.array([fdot, -nodes.T * u, nodes.diss.sum()])

    # Absolute tolerances on the natural scales: the force delta*|u| and the energy f^2/K.
    f_scale = max(abs(f0), real.delta * float(np.max(np.abs(u_s))), np.finfo(float).tiny)
    atol = [1e-3 * rtol * f_scale] + ([1e-3 * rtol * f_scale**2 / K] * 2 if energy else [])
    y0 = [f0, 0.0, 0.0] if energy else [f0]
    sol = solve_ivp(rhs, (tt[0], tt[-1]), y0, method=method, t_eval=tt, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"mechanism integration failed: {sol.message}")
    f = sol.y[0]
    # The mechanism's output: the node force balance at the samples, from its own state f.
    T = _solve_nodes(u_s, f, sched(tt)).T
    if energy:
        return T, f, sol.y[1:]
    return T, f, np.empty((0, tt.size))


def simulate_mechanism(
    t: ArrayLike,
    xdot: ArrayLike,
    realization: Realization,
    f0: float,
    *,
    rtol: float = 1e-10,
    method: str = "DOP853",
) -> tuple[FloatArray, FloatArray]:
    """Drive the Fig. 7 mechanism with xdot(t); return its output force T_mech and spring force f.

    The state f is integrated from ``fdot = K (v_a - v_b)`` with the node velocities of the damper
    network (not from D or the controller). ``f0 = delta v2(0)`` reproduces a controller started at
    v2(0) (:meth:`Realization.spring_force`). xdot is interpolated by a cubic spline; use
    ``method="Radau"`` if D22/M2 is large against the time span (the spring-damper mode is stiff).
    """
    T, f, _ = _integrate(t, xdot, realization, float(f0), energy=False, rtol=rtol, method=method)
    return T, f


@dataclass(frozen=True, eq=False)
class PowerBalance:
    """Energy account of the mechanism along a run (module docstring, "Energy").

    ``input_power = -T xdot`` is the power the machine delivers to the device; ``dissipation[i]`` is
    ``d_{i+1} (velocity across it)^2``; ``input_work`` and ``dissipated_energy`` are their time integrals
    (integrated with the state); ``residual = stored - stored[0] - (input_work - dissipated_energy)``.
    """

    t: FloatArray
    f: FloatArray
    T: FloatArray
    input_power: FloatArray
    dissipation: FloatArray
    stored_energy: FloatArray
    input_work: FloatArray
    dissipated_energy: FloatArray
    residual: FloatArray

    @property
    def energy_scale(self) -> float:
        """The largest energy exchanged along the run (stored, input or dissipated)."""
        return max(
            float(np.max(np.abs(self.stored_energy))),
            float(np.max(np.abs(self.input_work))),
            float(np.max(self.dissipated_energy)),
            np.finfo(float).tiny,
        )

    @property
    def max_relative_residual(self) -> float:
        """max |residual| / :attr:`energy_scale`: zero up to the integration error."""
        return float(np.max(np.abs(self.residual))) / self.energy_scale

    def passive(self, rel_tol: float = 1e-8) -> bool:
        """Eq. 7 for the device: the energy it returns never exceeds what its spring held at t0.

        ``rel_tol`` (of :attr:`energy_scale`) absorbs the integration error.
        """
        return bool(np.all(self.input_work >= -self.stored_energy[0] - rel_tol * self.energy_scale))


def mechanism_power_balance(
    t: ArrayLike,
    xdot: ArrayLike,
    realization: Realization,
    f0: float,
    *,
    rtol: float = 1e-10,
    method: str = "DOP853",
) -> PowerBalance:
    """Simulate the mechanism and account for its energy: ``d/dt f^2/(2K) = -T xdot - sum d_i dv_i^2``."""
    tt = np.asarray(t, dtype=float)
    u = np.asarray(xdot, dtype=float)
    T, f, (w_in, w_diss) = _integrate(tt, u, realization, float(f0), energy=True, rtol=rtol, method=method)
    nodes = _solve_nodes(u, f, _schedule(realization)(tt))
    stored = f**2 / (2.0 * realization.K)
    return PowerBalance(
        t=_readonly(tt),
        f=_readonly(f),
        T=_readonly(T),
        input_power=_readonly(-T * u),
        dissipation=_readonly(nodes.diss),
        stored_energy=_readonly(stored),
        input_work=_readonly(w_in),
        dissipated_energy=_readonly(w_diss),
        residual=_readonly(stored - stored[0] - (w_in - w_diss)),
    )
