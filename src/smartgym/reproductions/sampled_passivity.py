"""How the sampled mode departs from the continuous passivity guarantee, and what the passivity layer restores.

The papers prove passivity (Part I eq. 7, ``int F xd >= -E(0)``) for the continuous closed loop with perfect
sensors. A machine samples, holds its torque and reads a quantized encoder. For each built-in controller on
its own user, at control rates from 2 kHz down to 50 Hz, with an exact and with a 12-bit encoder, and with
the passivity layer off and on (``[safety] passivity = "tank"``, smartgym.engine.safety): the passivity
margin ``min_t int F xd + E(0)`` against the continuous run's, the ledger's residual (the sampled mode's
departure from the continuous energy balance), the tracking error, and the tank's lowest energy. Then two
users outside the guarantees: a random force that pushes and pulls (the RISE controller cancels it, which
Theorem 2 excludes), and Part I's PVFC with a flywheel coupling too stiff for its rate, the case where
sampling itself breaks passivity.
"""

from __future__ import annotations

import copy
import csv
import io as _io
import math
from pathlib import Path

from matplotlib.figure import Figure

from smartgym.reproductions.common import check, write_index
from smartgym.scenarios import ScenarioError, builtin_path, load_scenario, parse_scenario
from smartgym.simulate import simulate

RATES = (2000.0, 1000.0, 500.0, 200.0, 100.0, 50.0)
ENCODER = 2 * math.pi / 4096
DURATION = 20.0
#: limits wide enough to leave each built-in run alone: only the passivity layer acts
SUPERVISOR = {
    "crank-part1": dict(torque_limit=60.0, velocity_limit=30.0, force_range=100.0),
    "crank-part2": dict(torque_limit=60.0, velocity_limit=30.0, force_range=100.0),
    "kapadia-sec6": dict(torque_limit=100.0, velocity_limit=100.0, force_range=100.0),
    "elbow-icl": dict(torque_limit=20.0, velocity_limit=20.0, force_range=40.0),
}
RANDOM_USER = {"kind": "random", "amplitude": 10.0, "bandwidth": 10.0, "seed": 1}


def _scenario(
    name: str, rate: float | None, encoder: float, layer: bool, user: dict | None = None, supervised=True, **controller
):
    d = copy.deepcopy(load_scenario(builtin_path(name)).data)
    d["simulation"].pop("output_rate", None)
    d["simulation"]["duration"] = DURATION
    if name == "kapadia-sec6":
        d["reference"].update(settle_time=2.0, average_time=1.0, smoothing=0.3)
        d["controller"]["gain_condition"] = "report"  # eq. 21, sufficient only, fails for this fast filter
    if user is not None:
        d["user"] = dict(user)
    d["controller"].update(controller)
    if rate is None:
        d["simulation"]["mode"] = "continuous"
        return parse_scenario(d)
    # the plant itself is continuous: integrated at 0.5 ms or finer whatever the controller's rate
    d["simulation"].update(mode="sampled", control_rate=rate, substeps=max(1, int(math.ceil(2000.0 / rate))))
    if not supervised:  # the law alone, its torque held over each period: the departure sampling itself makes
        return parse_scenario(d)
    d["safety"] = dict(SUPERVISOR[name], passivity="tank" if layer else "off")
    d["faults"] = [{"kind": "quantization", "signal": "position", "start": 0.0, "size": encoder}] if encoder else []
    return parse_scenario(d)


def _row(name: str, label: str, rate, encoder: float, layer: bool, result, continuous_margin) -> dict:
    s = result.summary
    p = s.get("passivity", {})
    tr = s.get("tracking", {})
    err = tr.get("e1_rms") if "e1_rms" in tr else tr.get("position_error_deg", {}).get("rms")
    ledger = s.get("ledger", {})
    margin = p.get("margin")
    return {
        "scenario": name,
        "case": label,
        "rate_hz": rate if rate is not None else "continuous",
        "encoder_rad": encoder,
        "layer": "tank" if layer else "off",
        "margin_J": margin,
        "margin_change_J": None if margin is None or continuous_margin is None else margin - continuous_margin,
        "ledger_residual_J": ledger.get("residual_max"),
        "tracking_error_rms": err,
        "tank_min_J": s.get("safety", {}).get("tank_min"),
        "motor_work_J": ledger.get("motor_work"),
    }


def _runs(progress) -> list[dict]:
    cases = [(name, "own user", None, {}) for name in SUPERVISOR]
    cases += [("kapadia-sec6", "random user (pushes and pulls)", RANDOM_USER, {})]
    total = len(cases) * (1 + len(RATES) * 4)
    rows, done = [], 0
    for name, label, user, ctrl in cases:
        cont = simulate(_scenario(name, None, 0.0, False, user, **ctrl))
        c_margin = cont.summary.get("passivity", {}).get("margin")
        rows.append(_row(name, label, None, 0.0, False, cont, c_margin))
        for rate in RATES:
            for encoder in (0.0, ENCODER):
                for layer in (False, True):
                    done += 1
                    if progress:
                        progress(done / total)
                    try:
                        r = simulate(_scenario(name, rate, encoder, layer, user, **ctrl))
                    except ScenarioError as err:  # a design the loader refuses at this rate (Part I's step)
                        rows.append({"scenario": name, "case": label, "rate_hz": rate, "encoder_rad": encoder,
                                     "layer": "tank" if layer else "off", "refused": str(err)})  # fmt: skip
                        continue
                    rows.append(_row(name, label, rate, encoder, layer, r, c_margin))
    return rows


def _stiff_pvfc() -> list[dict]:
    """Part I's PVFC with gamma = 20 (4 gamma Ebar dt = 1.1 at 200 Hz: the loader would refuse it,
    build.MAX_RATE_STEP) against a random user, built directly: sampling breaks passivity; the tank restores it."""
    from smartgym.circle import PeriodicFunction
    from smartgym.engine import ClosedLoop, run
    from smartgym.families.velocity_field.design import VelocityFieldController
    from smartgym.machines import RotaryMachine
    from smartgym.objectives import ModifiedPower
    from smartgym.results.summary import passivity
    from smartgym.users import AffineHillUser, RandomUser

    machine = RotaryMachine(PeriodicFunction.fourier([0.5, 0.08], [0.03]))
    hill = AffineHillUser(PeriodicFunction.fourier([20.0, 4.0], [2.0]), PeriodicFunction.fourier([4.0, 0.5]))
    field = ModifiedPower(1.0).optimal_field(hill)
    rows = []
    for rate in (1000.0, 500.0, 200.0):
        for layer in (False, True):
            c = VelocityFieldController.design("pvfc", machine, field, hill, 1.0, None, 20.0)
            loop = ClosedLoop(machine, RandomUser(10.0, 10.0, 1), c)
            accel = 2.0 * (50.0 + 100.0 + 0.5 * 0.11 * 30.0**2) / 0.41
            safety = dict(torque_limit=50.0, velocity_limit=1e3, force_range=100.0, passivity="tank",
                          accel_max=accel, position_tolerance=math.inf) if layer else None  # fmt: skip
            tr = run(loop, DURATION, mode="sampled", control_rate=rate, substeps=int(2000 / rate), safety=safety)
            p = passivity(tr.column("t"), tr.column("supplied_energy"), tr.column("stored_energy"))
            rows.append({"scenario": "pvfc gamma=20 (built directly)", "case": "random user", "rate_hz": rate,
                         "encoder_rad": 0.0, "layer": "tank" if layer else "off", "margin_J": p["margin"],
                         "coupling_rate_x_step": 4 * 20.0 * c.energy / rate})  # fmt: skip
    return rows


def reproduce(outdir: Path, progress=None) -> dict:
    """Run the study, check its claims and write the table and figure into outdir."""
    rows = _runs(progress) + _stiff_pvfc()
    checks = []
    on = [r for r in rows if r.get("layer") == "tank" and r.get("margin_J") is not None]
    worst_on = min(on, key=lambda r: r["margin_J"])
    checks.append(
        check(
            "with the passivity layer, eq. 7 holds in every sampled case (rate, encoder, controller, user), to the "
            "plant integrator's 1e-6 J",
            all(r["margin_J"] >= -1e-6 for r in on),
            f"{len(on)} cases; smallest margin {worst_on['margin_J']:.3g} J ({worst_on['scenario']}, "
            f"{worst_on['case']}, {worst_on['rate_hz']} Hz, encoder {worst_on['encoder_rad']:.2g} rad)",
        )
    )
    stiff = [r for r in rows if r["scenario"].startswith("pvfc") and r["layer"] == "off"]
    checks.append(
        check(
            "without it, sampling breaks passivity: PVFC with a coupling too stiff for its rate gives the user more "
            "than it held",
            min(r["margin_J"] for r in stiff) < 0.0,
            "; ".join(f"{r['rate_hz']:g} Hz: margin {r['margin_J']:.3g} J" for r in stiff),
        )
    )
    # the RISE law alone, without the supervisor: the supervisor sends no torque before two samples agree, and the
    # user's push over that first period is energy that hides the hold's small departure (the crank starts at rest
    # against the user's 16 N m)
    rise = [(rate, simulate(_scenario("kapadia-sec6", rate, 0.0, False, supervised=False))) for rate in RATES]
    rise = [(rate, r.summary["passivity"]["margin"]) for rate, r in rise]
    checks.append(
        check(
            "and the RISE loop, whose margin on its own user is 0 J in continuous time (Theorem 2), falls below zero "
            "when sampled (by little; the law alone, its torque held)",
            min(m for _, m in rise) < 0.0,
            "; ".join(f"{rate:g} Hz: {m:.3g} J" for rate, m in rise),
        )
    )
    own = [r for r in rows if r["case"] == "own user" and r["scenario"] in ("crank-part1", "crank-part2")
           and r.get("margin_J") is not None]  # fmt: skip
    drift = max(abs(r["margin_change_J"]) for r in own if r["margin_change_J"] is not None)
    checks.append(
        check(
            "Part I's and Part II's controllers stay passive on their users, sampled down to the lowest rate their "
            "design allows, layer or not",
            all(r["margin_J"] >= -1e-9 for r in own),
            f"largest change of the margin from the continuous run: {drift:.3g} J",
        )
    )
    cost = _tracking_cost(rows, min_rate=1000.0)
    checks.append(
        check(
            "at 1 kHz and above the layer costs the crank controllers at most 5% of their RMS tracking error",
            all(cost[n] <= 0.05 for n in ("crank-part1", "crank-part2", "kapadia-sec6")),
            "; ".join(f"{k}: {100 * v:.2f}%" for k, v in cost.items()) + " (lower rates: the table)",
        )
    )
    buf = _io.StringIO()
    keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 99)
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    figures = {"margin_vs_rate": _figure(rows)}
    return write_index(
        outdir, "Sampled-data passivity: the departure and the passivity layer", [], checks, figures,
        files={"sampled_passivity.csv": buf.getvalue()},
    )  # fmt: skip


def _tracking_cost(rows: list[dict], min_rate: float) -> dict[str, float]:
    """For each built-in run, the largest relative increase of the RMS tracking error the layer causes at rates
    from min_rate up (exact encoder)."""
    out = {}
    for name in SUPERVISOR:
        worst = 0.0
        for rate in (r for r in RATES if r >= min_rate):
            pick = {r["layer"]: r for r in rows if r["scenario"] == name and r["case"] == "own user"
                    and r["rate_hz"] == rate and r["encoder_rad"] == 0.0 and "tracking_error_rms" in r}  # fmt: skip
            if len(pick) == 2 and pick["off"]["tracking_error_rms"]:
                worst = max(worst, pick["tank"]["tracking_error_rms"] / pick["off"]["tracking_error_rms"] - 1.0)
        out[name] = worst
    return out


def _figure(rows: list[dict]) -> Figure:
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    styles = {"crank-part1": "o", "crank-part2": "s", "kapadia-sec6": "^"}
    for name, marker in styles.items():
        for layer, ls in (("off", ":"), ("tank", "-")):
            pts = [(r["rate_hz"], r["margin_J"]) for r in rows if r["scenario"] == name and r["case"] == "own user"
                   and r["layer"] == layer and r["encoder_rad"] > 0 and isinstance(r["rate_hz"], float)
                   and r.get("margin_J") is not None]  # fmt: skip
            if pts:
                x, y = zip(*sorted(pts), strict=True)
                ax.plot(x, y, "k" + ls, marker=marker, mfc="white", lw=0.9, label=f"{name}, layer {layer}")
    pv = [(r["rate_hz"], r["margin_J"], r["layer"]) for r in rows if r["scenario"].startswith("pvfc")]
    for layer, ls in (("off", ":"), ("tank", "-")):
        pts = sorted((a, b) for a, b, c in pv if c == layer)
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, color="0.5", ls=ls, marker="D", lw=0.9, label=f"stiff PVFC, random user, layer {layer}")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("control rate (Hz)")
    ax.set_ylabel(r"passivity margin $\min_t \int F\dot x + E(0)$ (J)")
    ax.legend(fontsize="small")
    ax.grid(True, color="0.85")
    return fig


__all__ = ["reproduce"]
