"""Li & Horowitz 1997, Part II, Sec. V in simulation: the self-optimizing controller on an arm-crank user.

The paper's experiment: rho = 1, the stochastic supervisor (eq. 36), V_high = 6 rad/s, V_low = 2.5 rad/s,
a subject "instructed to exercise at a constant effort level". Here the subject is the built-in
``crank-part2`` user: a(x) = 36 + 6 cos x + 3 sin x N m, b(x) = 4 + 0.3 cos x N m s/rad (a peak power
a^2/4b of about 80 W at 3.9-5.0 rad/s, within the 20-300 W of arm cranking), whose effort wanders within 3%
below 0.1 Hz. The paper gives no numbers, only Figs. 3-8; in simulation the truth is known, so the checks
are numbers: the estimates against the truth, the achieved velocity against the true optimum, training
becoming rarer, passivity, the observer, and (the second built-in scenario) a change of effort sending the
supervisor back to training.

"Training less and less often" (Fig. 3) is a statement about a random process (eq. 36 draws zeta_k): one
run shows it or not by chance. So besides the main run, the same scenario runs with eight other seeds (the
seed drives both the supervisor's draws and the user's fluctuation) and the check is on their total.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.signal import lfilter

from smartgym.reproductions.common import check, run_all, variant, write_index
from smartgym.results.figures import render_figures
from smartgym.scenarios import builtin_path, load_scenario
from smartgym.simulate import simulate

MAIN = "crank-part2"
FATIGUE = "crank-part2-fatigue"
ENSEMBLE_SEEDS = tuple(range(11, 19))
#: the paper's Figs. 3-8 and the supervisor's record, as the per-run report draws them
PAPER_FIGURES = (
    ("fig3_reference_modes", "reference_modes"),
    ("fig4_velocity_tracking", "velocity_tracking"),
    ("fig5_force_velocity", "force_velocity"),
    ("fig6_hill_parameters", "hill_parameters"),
    ("fig7_hill_surfaces", "hill_surfaces"),
    ("fig8_optimal_velocity", "optimal_velocity"),
    ("supervisor", "supervisor"),
)
TOLERANCE = 0.02  # the acceptance tolerance: 2% on a, b and on the velocity against V*


def scenarios() -> list:
    """The saved runs: the experiment of Sec. V, and the same user tiring by 20% at t = 150 s."""
    main = variant(MAIN, "experiment", "Sec. V: the self-optimizing controller on an arm-crank user", {})
    fatigue = variant(FATIGUE, "fatigue", "Sec. IV-C: the user's effort drops to 80% at t = 150 s", {})
    return [main, fatigue]


def ensemble_scenario(seed: int):
    """The experiment with another seed: of the run, of the user's fluctuation and of the supervisor's draws
    (the loaded scenario holds each seed resolved, so all three are set)."""
    data = load_scenario(builtin_path(MAIN)).data
    user = {**data["user"], "effort": {**data["user"]["effort"], "seed": seed}}
    controller = {**data["controller"], "supervisor": {**data["controller"]["supervisor"], "seed": seed}}
    changes = {"simulation": {"_merge": True, "seed": seed}, "user": user, "controller": controller}
    return variant(MAIN, f"seed-{seed}", f"Sec. V with seed {seed}", changes)


def reproduce(outdir: Path, progress=None) -> dict:
    """Run, check and save the Part II reproduction into outdir."""
    n_total = 2 + len(ENSEMBLE_SEEDS)
    main_progress = None if progress is None else (lambda f: progress(f * 2 / n_total))
    results = run_all(scenarios(), main_progress)
    by = {r.name: r for r in results}
    ensemble = []
    for i, seed in enumerate(ENSEMBLE_SEEDS):
        sub = None if progress is None else (lambda f, i=i: progress((2 + i + f) / n_total))
        ensemble.append((seed, simulate(ensemble_scenario(seed), progress=sub).summary))
    checks = _experiment_checks(by["experiment"]) + _ensemble_checks(ensemble) + _fatigue_checks(by["fatigue"])
    figures = {name: fig for name, fig in _paper_figures(by["experiment"]).items()}
    figures["ensemble_training_times"] = _ensemble_figure(ensemble, by["experiment"].summary)
    figures["fatigue_reference_modes"] = render_figures(by["fatigue"], ["reference_modes"])["reference_modes"]
    figures["fatigue_hill_parameters"] = render_figures(by["fatigue"], ["hill_parameters"])["hill_parameters"]
    title = "Li & Horowitz 1997, Part II, Sec. V in simulation"
    return write_index(outdir, title, results, checks, figures, {"ensemble.csv": _ensemble_csv(ensemble)})


# -- checks -----------------------------------------------------------------------------------------------
def _halves(summary: dict) -> tuple[int, int]:
    sup = summary["supervisor"]
    return int(sup["training_phases_first_half"]), int(sup["training_phases_second_half"])


def _experiment_checks(r) -> list[dict]:
    s = r.summary
    err, opt = s["estimate_errors"], s["optimality"]
    first, second = _halves(s)
    v_err = opt.get("velocity_error_vs_v_star_true_max", math.inf)
    obs = observer_error(r)
    p = s["passivity"]
    starts = ", ".join(f"{t:.0f}" for t in s["supervisor"]["training_starts"])
    return [
        check(
            "experiment: a_hat and b_hat within 2% of the truth everywhere on the circle (Figs. 6-7)",
            err["a"] < TOLERANCE and err["b"] < TOLERANCE,
            f"max over 64 angles of |a_hat - a|/a = {100 * err['a']:.2f}%, |b_hat - b|/b = {100 * err['b']:.2f}%",
        ),
        check(
            "experiment: velocity in the last control phase within 2% of the true V*(x) = a/2b (Fig. 8)",
            v_err < TOLERANCE,
            f"max |xdot - V*|/V* = {100 * v_err:.2f}% over "
            f"{opt.get('last_control_start', math.nan):.0f}-{opt.get('last_control_end', math.nan):.0f} s",
        ),
        check(
            "experiment: fewer training phases in the second half of the run than in the first (Fig. 3)",
            second < first,
            f"{first} in the first half, {second} in the second; training started at t = {starts} s",
        ),
        check(
            "experiment: the force observer (eqs. 11-12, corrected) follows the filtered user force",
            obs < 0.01,
            f"RMS |F_observed - lambda/(s+lambda) F| / RMS F = {obs:.2e}",
        ),
        check(
            "experiment: passive, int F xd >= -stored(0) (Part II Theorem 1.1)",
            p["passive"],
            f"margin {p['margin']:.4g} J",
        ),
    ]


def _more_in_second(seeds: list[int]) -> str:
    """Which seeds trained more in the second half than in the first, as a sentence."""
    if not seeds:
        return "no seed trained more in the second half than in the first"
    which = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {', '.join(map(str, seeds))}"
    return f"{which} trained more in the second half than in the first"


def _ensemble_checks(ensemble: list) -> list[dict]:
    first = sum(_halves(s)[0] for _, s in ensemble)
    second = sum(_halves(s)[1] for _, s in ensemble)
    worse = [seed for seed, s in ensemble if _halves(s)[1] > _halves(s)[0]]
    worst_a = max(s["estimate_errors"]["a"] for _, s in ensemble)
    worst_b = max(s["estimate_errors"]["b"] for _, s in ensemble)
    return [
        check(
            f"{len(ensemble)} more seeds: training becomes rarer, in total over the seeds (Theorem 2, eq. 36)",
            second < first,
            f"{first} training phases in the first halves, {second} in the second; {_more_in_second(worse)}",
        ),
        check(
            f"{len(ensemble)} more seeds: a_hat and b_hat within 2% of the truth at the end of every run",
            worst_a < TOLERANCE and worst_b < TOLERANCE,
            f"worst over the seeds: a {100 * worst_a:.2f}%, b {100 * worst_b:.2f}%",
        ),
    ]


def _fatigue_checks(r) -> list[dict]:
    s = r.summary
    effort = r.scenario.data["user"]["effort"]
    t_change, factor = float(effort["at"]), float(effort["factor"])
    starts = [t for t in s["supervisor"]["training_starts"] if t > t_change]
    # summary["estimates"] holds the truth at the end of the run: the surface times the effort then
    a_err, b_err = s["estimate_errors"]["a"], s["estimate_errors"]["b"]
    return [
        check(
            f"fatigue: the supervisor goes back to training after the effort drops at t = {t_change:g} s (g1, eq. 34)",
            len(starts) > 0,
            f"training started again at t = {', '.join(f'{t:.1f}' for t in starts) or 'never'} s",
        ),
        check(
            f"fatigue: the estimates converge to the tired user's surface ({factor:g} a, {factor:g} b) within 2%",
            a_err < TOLERANCE and b_err < TOLERANCE,
            f"max |a_hat - {factor:g} a|/({factor:g} a) = {100 * a_err:.2f}%, b: {100 * b_err:.2f}%",
        ),
        check("fatigue: passive", s["passivity"]["passive"], f"margin {s['passivity']['margin']:.4g} J"),
    ]


def observer_error(r) -> float:
    """RMS of the observer's output against the true force through the same filter lambda/(s + lambda),
    relative to the RMS force, after the filter's start-up (5/lambda)."""
    df = r.timeseries
    lam = float(r.scenario.data["controller"]["adaptation"]["observer_rate"])
    t, f = df.t.to_numpy(), df.user_force.to_numpy()
    h = float(t[1] - t[0])
    # the exact discretization of the first-order filter for a force linear between samples,
    # ff[i] = e ff[i-1] + c0 f[i-1] + c1 f[i]; its start (ff[0] = c1 f[0], not 0) is long past at 5/lambda
    e = math.exp(-lam * h)
    c1 = 1.0 - (1.0 - e) / (lam * h)
    ff = lfilter([c1, (1.0 - e) - c1], [1.0, -e], f)
    keep = t > 5.0 / lam
    diff = df.observed_force.to_numpy()[keep] - ff[keep]
    return float(np.sqrt(np.mean(diff**2)) / np.sqrt(np.mean(f[keep] ** 2)))


# -- figures ----------------------------------------------------------------------------------------------
def _paper_figures(r) -> dict[str, Figure]:
    rendered = render_figures(r, [name for _, name in PAPER_FIGURES])
    return {label: rendered[name] for label, name in PAPER_FIGURES if name in rendered}


def _ensemble_figure(ensemble: list, main: dict) -> Figure:
    fig = Figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.add_subplot()
    rows = [("experiment", main)] + [(f"seed {seed}", s) for seed, s in ensemble]
    for i, (_, s) in enumerate(rows):
        starts = s["supervisor"]["training_starts"]
        ax.plot(starts, [i] * len(starts), "|", color="k", ms=12, mew=2)
    duration = float(main["duration"]) if "duration" in main else None
    if duration:
        ax.axvline(0.5 * duration, color="0.6", ls="--", label="half of the run")
        ax.legend(loc="lower right")
    ax.set_yticks(range(len(rows)), [label for label, _ in rows])
    ax.set_xlabel("time t (s)")
    ax.set_title("start of each training phase (the supervisor of eq. 36)", fontsize="medium")
    ax.grid(True, axis="x", color="0.85")
    return fig


def _ensemble_csv(ensemble: list) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["seed", "training_phases", "first_half", "second_half", "a_error", "b_error",
                "velocity_error_max", "training_starts_s"])  # fmt: skip
    for seed, s in ensemble:
        first, second = _halves(s)
        opt = s["optimality"]
        w.writerow([
            seed, first + second, first, second, s["estimate_errors"]["a"], s["estimate_errors"]["b"],
            opt.get("velocity_error_vs_v_star_true_max", ""),
            " ".join(f"{t:.3f}" for t in s["supervisor"]["training_starts"]),
        ])  # fmt: skip
    return buf.getvalue()


__all__ = ["reproduce", "scenarios", "observer_error"]
