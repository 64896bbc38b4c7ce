"""Li & Horowitz 1997, Part I, in simulation: Theorem 1, Theorem 2 and passivity.

The machine and user are the built-in arm crank (``crank-part1``): M(x) = 0.5 + 0.08 cos x + 0.03 sin x
kg m^2, within the 0.1-1 kg m^2 of a crank link plus a user's arm (Part I Fig. 2 and ref. [6],
Zatsiorsky & Seluyanov's segment inertias: forearm and hand about 0.07 kg m^2 about the elbow, the upper
arm and the linkage's reflected inertia adding the rest); a(x) = 20 + 4 cos x + 2 sin x N m and
b(x) = 4 + 0.5 cos x N m s/rad, so that V*(x) = a/2b lies at 2.2-2.8 rad/s, between the V_low = 2.5 and
V_high = 6 rad/s that Part II's experiment (Sec. V) uses to bracket its subject's optimum.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from smartgym.realization import realize, simulate_mechanism
from smartgym.reproductions.common import check, run_all, variant, write_index

BASE = "crank-part1"
HILL = {"kind": "hill", "a": {"cos": [20.0, 4.0], "sin": [2.0]}, "b": {"cos": [4.0, 0.5]}}
FIELD = {"kind": "field", "v": {"cos": [2.5, 0.3], "sin": [0.2]}}


def scenarios() -> list:
    """The runs: Theorem 1 from two starts, Theorem 2 from two starts, passivity for two non-Hill users."""
    sim = {"duration": 20.0, "mode": "continuous", "control_rate": 1000.0}
    out = [
        variant(
            BASE,
            f"theorem1-xdot0-{v0:g}",
            f"Theorem 1: PVFC, no user force, start at xdot = {v0:g} rad/s and v2 = {f0:g} rad/s",
            {
                "simulation": sim,
                "user": {"kind": "damper", "c": 0.0},
                "reference": FIELD,
                "controller": {"kind": "pvfc", "flywheel_inertia": 1.0, "gamma": 2.0, "flywheel_v0": f0},
                "machine": {"_merge": True, "xdot0": v0},
            },
        )
        for v0, f0 in ((0.5, 1.0), (3.0, 0.2))
    ]
    out += [
        variant(
            BASE,
            f"theorem2-xdot0-{v0:g}",
            f"Theorem 2: dynamic damping with the user it was designed for, start at {v0:g} rad/s",
            {"simulation": {**sim, "duration": 10.0}, "machine": {"_merge": True, "xdot0": v0}},
        )
        for v0 in (0.5, 5.0)
    ]
    out += [
        variant(
            BASE,
            "passivity-braking",
            "Passivity: a user who brakes (F = -3 xd) against the controller designed for the Hill user",
            {"simulation": sim, "user": {"kind": "damper", "c": 3.0}, "controller": _dd_with_hill()},
        ),
        variant(
            BASE,
            "passivity-random",
            "Passivity: a random force (40 N m, 2 Hz) against the controller designed for the Hill user",
            {
                "simulation": sim,
                "user": {"kind": "random", "amplitude": 40.0, "bandwidth": 2.0, "seed": 7},
                "controller": _dd_with_hill(),
            },
        ),
    ]
    return out


def _dd_with_hill() -> dict:
    return {"kind": "dynamic_damping", "flywheel_inertia": 1.0, "gamma": 1.0, "hill": HILL}


def reproduce(outdir: Path, progress=None) -> dict:
    """Run, check and save the Part I reproduction into outdir."""
    by = run_all(scenarios(), progress)  # each run simulated when a check first asks for it
    checks = []
    for r in by.values():
        s = r.summary
        if r.name.startswith("theorem1"):
            t1 = s["theorem1"]
            checks.append(
                check(
                    f"{r.name}: kinetic energy conserved and v_a -> beta V_a (Theorem 1)",
                    t1["energy_drift_relative"] < 1e-8 and t1["e_beta_final"] < 1e-6 * max(1.0, t1["e_beta_initial"]),
                    f"beta = {t1['beta']:.4f}, relative energy drift {t1['energy_drift_relative']:.2e}, "
                    f"|e_beta| {t1['e_beta_initial']:.3g} -> {t1['e_beta_final']:.2e}",
                )
            )
        elif r.name.startswith("theorem2"):
            t2 = s["theorem2"]
            checks.append(
                check(
                    f"{r.name}: error decays at least at zeta/2 (Theorem 2.3)",
                    t2["bound_holds"] and t2["measured_rate"] >= t2["bound_rate"],
                    f"zeta/2 = {t2['bound_rate']:.3f} 1/s, measured {t2['measured_rate']:.3f} 1/s, "
                    f"worst ratio to the bound {t2['worst_ratio_to_bound']:.3f}",
                )
            )
        else:
            p = s["passivity"]
            checks.append(
                check(
                    f"{r.name}: int F xd >= -stored(0) (eq. 7, Theorem 2.1)",
                    p["passive"],
                    f"margin {p['margin']:.4g} J (min supplied {p['min_supplied_energy']:.4g} J, "
                    f"initial stored {p['initial_stored_energy']:.4g} J)",
                )
            )
    realization = _realization(by["theorem2-xdot0-5"])
    checks.append(realization["check"])
    figures = {
        "theorem1": _theorem1_figure(by),
        "theorem2": _theorem2_figure(by),
        "passivity": _passivity_figure(by),
        "realization": realization["figure"],
    }
    return write_index(outdir, "Li & Horowitz 1997, Part I, in simulation", list(by.values()), checks, figures)


def _realization(r) -> dict:
    """Sec. IV, Proposition 1: the spring-and-dampers mechanism of Fig. 7, scheduled from the run's D(t)
    and driven by its xdot(t), reproduces the controller's torque."""
    df = r.timeseries.iloc[:4001]  # the first 4 s hold the transient, where D(t) moves most
    t = df.t.to_numpy()
    M2 = r.summary["design"]["flywheel_inertia"]
    real = realize(t, df.damping_D11.to_numpy(), df.damping_D12.to_numpy(), df.damping_D22.to_numpy(), M2)
    f0 = real.spring_force(df.flywheel_velocity.to_numpy()[0])
    torque, _ = simulate_mechanism(t, df.xdot.to_numpy(), real, f0)
    T = df.motor_torque.to_numpy()
    err = float(np.max(np.abs(torque - T)) / np.max(np.abs(T)))
    fig, ax = _axes("torque T (N m)")
    ax.plot(t, T, "k-", label="dynamic damping controller (eq. 35)")
    ax.plot(t[::50], torque[::50], "o", color="0.4", mfc="none", ms=4, label="spring + 4 dampers (Fig. 7)")
    ax.legend(title=f"K = {real.K:.3g} N m/rad, delta = {real.delta:.3g}")
    passed = real.report.holds and err < 1e-4
    detail = f"Assumption 2 holds: {real.report.holds}; K = {real.K:.4g}; max |T_mech - T| / max |T| = {err:.2e}"
    return {"check": check("passive realization reproduces the controller (Sec. IV, Prop. 1)", passed, detail),
            "figure": fig}  # fmt: skip


def _axes(ylabel: str):
    fig = Figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.add_subplot()
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, color="0.85")
    return fig, ax


STYLES = ("-", "--", "-.", ":")


def _theorem1_figure(by: dict) -> Figure:
    fig, ax = _axes(r"$\|v_a - \beta V_a\|$ (rad/s)")
    for style, (name, r) in zip(STYLES, ((n, r) for n, r in by.items() if n.startswith("theorem1")), strict=False):
        df, beta = r.timeseries, r.summary["theorem1"]["beta"]
        e = np.hypot(df.xdot - beta * df.v_desired, df.flywheel_velocity - beta * df.flywheel_v_desired)
        ax.semilogy(df.t, np.maximum(e, 1e-14), "k" + style, label=f"{name}, beta = {beta:.3f}")
    ax.legend()
    return fig


def _theorem2_figure(by: dict) -> Figure:
    fig, ax = _axes(r"$\|e\|_{M_a} = \sqrt{2W}$ ($\sqrt{J}$)")
    for style, (name, r) in zip(STYLES, ((n, r) for n, r in by.items() if n.startswith("theorem2")), strict=False):
        df, zeta = r.timeseries, r.summary["theorem2"]["zeta"]
        ax.semilogy(df.t, np.maximum(df.error_norm, 1e-14), "k" + style, label=f"{name}: measured")
        ax.semilogy(df.t, df.error_norm[0] * np.exp(-0.5 * zeta * df.t), color="0.55", ls=style, label="bound")
    ax.set_ylim(1e-10, None)
    ax.legend(title=r"bound: $\|e(0)\| e^{-\zeta t/2}$, $\zeta = P_{min}/\bar E$")
    return fig


def _passivity_figure(by: dict) -> Figure:
    fig, ax = _axes("energy (J)")
    for style, name in zip(STYLES, ("passivity-braking", "passivity-random"), strict=False):
        df = by[name].timeseries
        ax.plot(df.t, df.supplied_energy, "k" + style, label=f"{name}: supplied by the user")
        ax.axhline(-df.stored_energy[0], color="0.55", ls=style, label=f"{name}: -stored(0), the floor")
    ax.legend(fontsize="small")
    return fig


__all__ = ["reproduce", "scenarios"]
