"""``simulate(scenario) -> Result``: the one entry point from a scenario to a saved-able run."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd

from smartgym.build import Plan, build
from smartgym.engine import run
from smartgym.results import Result
from smartgym.results import summary as S
from smartgym.results import summary_part2 as P2
from smartgym.scenarios import Scenario, load_scenario
from smartgym.users import HillUser

GRID = 256


def run_plan(plan: Plan, progress: Callable[[float], None] | None = None):
    """The engine's run of a built plan (:func:`smartgym.build.build`), every setting from the plan: the
    :class:`~smartgym.engine.simulator.Trajectory`, without the summary."""
    return run(
        plan.loop,
        plan.duration,
        mode=plan.mode,
        control_rate=plan.control_rate,
        substeps=plan.substeps,
        x0=plan.x0,
        xdot0=plan.xdot0,
        progress=progress,
        torque_noise=plan.torque_noise,
        seed=plan.seed,
        record_every=plan.record_every,
        safety=plan.safety,
        faults=list(plan.faults),
    )


def simulate(scenario: Scenario | str, progress: Callable[[float], None] | None = None) -> Result:
    """Run a scenario (a :class:`Scenario` or the path of a TOML file) and summarize it."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    plan = build(scenario)
    traj = run_plan(plan, progress)
    df = pd.DataFrame(traj.data, columns=list(traj.columns), copy=False)
    if plan.loop.controller.kind == "self_optimizing":
        # categorical: the codes are the kernel's own, so the column costs no string per sample
        df["mode"] = pd.Categorical.from_codes((df["mode"].to_numpy() == 1.0).astype(np.int8), ["train", "control"])
        summary = summarize_part2(scenario, plan, df, traj.final_state)
    elif plan.loop.controller.kind == "rise":
        summary = summarize_rise(scenario, plan, df, traj.final_discrete_state)
    elif plan.loop.controller.kind == "icl_switched":
        df["active"] = pd.Categorical(np.where(df["active_code"].to_numpy() == 1.0, "fes", "motor"))
        summary = summarize_icl(scenario, plan, df, traj.final_discrete_state)
    else:
        summary = summarize(scenario, plan, df)
    if plan.safety is not None or plan.faults:
        from smartgym.results import summary_safety

        summary["safety"] = summary_safety.safety(plan, df, traj.io)
        stops = [e for e in summary["safety"]["events"] if e["cause"] not in ("reset", "start")]
        for key in ("theorem1", "theorem2"):
            if stops and isinstance(summary.get(key), dict) and "measured_rate" in summary[key]:
                summary[key]["note"] = (
                    f"the supervisor stopped the controller at t = {stops[0]['time']:g} s ({stops[0]['cause']}): "
                    "the theorem covers no run with a stop"
                )
    return Result(scenario, df, summary, fields(plan))


def _header(scenario: Scenario, plan: Plan) -> dict:
    """What every summary starts with: which scenario, controller and time settings."""
    return {
        "name": scenario.name,
        "controller": plan.loop.controller.kind,
        "mode": plan.mode,
        "duration": plan.duration,
        "control_rate": plan.control_rate,
    }


def _common(scenario: Scenario, plan: Plan, df: pd.DataFrame) -> dict:
    """What every run reports: passivity (Part I eq. 7), the energy ledger and the tracking error."""
    t = df["t"].to_numpy()
    col = {k: df[k].to_numpy() for k in ("supplied_energy", "stored_energy", "dissipated_energy", "motor_work")}
    out = _header(scenario, plan) | {
        "passivity": S.passivity(t, col["supplied_energy"], col["stored_energy"]),
        "ledger": S.ledger(col["supplied_energy"], col["stored_energy"], col["dissipated_energy"], col["motor_work"]),
        "tracking": S.tracking(t, df["e1"].to_numpy()),
    }
    limit = plan.loop.machine.torque_limit
    if math.isfinite(limit):
        out["saturated_samples"] = int(np.sum(np.abs(df["motor_torque"].to_numpy()) >= limit * (1 - 1e-12)))
    return out


def summarize_part2(scenario: Scenario, plan: Plan, df: pd.DataFrame, final_state: np.ndarray) -> dict:
    """The summary.json of a self-optimizing run (Part II): estimates, supervisor, optimality, headline."""
    from smartgym.controllers.self_optimizing_kernels import state_offsets
    from smartgym.engine.closed_loop import N_PLANT

    c = plan.loop.controller
    out = _common(scenario, plan, df)
    th = N_PLANT + state_offsets(c.n_params)[3]
    est = P2.estimates(c, df, final_state[th : th + c.n_params], plan.loop.user)
    sup = {"rule": c.supervisor.rule} | P2.phases(df["t"].to_numpy(), df["mode"])
    out |= {
        "design": {
            "flywheel_inertia": c.flywheel_inertia,
            "Ebar": c.energy,
            "gamma": c.gamma,
            "basis": {"kind": c.basis.kind, "size": c.basis.size},
            "theorem1_velocity_band": c.v_band,
            "narrowing": c.bounds.narrowing,
            "T_max": c.training.t_max,
        },
        "estimates": est,
        "snapshots": P2.snapshots(c, df, sup["control_starts"]),
        "supervisor": sup,
        "optimality": P2.optimality(df, est, settle=c.supervisor.spline_time + 2.0),
    }
    theta = final_state[th : th + c.n_params]
    truth_a = truth_b = None
    if "a_true" in est:
        out["estimate_errors"] = {
            "a": P2.relative_error(est["a_hat"], est["a_true"]),
            "b": P2.relative_error(est["b_hat"], est["b_true"]),
            "v_star": P2.relative_error(est["v_star_hat"], est["v_star_true"]),
        }
        truth_a, truth_b = P2.truth_functions(plan.loop.user, df)
        out["identification"] = P2.identification(c, theta, truth_a, truth_b)
        best = P2.best_fit(c, truth_a, truth_b)
        est["a_best"], est["b_best"] = best["a_best"], best["b_best"]
    out["pinned_bounds"] = P2.pinned(c, theta, truth_a, truth_b)
    out["headline"] = P2.headline(out)
    # what a person wants to know first: the identified strength curve, the optimal exercise and how
    # close the user came to it, how much training it took, and the energy ledger (passivity)
    out["figures"] = [
        "hill_parameters", "optimal_velocity", "reference_modes", "energy_ledger", "velocity_tracking",
        "force_velocity", "hill_surfaces", "supervisor", "tracking_error", "torques",
    ]  # fmt: skip
    return out


def summarize_rise(scenario: Scenario, plan: Plan, df: pd.DataFrame, q: np.ndarray) -> dict:
    """The summary.json of a RISE run (Kapadia et al.): Theorem 1's gain condition for the simulated machine's
    inertia (the bound the user of the check must supply on a real machine), passivity's premise tau >= 0,
    and the extremum search's experiments."""
    from smartgym.results import summary_rise as R

    c = plan.loop.controller
    out = _common(scenario, plan, df)
    inertia = plan.loop.machine.inertia_bounds()[1]
    out["design"] = {"ks": c.ks, "beta": c.beta, "rho": c.rho, "smoothing": c.reference.smoothing}
    out["theorem1"] = c.theorem1(inertia, plan.xdot0).as_dict()
    out["passivity"]["premise"] = R.user_torque_sign(df["user_force"].to_numpy())
    if c.searching:
        out["extremum"] = R.extremum(c, q, plan.loop.user, plan.duration)
    out["headline"] = R.headline(out)
    out["figures"] = [
        "rise_user_torque", "rise_desired_velocity", "rise_velocity_error", "rise_control_input",
        "rise_user_velocity", "extremum_search", "energy_ledger",
    ]  # fmt: skip
    return out


def summarize_icl(scenario: Scenario, plan: Plan, df: pd.DataFrame, q: np.ndarray) -> dict:
    """The summary.json of a switched FES/motor ICL run (Allen, Stubbs & Dixon): the tracking statistics beside
    the paper's, both estimators against the truth, the stacks, the stimulator's clipping, the ledger."""
    from smartgym.controllers.icl import true_parameters
    from smartgym.results import summary_icl as I

    c = plan.loop.controller
    muscle = plan.loop.user
    theta_e, theta_m = true_parameters(plan.loop.machine, muscle, c.k_m, plan.duration)
    b_m_min = muscle.least_effectiveness(plan.duration) * c.k_m
    out = _header(scenario, plan) | {
        "design": {
            "k1": c.k1,
            "k2": c.k2,
            "k3": c.k3,
            "k4": c.k4,
            "k_m": c.k_m,
            "alpha": c.alpha,
            "gamma_motor": list(c.gamma_motor),
            "gamma_fes": list(c.gamma_fes),
            "window": c.window,
            "stack_size": c.stack_size,
            "stack_interval": c.stack_interval,
            "eigen_threshold": c.eigen_threshold,
        },  # fmt: skip
        "theorem1": c.theorem1(b_m_min).as_dict(),
        "tracking": I.tracking(df),
        "parameter_estimates": I.estimates(df, theta_e, theta_m),
        "stacks": I.learning(I.with_identity_residuals(c.stack_report(q), c, q, theta_e, theta_m), df),
        "switching": I.switching(df),
        "stimulation": I.stimulation(df, c.pulse_width_max),
        "ledger": I.energy(df),
        "passivity": I.passivity(df),
    }
    out["headline"] = I.headline(out)
    out["figures"] = [
        "icl_tracking_errors", "icl_control_inputs", "icl_estimates", "icl_estimate_errors",
        "icl_min_eigenvalues", "icl_energy",
    ]  # fmt: skip
    return out


def summarize(scenario: Scenario, plan: Plan, df: pd.DataFrame) -> dict:
    """The summary.json of a Part I run: passivity, ledger, tracking, design, and the theorem it shows."""
    c = plan.loop.controller
    t = df["t"].to_numpy()
    out = _common(scenario, plan, df)
    out["design"] = {
        "flywheel_inertia": c.flywheel_inertia,
        "Ebar": c.energy,
        "gamma": c.gamma,
        "v_desired_min": c.assumption1.v_min,
        "v_desired_max": c.assumption1.v_max,
        "P_min": c.assumption1.p_min,
    }
    if c.kind == "dynamic_damping":
        out["theorem2"] = {"P_min": c.assumption1.p_min, "Ebar": c.energy} | S.decay(
            t, df["error_norm"].to_numpy(), c.zeta
        )
    else:
        out["theorem1"] = theorem1(df, c)
    return out


def theorem1(df: pd.DataFrame, c) -> dict:
    """Part I Theorem 1: with F = 0, kappa_a is conserved and v_a -> beta V_a, beta = sqrt(kappa_a/Ebar)."""
    kappa = df["stored_energy"].to_numpy()
    beta = math.sqrt(kappa[0] / c.energy)
    e1 = df["xdot"].to_numpy() - beta * df["v_desired"].to_numpy()
    e2 = df["flywheel_velocity"].to_numpy() - beta * df["flywheel_v_desired"].to_numpy()
    e_beta = np.hypot(e1, e2)
    # in Python floats: relative to an initial energy of a few 1e-310 J (a start from rest but for a subnormal
    # speed) the drift overflows to inf, which numpy's scalars would warn about
    drift, k0 = float(np.max(np.abs(kappa - kappa[0]))), float(kappa[0])
    return {
        "beta": beta,
        "energy_drift_relative": drift / k0 if k0 > 0 else 0.0,
        "e_beta_initial": float(e_beta[0]),
        "e_beta_final": float(e_beta[-1]),
    }


def fields(plan: Plan) -> dict[str, np.ndarray]:
    """Static curves for the figures: V_d, the user's true V* and Hill surface (when it has one)."""
    x = np.linspace(0.0, 2 * math.pi, GRID, endpoint=False)
    field = getattr(plan.loop.controller, "field", None)  # Part II has no fixed field
    out = {"x_grid": x} | ({"v_desired": field(x)} if field is not None else {})
    user = plan.loop.user
    if isinstance(user, HillUser):
        truth = user.without_effort()
        v_star = plan.objective.optimal_field(truth)(x)
        out["v_star"] = v_star
        hx = np.linspace(0.0, 2 * math.pi, 96)
        hv = np.linspace(0.0, 2.0 * float(np.max(v_star)), 80)
        X, V = np.meshgrid(hx, hv)
        out |= {"hill_x": hx, "hill_v": hv, "hill_F": truth.hill(X, V)}
    return out
