"""The summary of a self-optimizing run (Li & Horowitz Part II): what was identified, what optimum was
found, how close the user came to it, how much training it took.

Everything is computed from the recorded trajectory and the controller's design, never from the
simulated user, except the ``*_true`` entries, which are there to judge the run.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

GRID = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
#: the observer's transient excluded from the off-line fit (s)
SETTLE = 2.0


def phases(t: np.ndarray, mode) -> dict:
    """Start times of the training and control phases, from the recorded mode (an array or a Series)."""
    train = np.asarray(mode == "train")
    starts_train = [float(t[0])] if train[0] else []
    starts_train += [float(v) for v in t[1:][train[1:] & ~train[:-1]]]
    starts_control = [float(v) for v in t[1:][~train[1:] & train[:-1]]]
    half = 0.5 * (t[0] + t[-1])
    return {
        "training_phases": len(starts_train),
        "training_starts": starts_train,
        "control_starts": starts_control,
        "training_phases_first_half": int(sum(s < half for s in starts_train)),
        "training_phases_second_half": int(sum(s >= half for s in starts_train)),
        "time_in_training": float(np.sum(train[:-1] * np.diff(t))),
    }


def offline_fit(df: pd.DataFrame, bins: int = 64, min_spread: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Sec. V: a least-squares line F = a - b v through the observed (velocity, force) samples at each of
    ``bins`` positions, as the paper's off-line fit; nan where the velocities do not spread enough (fewer than 10
    samples, or a velocity range below ``min_spread``). The lines of all bins at once, from per-bin sums of the
    centred samples: slope = S_vf / S_vv, intercept = mean f - slope mean v."""
    x, v, f = (df[c].to_numpy() for c in ("x", "xdot", "observed_force"))
    # a non-finite sample has no bin (np.bincount refuses the index a nan angle gives): it is left out
    keep = (df["t"].to_numpy() >= SETTLE) & np.isfinite(x) & np.isfinite(v) & np.isfinite(f)
    x, v, f = np.mod(x[keep], 2 * math.pi), v[keep], f[keep]
    idx = np.minimum((x / (2 * math.pi) * bins).astype(int), bins - 1)
    count = np.bincount(idx, minlength=bins)
    lo, hi = np.full(bins, np.inf), np.full(bins, -np.inf)
    np.minimum.at(lo, idx, v)
    np.maximum.at(hi, idx, v)
    with np.errstate(invalid="ignore", divide="ignore"):
        v_mean = np.bincount(idx, v, bins) / count
        f_mean = np.bincount(idx, f, bins) / count
        dv = v - v_mean[idx]
        slope = np.bincount(idx, dv * (f - f_mean[idx]), bins) / np.bincount(idx, dv * dv, bins)
    ok = (count >= 10) & (hi - lo >= min_spread)
    a = np.where(ok, f_mean - slope * v_mean, np.nan)
    b = np.where(ok, -slope, np.nan)
    return a, b


def estimates(c, df: pd.DataFrame, theta_final: np.ndarray, user) -> dict:
    """The on-line estimates at the end, the off-line fit, and the truth, on a 64-angle grid."""
    a_hat, b_hat = c.hill_estimate(theta_final)
    r = c.rho / (c.rho + 1.0)
    out = {"x": GRID, "a_hat": a_hat(GRID), "b_hat": b_hat(GRID)}
    out["v_star_hat"] = r * out["a_hat"] / out["b_hat"]
    a_off, b_off = offline_fit(df)
    out |= {"a_offline": a_off, "b_offline": b_off, "v_star_offline": r * a_off / b_off}
    truth = getattr(user, "without_effort", None)
    if truth is not None and hasattr(user, "a"):
        # the truth at the end of the run: the Hill surface times the effort factor then; for an effort that
        # only fluctuates around 1 (a person holding a constant effort), the surface itself, the mean
        from smartgym.users.kernels import effort_factor

        effort = getattr(user, "effort", None)
        fluctuating = effort is not None and effort.kind == "fluctuating"
        e = 1.0 if fluctuating else float(effort_factor(user.pack(), float(df["t"].iloc[-1])))
        out["a_true"], out["b_true"] = e * user.a(GRID), e * user.b(GRID)
        out["v_star_true"] = r * out["a_true"] / out["b_true"]
    return out


def snapshots(c, df: pd.DataFrame, starts: list[float]) -> list[dict]:
    """The on-line estimates at the start of each control phase (Fig. 5 draws them)."""
    cols = [f"theta_{i}" for i in range(c.n_params)]
    t = df["t"].to_numpy()
    out = []
    for s in starts[:8]:
        i = min(int(np.searchsorted(t, s)), len(t) - 1)
        a, b = c.hill_estimate(df[cols].iloc[i].to_numpy())
        out.append({"t": float(t[i]), "a_hat": a(GRID), "b_hat": b(GRID)})
    return out


def optimality(df: pd.DataFrame, est: dict, settle: float) -> dict:
    """How close the user came to the optimum: velocity against V* in the last control phase (the run's last
    phase, or the last one before a final training phase), after the blend into it and the tracking
    transient (``settle`` seconds)."""
    is_control = np.asarray(df["mode"] == "control")
    control = np.flatnonzero(is_control)
    if control.size == 0:
        return {"last_phase_is_control": False, "control_phases": 0}
    end = int(control[-1]) + 1
    start = end - int(np.argmax(~is_control[:end][::-1])) if not np.all(is_control[:end]) else 0
    t = df["t"].to_numpy()
    start = min(int(np.searchsorted(t, t[start] + settle)), end - 1)
    tail = df.iloc[start:end]
    x = np.mod(tail["x"].to_numpy(), 2 * math.pi)
    out = {
        "last_phase_is_control": bool(is_control[-1]),
        "last_control_start": float(tail["t"].iloc[0]),
        "last_control_end": float(t[end - 1]),
    }
    for name in ("v_star_true", "v_star_hat"):
        if name in est:
            ref = np.interp(x, np.append(GRID, 2 * math.pi), np.append(est[name], est[name][0]))
            rel = np.abs(tail["xdot"].to_numpy() - ref) / ref
            out[f"velocity_error_vs_{name}_max"] = float(rel.max())
            out[f"velocity_error_vs_{name}_rms"] = float(np.sqrt(np.mean(rel**2)))
    return out


def relative_error(a, b) -> float:
    """max |a - b| / |b| over the grid."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))))


def _item(label: str, value: str, unit: str = "") -> dict:
    return {"label": label, "value": value, "unit": unit}


def _range(v) -> str:
    return f"{np.mean(v):.2f} ({np.min(v):.2f}..{np.max(v):.2f})"


def headline(summary: dict) -> list[dict]:
    """What a person wants to know first (issue 3): strength, optimum, closeness, training, passivity."""
    est, sup, opt = summary["estimates"], summary["supervisor"], summary["optimality"]
    items = [
        _item("identified strength a(x), mean (min..max)", _range(est["a_hat"]), "N m"),
        _item("identified velocity slope b(x), mean (min..max)", _range(est["b_hat"]), "N m s/rad"),
        _item("optimal velocity found V*(x), mean (min..max)", _range(est["v_star_hat"]), "rad/s"),
    ]
    if "estimate_errors" in summary:
        err = summary["estimate_errors"]
        value = f"{100 * err['a']:.2f}, {100 * err['b']:.2f}"
        items.append(_item("a, b estimate error vs truth (max over x)", value, "%"))
    if "velocity_error_vs_v_star_true_max" in opt:
        value = f"{100 * opt['velocity_error_vs_v_star_true_max']:.2f}"
        when = f"{opt['last_control_start']:.0f}-{opt['last_control_end']:.0f} s"
        items.append(_item(f"velocity vs true optimum, last control phase ({when}, max)", value, "%"))
    training = (
        f"{sup['training_phases']} ({sup['training_phases_first_half']} / {sup['training_phases_second_half']}), "
        f"{sup['time_in_training']:.0f} s in training"
    )
    items.append(_item("training phases (first half / second half of the run)", training))
    p = summary["passivity"]
    items.append(_item("passive (margin >= 0)", f"{'yes' if p['passive'] else 'NO'} (margin {p['margin']:.3g})", "J"))
    return items
