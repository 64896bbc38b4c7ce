"""Kapadia, Tatlicioglu & Dawson (2009), Sec. VI in simulation, and what the paper's claims extend to.

The paper's run (built-in ``kapadia-sec6``): J = 1 kg m^2, tau = 16 exp(-0.1 qd), ks = 5, beta1 + beta2 = 2,
rho = 1, zero initial conditions; Figs. 1-5. Its claims, checked as numbers: the desired velocity settles at
the optimum rho/a = 10 rad/s (Fig. 2, eq. 25), the velocity error goes to zero (Fig. 3, Theorem 1), and the
machine stays passive (Theorem 2). Beyond the paper: the controller does not know J (the same
design on machines of 0.3 and 3 kg m^2); the search is the truth's optimum for any user, not only the
exponential one (an affine Hill user: rho/(rho+1) a/b; a position-dependent one: the set-point of the
largest average power; rho = 2: 2/a); and what the passivity guarantee does not cover, a user who brakes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from smartgym.reproductions.common import check, paper_figures, run_all, variant, write_index

BASE = "kapadia-sec6"
TOLERANCE = 0.01  # the acceptance tolerance: 1% on the final set-point
PAPER_FIGURES = (
    ("fig1_user_torque", "rise_user_torque"),
    ("fig2_desired_velocity", "rise_desired_velocity"),
    ("fig3_velocity_error", "rise_velocity_error"),
    ("fig4_control_input", "rise_control_input"),
    ("fig5_user_velocity", "rise_user_velocity"),
    ("search", "extremum_search"),
)


def scenarios() -> list:
    """The paper's run, two machines the controller does not know, three other users, and a braking user."""
    out = [variant(BASE, "paper", "Sec. VI: the paper's machine, user and gains", {})]
    for j in (0.3, 3.0):
        out.append(
            variant(
                BASE,
                f"inertia-{j:g}",
                f"the same controller on a machine of J = {j:g} kg m^2 (Theorem 1 needs no knowledge of J)",
                # eq. 21's bound, sufficient only, fails for the heavier machine: reported, not refused
                {"machine": {"_merge": True, "inertia": j}, "controller": {"_merge": True, "gain_condition": "report"}},
            )
        )
    out.append(
        variant(
            BASE,
            "affine-user",
            "an affine Hill user tau = 20 - 4 qd: the optimum of tau qd is a/2b = 2.5 rad/s (Part I eq. 6)",
            {
                "user": {"kind": "hill", "a": 20.0, "b": 4.0},
                "reference": {"_merge": True, "bracket": [0.5, 4.5]},
            },
        )
    )
    longer = {"_merge": True, "duration": 600.0}  # more experiments: a flatter or wider peak
    out.append(
        variant(
            BASE,
            "position-dependent-user",
            "a Hill user whose strength varies with the angle, a = 20 + 4 cos x, b = 4 + 0.5 cos x: the best "
            "set-point maximizes the power averaged over the turn",
            {
                "user": {"kind": "hill", "a": {"cos": [20.0, 4.0]}, "b": {"cos": [4.0, 0.5]}},
                "reference": {"_merge": True, "bracket": [0.5, 4.5]},
                "simulation": longer,
            },
        )
    )
    out.append(
        variant(
            BASE,
            "rho-2",
            "the criterion tau qd^2 (rho = 2) on the paper's user: its optimum is rho/a = 20 rad/s (eq. 25)",
            {"objective": {"rho": 2.0}, "reference": {"_merge": True, "bracket": [1.0, 40.0]}, "simulation": longer},
        )
    )
    out.append(
        variant(
            BASE,
            "braking-user",
            "a user who brakes, tau = -2 qd: eq. 2 (tau >= 0) fails, and so does the passivity it implies",
            {"user": {"kind": "damper", "c": 2.0}, "simulation": {"_merge": True, "duration": 60.0}},
        )
    )
    return out


def reproduce(outdir: Path, progress=None) -> dict:
    """Run, check and save the Kapadia et al. reproduction into outdir."""
    by = run_all(scenarios(), progress)  # each run simulated when a check first asks for it
    checks = []
    for name in ("paper", "inertia-0.3", "inertia-3", "affine-user", "position-dependent-user", "rho-2"):
        s = by[name].summary
        ex, tr = s["extremum"], s["tracking"]
        checks.append(
            check(
                f"{name}: the online search ends within 1% of the true optimum",
                ex["done"] and ex["final_setpoint_error"] < TOLERANCE,
                f"final set-point {ex['final_setpoint']:.4f} rad/s, true optimum {ex['optimum_true']:.4f} rad/s "
                f"({100 * ex['final_setpoint_error']:.3f}%), {len(ex['evaluations'])} experiments",
            )
        )
        checks.append(
            check(
                f"{name}: velocity tracking converges (Theorem 1: e -> 0)",
                tr["e1_rms_final"] < 1e-3,
                f"rms e over the last {tr['final_window_s']:.0f} s = {tr['e1_rms_final']:.2e} rad/s "
                f"(max {tr['e1_max_abs_final']:.2e})",
            )
        )
    p = by["paper"].summary["passivity"]
    checks.append(
        check(
            "paper: passive, int tau qd >= -c^2 (eq. 4, Theorem 2), with its premise tau >= 0 (eq. 2)",
            p["passive"] and p["premise"]["tau_nonnegative"],
            f"margin {p['margin']:.4g} J; min tau = {p['premise']['tau_min']:.4g} N m",
        )
    )
    t1 = by["paper"].summary["theorem1"]
    checks.append(
        check(
            "paper: Theorem 1's gain condition beta1 > zeta1 + zeta2 (eq. 21) holds for the set-point filter",
            t1["holds"],
            f"beta = {t1['beta']:.3g} > zeta1 + zeta2 = {t1['zeta1']:.3g} + {t1['zeta2']:.3g} "
            f"(J <= {t1['inertia_bound']:g} kg m^2, set-point steps <= {t1['max_setpoint_step']:g} rad/s)",
        )
    )
    b = by["braking-user"].summary["passivity"]
    checks.append(
        check(
            "braking user: outside the guarantee (tau < 0), the ledger shows the machine feeding the user",
            (not b["premise"]["tau_nonnegative"]) and (not b["passive"]),
            f"min tau = {b['premise']['tau_min']:.3g} N m; int tau qd reaches {b['min_supplied_energy']:.4g} J "
            f"< -c^2 = {-b['initial_stored_energy']:.4g} J",
        )
    )
    figures = paper_figures(by["paper"], PAPER_FIGURES)
    figures["inertia_velocity_error"] = _inertia_figure(by)
    figures["searches"] = _search_figure(by)
    return write_index(
        outdir, "Kapadia, Tatlicioglu & Dawson 2009, Sec. VI in simulation", list(by.values()), checks, figures
    )


def _inertia_figure(by: dict) -> Figure:
    fig = Figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.add_subplot()
    for style, name in zip(("-", "--", ":"), ("inertia-0.3", "paper", "inertia-3"), strict=True):
        df = by[name].timeseries
        j = by[name].scenario.data["machine"]["inertia"]
        ax.semilogy(
            df.t[::50], np.maximum(np.abs(df.e1[::50]), 1e-12), "k" + style, lw=0.9, label=f"J = {j:g} kg m$^2$"
        )
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"$|e| = |\dot q - \dot q_d|$ (rad/s)")
    ax.legend(title="one controller (ks = 5, beta = 2), three machines")
    ax.grid(True, color="0.85")
    return fig


def _search_figure(by: dict) -> Figure:
    fig = Figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.add_subplot()
    names = ("paper", "affine-user", "position-dependent-user", "rho-2")
    for marker, name in zip("osD^", names, strict=True):
        ex = by[name].summary["extremum"]
        err = [abs(e["setpoint"] - ex["optimum_true"]) / ex["optimum_true"] for e in ex["evaluations"]]
        ax.semilogy(range(1, len(err) + 1), np.maximum(err, 1e-9), "k-", marker=marker, mfc="white", lw=0.8,
                    label=name)  # fmt: skip
    ax.axhline(TOLERANCE, color="0.55", ls="--", label="1%")
    ax.set_xlabel("experiment")
    ax.set_ylabel("|set-point - optimum| / optimum")
    ax.legend()
    ax.grid(True, color="0.85")
    return fig


__all__ = ["reproduce", "scenarios"]
