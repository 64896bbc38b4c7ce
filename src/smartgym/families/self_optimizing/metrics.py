"""The summary of a self-optimizing run (Li & Horowitz Part II): what was identified, what optimum was
found, how close the user came to it, how much training it took.

Everything is computed from the recorded trajectory and the controller's design, never from the
simulated user, except the ``*_true`` entries, which are there to judge the run.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from smartgym._jit import kernel

GRID = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
#: the observer's transient excluded from the off-line fit (s)
SETTLE = 2.0
#: The record's ``mode`` column, the supervisor's state at each sample, has one encoding: the kernel's code
#: (``kernels.TRAIN`` = 0, ``kernels.CONTROL`` = 1) as the engine records it, which the family's summary names once
#: (:func:`mode_names`: a categorical of these names whose codes are the kernel's, what a saved folder holds)
MODE_NAMES = ("train", "control")


def mode_names(column) -> pd.Categorical:
    """The ``mode`` column by name (:data:`MODE_NAMES`): the kernel's codes named, a named column checked.

    Raises:
        ValueError: for a value that is neither one of the kernel's codes nor one of the names.
    """
    values = pd.Series(column)
    dtype = values.dtype
    if isinstance(dtype, pd.CategoricalDtype) and tuple(dtype.categories) == MODE_NAMES:
        return values.array  # named already (the summary names the column once, then reads it several times)
    if dtype.kind in "biuf":
        from smartgym.families.self_optimizing.kernels import CONTROL, TRAIN  # numeric codes: the kernel's

        codes = values.to_numpy(dtype=float)
        unknown = ~((codes == TRAIN) | (codes == CONTROL))
        named = pd.Categorical.from_codes((codes == CONTROL).astype(np.int8), MODE_NAMES)
    else:
        unknown = ~values.isin(MODE_NAMES).to_numpy()
        named = None if unknown.any() else pd.Categorical(values, categories=MODE_NAMES)
    if unknown.any():
        bad = sorted({str(v) for v in values[unknown].unique()})[:3]
        raise ValueError(
            f"mode: {bad} is no supervisor state: expected one of {list(MODE_NAMES)} or the kernel's code of one "
            "(its index there)"
        )
    return named


def control_mask(df: pd.DataFrame) -> np.ndarray:
    """True at the samples of a control phase, False in a training phase (the record's ``mode``: :func:`mode_names`)."""
    return np.asarray(mode_names(df["mode"]).codes == MODE_NAMES.index("control"))


def phases(t: np.ndarray, mode) -> dict:
    """Start times of the training and control phases, from the recorded mode (an array or a Series)."""
    train = np.asarray(mode_names(mode).codes == MODE_NAMES.index("train"))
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


def offline_fit(
    df: pd.DataFrame, bins: int = 64, min_spread: float = 0.5, since: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Sec. V: a least-squares line F = a - b v through the observed (velocity, force) samples at each of
    ``bins`` positions, as the paper's off-line fit; nan where the velocities do not spread enough (fewer than 10
    samples, or a velocity range below ``min_spread``). Only the samples from ``since + SETTLE`` on: a user who
    changed (tired) at ``since`` is fitted as they are after it, not as a blend of two people. The lines of all
    bins at once, from per-bin sums of the centred samples (:func:`_bin_sums`): slope = S_vf / S_vv, intercept =
    mean f - slope mean v."""
    t, x, v, f = (np.ascontiguousarray(df[c].to_numpy(float)) for c in ("t", "x", "xdot", "observed_force"))
    sums = np.zeros((7, bins))
    _bin_sums(t, x, v, f, since + SETTLE, bins, sums, np.empty(len(t), np.int64))
    count, lo, hi, v_mean, f_mean, s_vf, s_vv = sums
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = s_vf / s_vv
    ok = (count >= 10) & (hi - lo >= min_spread)
    a = np.where(ok, f_mean - slope * v_mean, np.nan)
    b = np.where(ok, -slope, np.nan)
    return a, b


@kernel
def _bin_sums(t, x, v, f, t0, bins, sums, idx):
    """The off-line fit's per-bin sums over the samples from t0 on (a non-finite one has no bin: it is left out), in
    the rows of ``sums`` (zeros): the count, the least and largest velocity, the mean velocity and force, then the
    centred sums ``S_vf = sum (v - mean v)(f - mean f)``, ``S_vv = sum (v - mean v)^2``. The bin of a sample,
    ``floor(bins (x mod 2 pi) / 2 pi)``, is kept in ``idx`` (-1: none) between the two passes; the samples are added
    in their order (nan means in an empty bin)."""
    for j in range(bins):
        sums[1, j] = math.inf
        sums[2, j] = -math.inf
    for k in range(t.shape[0]):
        idx[k] = -1
        if not (t[k] >= t0 and math.isfinite(x[k]) and math.isfinite(v[k]) and math.isfinite(f[k])):
            continue
        j = min(int((x[k] % (2 * math.pi)) / (2 * math.pi) * bins), bins - 1)
        idx[k] = j
        sums[0, j] += 1.0
        sums[1, j] = min(sums[1, j], v[k])
        sums[2, j] = max(sums[2, j], v[k])
        sums[3, j] += v[k]
        sums[4, j] += f[k]
    for j in range(bins):
        sums[3, j] /= sums[0, j]
        sums[4, j] /= sums[0, j]
    for k in range(t.shape[0]):
        j = idx[k]
        if j >= 0:
            dv = v[k] - sums[3, j]
            sums[5, j] += dv * (f[k] - sums[4, j])
            sums[6, j] += dv * dv


def estimates(c, df: pd.DataFrame, theta_final: np.ndarray, user, optimum=None, truth=None) -> dict:
    """The on-line estimates at the end, the off-line fit, and the truth, on a 64-angle grid. ``optimum``: the
    user's true V* field (:func:`true_optimum`), ``truth``: :func:`truth_functions`'s pair, when the caller has them
    (computed here otherwise: a summary computes each once)."""
    a_hat, b_hat = c.hill_estimate(theta_final)
    r = c.rho / (c.rho + 1.0)
    out = {"x": GRID, "a_hat": a_hat(GRID), "b_hat": b_hat(GRID)}
    out["v_star_hat"] = r * out["a_hat"] / out["b_hat"]
    since = user_steady_since(user, float(df["t"].iloc[-1]), df=df)
    a_off, b_off = offline_fit(df, since=since)
    out |= {"a_offline": a_off, "b_offline": b_off, "v_star_offline": r * a_off / b_off, "offline_since": since}
    truth_a, truth_b = truth_functions(user, df) if truth is None else truth
    if truth_a is not None:
        out["a_true"], out["b_true"] = truth_a(GRID), truth_b(GRID)
        out["v_star_true"] = r * out["a_true"] / out["b_true"]
        if is_outside_affine(user):  # the truth is then the best affine model; V* the user's own, not its ratio
            out["v_star_best_affine"] = out["v_star_true"]
            out["v_star_true"] = (true_optimum(user, c.rho) if optimum is None else optimum)(GRID)
    return out


def is_outside_affine(user) -> bool:
    """Whether the user model says its surface is not affine in the velocity (``outside_affine``: the exponential
    law, Hill's hyperbola, a measured table; :mod:`smartgym.users.hill.model`), so that it is judged against its
    best affine model and its own optimum (:func:`truth_functions`, :func:`outside_model`)."""
    return bool(getattr(user, "outside_affine", False)) and getattr(user, "is_hill", False)


def true_optimum(user, rho: float):
    """The user's own V*(x) = argmax_v F(x, v) v^rho as a velocity field: its closed form where the model gives one
    (``modified_power_optimum``), the numerical search of :class:`smartgym.objectives.ModifiedPower` otherwise.
    An effort factor scales F, not its maximizer: the surface without it."""
    from smartgym.objectives import ModifiedPower

    return ModifiedPower(rho).optimal_field(user.without_effort())


#: the velocity bins of a run's distribution of velocities (:func:`exercised_velocities`)
VELOCITY_BINS = 64


def exercised_velocities(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """The velocities a run exercised, as ``(v, w)``: the centres of :data:`VELOCITY_BINS` equal bins between the
    least and the largest recorded velocity and the share of samples in each, from ``SETTLE`` on (the observer's
    transient left out, as :func:`offline_fit`). The record is sampled uniformly in time, so ``w`` is the share of
    time spent at each velocity, pooled over the angles: the weighting of the best affine model
    (:meth:`smartgym.users.hill.model.HillUser.best_affine`), the data the identification saw, as often as it saw
    them."""
    t, v = df["t"].to_numpy(), df["xdot"].to_numpy()
    v = v[(t >= SETTLE) & np.isfinite(v)]
    if v.size == 0:
        v = df["xdot"].to_numpy()[np.isfinite(df["xdot"].to_numpy())]
    count, edges = np.histogram(v, bins=VELOCITY_BINS)
    return 0.5 * (edges[:-1] + edges[1:]), count / max(int(count.sum()), 1)


def judged_sample(user, df: pd.DataFrame) -> int | None:
    """The index of the record's sample the truth is taken at: the last, unless the user's effort is ``sets`` and
    the run ended in a rest or after the last set (the demand 0 there: the user exerts no force, a fatiguing
    user's current surface M_A F_h is about 0, a Hill user's e F_h is 0), where it is the last set's last sample
    (the last surface the estimates could learn); None when the run ended before the first set began (no truth).
    Only to judge the run."""
    effort = getattr(user, "effort", None)
    last = len(df) - 1
    if effort is None or effort.kind != "sets":
        return last
    t = df["t"].to_numpy(float)
    windows = [w for w in set_windows(effort, float(t[-1])) if w[0] <= t[-1]]
    if effort.start > t[-1] or not windows:
        return None
    start = windows[-1][0]
    end = start + effort.work
    if t[-1] < end:  # within a set
        return last
    inside = np.nonzero((t >= start) & (t < end))[0]
    return int(inside[-1]) if inside.size else None


def judged_record(user, df: pd.DataFrame) -> pd.DataFrame | None:
    """The record up to the sample the truth is taken at (:func:`judged_sample`), None when there is none."""
    i = judged_sample(user, df)
    if i is None:
        return None
    return df if i == len(df) - 1 else df.iloc[: i + 1]


def _effort_at_end(user, df: pd.DataFrame) -> float:
    """The effort factor the truth is scaled by: at the judged sample (the run's end, or the last set's last sample
    when the run ended in a rest: :func:`judged_sample`); 1 for an effort that only fluctuates around 1."""
    from smartgym.users.kernels import effort_factor

    effort = getattr(user, "effort", None)
    if effort is not None and effort.kind == "fluctuating":
        return 1.0
    i = judged_sample(user, df)
    return float(effort_factor(user.effort_array(), float(df["t"].iloc[-1 if i is None else i])))


def user_steady_since(
    user, t_end: float, tolerance: float = 0.01, samples: int = 4001, df: pd.DataFrame | None = None
) -> float:
    """The time (s) from which the user's effort factor stays within ``tolerance`` (relative) of its value at
    ``t_end``: 0 for a user without an effort change or whose effort only fluctuates around 1 (the truth the run
    is judged against is then its mean, :func:`truth_functions`); the step's time for a step; for a decay, when
    it has come within ``tolerance`` of where it ends. For a user whose surface changes by a state of its own
    (:func:`truth_scale`, a fatiguing user) the effort is not the surface: the time from which the recorded scale
    m(t) stays within ``tolerance`` of its value at the end (given ``df``, the record). Only to judge the run
    (the controller never reads it)."""
    scale = None if df is None else truth_scale(user, df)
    if scale is not None:
        t = df["t"].to_numpy()
        away = np.nonzero(np.abs(scale - scale[-1]) > tolerance * abs(scale[-1]))[0]
        return 0.0 if away.size == 0 else float(t[min(away[-1] + 1, len(t) - 1)])
    effort = getattr(user, "effort", None)
    if effort is None or effort.kind == "fluctuating" or not hasattr(user, "effort_array"):
        return 0.0
    from smartgym.users.kernels import effort_factor

    packed = user.effort_array()
    t = np.linspace(0.0, t_end, samples)
    e = np.array([effort_factor(packed, float(ti)) for ti in t])
    away = np.nonzero(np.abs(e - e[-1]) > tolerance * abs(e[-1]))[0]
    return 0.0 if away.size == 0 else float(t[min(away[-1] + 1, samples - 1)])


def truth_functions(user, df: pd.DataFrame):
    """The simulated truth (a(x), b(x)) at the end of the run as callables, or (None, None) for a user without a
    Hill surface: the surface times the effort factor then; for an effort that only fluctuates around 1 (a
    person holding a constant effort), the surface itself, the mean. A user model whose surface changes by a state
    of its own gives its truth itself (``truth_functions(df)``, from the run's record: for a fatiguing user,
    ``smartgym.users.fatigue``, the current capacity M_A F_h at the end). A ``sets`` session that ended in a rest is
    judged at its last set's last sample (:func:`judged_sample`: in the rest there is no force to identify); one
    that ended before its first set has no truth. Only to judge the run."""
    judged = judged_record(user, df)
    if judged is None:
        return None, None
    df = judged
    own = getattr(user, "truth_functions", None)
    if own is not None:
        return own(df)
    if is_outside_affine(user):
        # no a(x), b(x) to be found: the best the affine model can be, over the velocities this run exercised
        e = _effort_at_end(user, df)
        try:
            a_star, b_star = user.without_effort().best_affine(*exercised_velocities(df))
        except ValueError:  # the run held one velocity (or none was finite): no line through it, so no truth
            return None, None
        return (lambda x: e * a_star(x)), (lambda x: e * b_star(x))
    if getattr(user, "without_effort", None) is None or not hasattr(user, "a"):
        return None, None
    e = _effort_at_end(user, df)
    return (lambda x: e * user.a(x)), (lambda x: e * user.b(x))


#: a dense grid for the L2 projection and the bound contacts (the trapezoid rule on it is exact for the
#: trigonometric polynomials of the basis, and within round-off for the smooth tables of a user)
FINE = np.linspace(0.0, 2.0 * math.pi, 4096, endpoint=False)
#: an estimate within this share of a bound's value (plus the projection set's own margin) is "at" the bound
PIN_TOLERANCE = 5e-3


def best_fit(c, truth_a, truth_b) -> dict:
    """How well the basis can represent the truth at all: the L2 projection of a(x) and b(x) onto the span of the
    controller's basis (the best fit in the norm of eq. 5's inner product), computed here by least squares on
    FINE from the basis functions' values, not by the controller or by :meth:`PeriodicBasis.fit`. For a truth in
    the span it is the truth itself (errors at round-off); for a measured table it is the floor under any
    estimate: by Pythagoras ``|a_hat - a|^2 = |a_hat - Pa|^2 + |Pa - a|^2`` in L2. Returns the projections on
    GRID and the relative errors (L2 and max over x); and, for :func:`identification`, the truth and its projection
    on FINE (``a_fine``, ``a_projection_fine``, the same for b)."""
    psi = c.basis.values(FINE)  # (len(FINE), N)
    out = {}
    for name, f in (("a", truth_a), ("b", truth_b)):
        v = np.asarray(f(FINE), float)
        coef = np.linalg.lstsq(psi, v, rcond=None)[0]
        proj = psi @ coef
        out[f"{name}_fine"], out[f"{name}_projection_fine"] = v, proj
        out[f"{name}_best"] = c.basis.function(coef)(GRID)
        out[f"{name}_best_error_l2"] = float(np.linalg.norm(proj - v) / np.linalg.norm(v))
        out[f"{name}_best_error_max"] = float(np.max(np.abs(proj - v) / np.abs(v)))
    return out


def identification(c, theta_final: np.ndarray, truth_a, truth_b, best=None) -> dict:
    """The on-line estimates against the truth and against the basis's best fit (:func:`best_fit`; ``best``, its
    result for this truth, when the caller has it), in L2 and max-relative norms: what the identification got wrong,
    split into what the basis cannot represent (the floor) and what the estimate adds to it (the excess,
    ``|a_hat - Pa|``)."""
    best = best_fit(c, truth_a, truth_b) if best is None else best
    a_hat, b_hat = c.hill_estimate(theta_final)
    out = {}
    for name, est in (("a", a_hat), ("b", b_hat)):
        v, proj = best[f"{name}_fine"], best[f"{name}_projection_fine"]
        e = est(FINE)
        norm = np.linalg.norm(v)
        out[name] = {
            "error_l2": float(np.linalg.norm(e - v) / norm),
            "error_max": float(np.max(np.abs(e - v) / np.abs(v))),
            "best_fit_error_l2": best[f"{name}_best_error_l2"],
            "best_fit_error_max": best[f"{name}_best_error_max"],
            "excess_over_best_fit_l2": float(np.linalg.norm(e - proj) / norm),
        }
    return out


def pinned(c, theta_final: np.ndarray, truth_a=None, truth_b=None) -> list[dict]:
    """The projection bounds (Assumption 1's a_min, b_min, b_max) that the final estimate lies on: for each, the
    share of the circle where the estimate is within PIN_TOLERANCE of the bound's value plus the projection
    set's own margin (the Fourier set is an inner approximation: :mod:`smartgym.circle.basis`), and, when the
    truth is known, the share where the truth lies beyond the bound (Assumption 1 fails there, and the estimate
    cannot converge to the truth). An estimate on a bound is the sign of a bound that does not hold the user."""
    nb = c.basis.size
    b = c.bounds
    rows = []
    for name, value, block, side, truth in (
        ("a_min", b.a_min, theta_final[:nb], -1.0, truth_a),
        ("b_min", b.b_min, theta_final[nb:], -1.0, truth_b),
        ("b_max", b.b_max, theta_final[nb:], 1.0, truth_b),
    ):
        est = c.basis.function(block)(FINE)
        tol = PIN_TOLERANCE * abs(value) + c.basis.margin(block)
        gap = side * (value - est)  # >= 0 inside the bound
        at = gap <= tol
        if not np.any(at):
            continue
        row = {"bound": name, "value": float(value), "fraction_of_circle": float(np.mean(at))}
        if truth is not None:
            row["truth_beyond_fraction"] = float(np.mean(side * (np.asarray(truth(FINE)) - value) > 0.0))
        rows.append(row)
    return rows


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


def last_control_window(df: pd.DataFrame, settle: float) -> tuple[int, int] | None:
    """``(start, end)``: the rows of the last control phase (the run's last phase, or the last one before a final
    training phase), from ``settle`` seconds after its start (the blend into it, the tracking transient); None
    without a control phase."""
    is_control = control_mask(df)
    control = np.flatnonzero(is_control)
    if control.size == 0:
        return None
    end = int(control[-1]) + 1
    start = end - int(np.argmax(~is_control[:end][::-1])) if not np.all(is_control[:end]) else 0
    t = df["t"].to_numpy()
    return min(int(np.searchsorted(t, t[start] + settle)), end - 1), end


def outside_model(c, df: pd.DataFrame, user, est: dict, settle: float, optimum=None, truth=None, best=None) -> dict:
    """For a user outside the affine model (:func:`is_outside_affine`): what the controller's model can reach at
    best, and what the run lost against the user's TRUE optimum (``optimum``, its V* field, :func:`true_optimum`,
    when the caller has it: a numerical search for a table, computed once per summary; ``truth``, ``best``: the
    summary's :func:`truth_functions` and :func:`best_fit`, likewise).

    - ``affine_model_error_l2``: how far the best affine model ``a* - b* v`` (:func:`truth_functions`) is from the
      true surface F, ``|F - (a* - b* v)| / |F|`` in L2 over the circle (uniform in x) and the run's velocities
      (their weights, :func:`exercised_velocities`): the floor of the model, under any a(x), b(x).
    - the basis's projection of a*, b* (:func:`best_fit`): the floor of the basis, under any estimate (the
      ``identification`` entry's ``best_fit_error_l2``, repeated here).
    - ``power_gap``: over the last control phase's samples (:func:`last_control_window`), the criterion
      ``J = F v^rho`` (W for rho = 1) at the true optimum, ``J*(x) = F(x, V*(x)) V*(x)^rho``, against the run's
      (F at the recorded x and velocity), the controller's target V*_hat(x) and the best affine model's V*, each on
      the TRUE surface: ``lost = mean(J* - J)`` over the samples, and ``share = lost / mean(J*)``. Non-negative
      for any velocity (J* is the maximum at each x); 0 only at V* itself."""
    from smartgym.objectives import ModifiedPower

    v, w = exercised_velocities(df)
    e = _effort_at_end(user, df)
    surface = user.without_effort()
    truth_a, truth_b = truth_functions(user, df) if truth is None else truth
    a_s, b_s = truth_a(FINE), truth_b(FINE)
    f = e * surface.hill(FINE[:, None], v[None, :])
    model = a_s[:, None] - b_s[:, None] * v[None, :]
    out = {
        "weighting": "least squares over the run's velocities after 2 s, weighted by the time spent at each "
        "(64 bins), each angle on its own",
        "velocity_range": [float(v[w > 0].min()), float(v[w > 0].max())],
        "affine_model_error_l2": float(np.sqrt(np.sum(w * (f - model) ** 2) / np.sum(w * f * f))),
    }
    best = best_fit(c, truth_a, truth_b) if best is None else best
    out |= {"a_best_fit_error_l2": best["a_best_error_l2"], "b_best_fit_error_l2": best["b_best_error_l2"]}
    window = last_control_window(df, settle)
    if window is None:
        return out
    tail = df.iloc[window[0] : window[1]]
    x = np.mod(tail["x"].to_numpy(), 2 * math.pi)
    j = ModifiedPower(c.rho)

    def criterion(vel):
        return j(e * surface.hill(x, vel), vel)

    star = np.asarray((true_optimum(user, c.rho) if optimum is None else optimum)(x), float)
    j_star = criterion(star)
    mean_star = float(np.mean(j_star))

    def on_grid(name):
        return np.interp(x, np.append(GRID, 2 * math.pi), np.append(est[name], est[name][0]))

    gap = {"optimal_criterion_mean": mean_star, "unit": "W" if c.rho == 1.0 else f"N m (rad/s)^{c.rho:g}"}
    for name, vel in (
        ("run", tail["xdot"].to_numpy()),
        ("target", on_grid("v_star_hat")),
        ("best_affine_target", on_grid("v_star_best_affine")),
    ):
        lost = float(np.mean(j_star - criterion(vel)))
        gap[name] = {"lost": lost, "share": lost / mean_star}
    out["power_gap"] = gap
    return out


def optimality(df: pd.DataFrame, est: dict, settle: float) -> dict:
    """How close the user came to the optimum: velocity against V* in the last control phase (the run's last
    phase, or the last one before a final training phase), after the blend into it and the tracking
    transient (``settle`` seconds)."""
    window = last_control_window(df, settle)
    if window is None:
        return {"last_phase_is_control": False, "control_phases": 0}
    is_control = control_mask(df)
    start, end = window
    t = df["t"].to_numpy()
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
    """What a person wants to know first: strength, optimum, closeness, training, passivity."""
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
    sets = summary.get("following", {}).get("sets", [])
    if sets:  # a user whose strength changes (fatigue): judged against the truth over time, set by set

        def span(key: str) -> str:
            v = [100 * w[key] for w in sets]
            return f"{min(v):.0f}-{max(v):.0f}"

        value = f"{span('a_error_median')}, {span('b_error_median')} over {len(sets)} set(s)"
        items.append(_item("a, b estimate error vs the CURRENT truth (median of each set)", value, "%"))
        value = f"{span('velocity_error_rms')} off, {span('power_lost')} of the power lost"
        items.append(_item("velocity vs V* in each set (RMS), power lost", value, "%"))
    ident = summary.get("identification")
    if ident:
        value = (
            f"{100 * ident['a']['error_l2']:.2f}, {100 * ident['b']['error_l2']:.2f} "
            f"(best fit of the basis: {100 * ident['a']['best_fit_error_l2']:.2f}, "
            f"{100 * ident['b']['best_fit_error_l2']:.2f})"
        )
        items.append(_item("a, b estimate error vs truth (L2)", value, "%"))
    outside = summary.get("outside_model")
    if outside:
        value = (
            f"{100 * outside['affine_model_error_l2']:.2f} (its basis's projection of a*, b*: "
            f"{100 * outside['a_best_fit_error_l2']:.2f}, {100 * outside['b_best_fit_error_l2']:.2f})"
        )
        items.append(_item("user outside the affine model: best affine model's error (L2)", value, "%"))
        gap = outside.get("power_gap")
        if gap:
            share = {name: 100 * gap[name]["share"] for name in ("run", "target", "best_affine_target")}
            value = (
                f"{gap['run']['lost']:.3g} ({share['run']:.2f}%; at the target V*_hat itself "
                f"{share['target']:.2f}%, at the best affine model's V* {share['best_affine_target']:.2f}%)"
            )
            items.append(_item("criterion lost vs the TRUE optimum, last control phase", value, gap["unit"]))
    for pin in summary.get("pinned_bounds", []):
        value = f"{pin['value']:g} over {100 * pin['fraction_of_circle']:.1f}% of the circle"
        if "truth_beyond_fraction" in pin:
            value += f"; the truth lies beyond it over {100 * pin['truth_beyond_fraction']:.1f}%"
        items.append(_item(f"WARNING: estimate pinned at the projection bound {pin['bound']}", value))
    p = summary["passivity"]
    items.append(_item("passive (margin >= 0)", f"{'yes' if p['passive'] else 'NO'} (margin {p['margin']:.3g})", "J"))
    return items


# -- a user whose surface changes by a state of its own (issue 16 item 5: sets and rests with fatigue) ------------
def truth_scale(user, df: pd.DataFrame) -> np.ndarray | None:
    """The truth over time, for a user whose surface is the fresh one scaled: ``m(t)`` at each sample of the record
    such that the user's current surface is ``m(t) (a_0(x), b_0(x))``, (a_0, b_0) the fresh surface
    (``user.without_effort()``); from the user model's hook ``truth_scale(df)`` (a fatiguing user,
    :mod:`smartgym.users.fatigue`: M_A from the record), None for a user without one. Only to judge the run."""
    own = getattr(user, "truth_scale", None)
    return None if own is None else np.asarray(own(df), float)


def scaled_optimum(a0, b0, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """``(V*, J*/m)`` of the scaled surface ``F = m (a_0 - b_0 v)``, m > 0: ``J = F v^rho`` has
    ``dJ/dv = m v^(rho-1) (rho a_0 - (rho+1) b_0 v)``, zero at ``V* = rho/(rho+1) a_0/b_0`` whatever m (Part I eq. 6
    for the surface m a_0, m b_0: the ratio does not see m), where ``F* = m a_0/(rho+1)`` and ``J* = m a_0/(rho+1)
    V*^rho``: the user's current optimum velocity is the fresh one, only its power scales with m."""
    a0, b0 = np.asarray(a0, float), np.asarray(b0, float)
    v = rho / (rho + 1.0) * a0 / b0
    return v, a0 / (rho + 1.0) * v**rho


def set_windows(effort, t_end: float) -> list[tuple[float, float]]:
    """The (start, end) times of the work bouts of a ``sets`` effort within [0, t_end] (the last one cut at t_end);
    one window [0, t_end] for any other effort or none."""
    if effort is None or effort.kind != "sets":
        return [(0.0, t_end)]
    out = []
    for k in range(effort.sets):
        t0 = effort.start + k * (effort.work + effort.rest)
        if t0 >= t_end:
            break
        out.append((t0, min(t0 + effort.work, t_end)))
    return out


#: the estimates are sampled every FOLLOW_EVERY seconds to judge them against the truth over time; the lag is
#: searched from 0 to FOLLOW_LAG_MAX in steps of FOLLOW_EVERY
FOLLOW_EVERY = 0.5
FOLLOW_LAG_MAX = 60.0


def errors_to_current_truth(c, df: pd.DataFrame, idx: np.ndarray, m: np.ndarray, fresh):
    """The on-line estimate at the record's samples ``idx`` against the current truth ``m (a_0, b_0)`` there (m the
    truth's scale at those samples, :func:`truth_scale`; ``fresh`` the surface (a_0, b_0)): ``(a_error, b_error,
    a_hat)``, the errors max over the circle of ``|a_hat(t, x) - m(t) a_0(x)| / (m(t) a_0(x))`` and the same for b,
    one per sample, and a_hat on :data:`GRID` (one row per sample)."""
    nb = c.basis.size
    cols = [f"theta_{i}" for i in range(c.n_params)]
    psi = c.basis.values(GRID)  # (64, nb)
    a0g, b0g = np.asarray(fresh.a(GRID), float), np.asarray(fresh.b(GRID), float)
    theta = df[cols].to_numpy()[idx]  # (n, 2 nb)
    a_hat, b_hat = theta[:, :nb] @ psi.T, theta[:, nb:] @ psi.T  # (n, 64)
    a_err = np.max(np.abs(a_hat - m[:, None] * a0g) / (m[:, None] * a0g), axis=1)
    b_err = np.max(np.abs(b_hat - m[:, None] * b0g) / (m[:, None] * b0g), axis=1)
    return a_err, b_err, a_hat


def following(c, df: pd.DataFrame, user, rho: float | None = None) -> dict | None:
    """How the run followed a user whose surface changes (:func:`truth_scale`), per set of the user's effort
    (:func:`set_windows`), from SETTLE s after its start to its end; None for a user without a truth over time.

    Per set: ``a_error``/``b_error`` = max over the circle of ``|a_hat(t, x) - m(t) a_0(x)| / (m(t) a_0(x))``
    against the CURRENT truth, at the set's end (``*_end``), its median and its largest over the set (sampled every
    FOLLOW_EVERY s); ``velocity_error_rms`` = RMS over the set's samples of ``|xd - V*(x)| / V*(x)``, V* that of the
    scaled surface (:func:`scaled_optimum`: the fresh user's); ``power_lost`` = ``1 - mean J / mean J*`` with
    ``J = F xd`` the user's power and ``J* = m(t) J*_0(x)`` (for rho = 1, ``J* - J = m b_0 (xd - V*)^2`` exactly,
    so a velocity off V* by the fraction delta everywhere loses delta^2); the same two over the set's control
    samples only (nan when none); ``strength`` = the mean of m over the set.

    ``lag``: the time shift tau in [0, FOLLOW_LAG_MAX] minimizing the RMS of ``mean_x a_hat(t) - m(t - tau) mean_x
    a_0`` over the sets' samples (what the estimate's mean strength trails the truth's by), with that RMS
    relative to the truth's RMS, and the RMS at tau = 0."""
    m_all = truth_scale(user, df)
    if m_all is None:
        return None
    rho = c.rho if rho is None else rho
    fresh = user.without_effort()
    t = df["t"].to_numpy()
    a0g = np.asarray(fresh.a(GRID), float)
    control = control_mask(df)
    x = np.mod(df["x"].to_numpy(), 2 * math.pi)
    v_star, j0 = scaled_optimum(fresh.a(x), fresh.b(x), rho)
    xd, f = df["xdot"].to_numpy(), df["user_force"].to_numpy()
    sets, times, a_hat_mean = [], [], []
    for t0, t1 in set_windows(getattr(user, "effort", None), float(t[-1])):
        ts = np.arange(t0 + SETTLE, t1 + 0.5 * FOLLOW_EVERY, FOLLOW_EVERY)
        ts = ts[ts <= t1]
        if ts.size == 0:
            continue
        idx = np.minimum(np.searchsorted(t, ts), len(t) - 1)
        m = m_all[idx]
        a_err, b_err, a_hat = errors_to_current_truth(c, df, idx, m, fresh)
        times.append(ts)
        a_hat_mean.append(a_hat.mean(axis=1))
        w = (t >= t0 + SETTLE) & (t <= t1)
        row = {
            "start": float(t0),
            "end": float(t1),
            "strength": float(np.mean(m_all[w])),
            "strength_end": float(m[-1]),
            "a_error_end": float(a_err[-1]),
            "b_error_end": float(b_err[-1]),
            "a_error_median": float(np.median(a_err)),
            "b_error_median": float(np.median(b_err)),
            "a_error_max": float(a_err.max()),
            "b_error_max": float(b_err.max()),
            "control_share": float(np.mean(control[w])),
        }
        for label, keep in (("", w), ("_control", w & control)):
            if keep.any():
                rel = (xd[keep] - v_star[keep]) / v_star[keep]
                loss = 1.0 - np.mean(f[keep] * xd[keep]) / np.mean(m_all[keep] * j0[keep])
                row[f"velocity_error_rms{label}"] = float(np.sqrt(np.mean(rel**2)))
                row[f"power_lost{label}"] = float(loss)
            else:
                row[f"velocity_error_rms{label}"] = row[f"power_lost{label}"] = math.nan
        sets.append(row)
    out = {"sets": sets, "truth": getattr(user, "truth_note", "m(t) times the fresh surface")}
    if times:
        ts, a_mean = np.concatenate(times), np.concatenate(a_hat_mean)
        a_bar = float(np.mean(a0g))
        lags = np.arange(0.0, FOLLOW_LAG_MAX + 0.5 * FOLLOW_EVERY, FOLLOW_EVERY)
        # m(t - tau) at every lag in one call (row k: lag k). np.interp is pointwise, so the values are those of one
        # call per lag; but a call costs much more than its points when xp and fp are read-only, as the record's
        # columns are (numpy 2.4.6, measured: 3.5 ms a call on a 300 s record, 0.04 ms on writable copies): 121
        # calls were 0.5 s of a 300 s summary
        shifted = np.interp(ts[None, :] - lags[:, None], t, m_all)
        rms = np.array([np.sqrt(np.mean((a_mean - a_bar * row) ** 2)) for row in shifted])
        i = int(np.argmin(rms))
        scale = float(np.sqrt(np.mean((a_bar * shifted[0]) ** 2)))  # lags[0] = 0: ts - 0.0 is ts
        out["lag"] = {
            "tau": float(lags[i]),
            "rms_relative": float(rms[i] / scale),
            "rms_relative_at_0": float(rms[0] / scale),
        }
    return out
