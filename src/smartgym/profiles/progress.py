"""A user's progress across sessions: ``smartgym user report ID --out DIR`` (issue 15 item 4), for the therapist.

Everything is read from the profile store (:mod:`smartgym.profiles.store`), nothing from the output folders (a
folder may have been moved or removed; the store keeps what a report needs):

- **Strength and optimal velocity per session**, overlaid, coloured by date: the Hill surface each session
  identified (Li & Horowitz Part II eq. 9), ``a(x) = Psi(x) theta_a`` (N m) and ``b(x) = Psi(x) theta_b``
  (N m s/rad) on the stored basis (:class:`~smartgym.circle.basis.PeriodicBasis`: the session's
  ``basis_kind`` and ``basis_size`` N, theta's first N entries a's, the next N b's), and the power-optimal
  velocity ``V*(x) = rho/(rho+1) a(x)/b(x)`` (Part I eq. 6 for J = F xdot^rho; a/2b for rho = 1), rho the
  session's ``objective.rho``.
- **Work and mean power per session** from the summary's ``exercise`` (``work_kJ``, ``mean_power_W``), when the
  session recorded it; "not recorded" otherwise.
- **Training time per session** (s): as the session's controller family reads it from its summary (the
  ``training_time`` hook of :class:`~smartgym.families.registry.Family`: the Part II supervisor's time in
  training), when the family has one.
- **Fatigue within sessions**: the store's ``fatigue`` table, which a session whose user model has a fatigue state
  writes (``user.kind = "hill_3ccr"``: the least residual capacity, when, and at the end); a session without a row
  shows "not recorded".
- **Trends**, each with its 95% confidence band: the session's mean power (W) and mean strength
  ``abar = (1/2 pi) int a(x) dx`` (N m, on a grid of 256 angles) against the session's date.

The trend (:func:`trend`) is the ordinary least-squares line ``y = alpha + beta d`` through the n sessions'
``(d_i, y_i)``, d the days since the first session. With ``dbar``, ``ybar`` the means, ``Sxx = sum (d_i - dbar)^2``
and ``Sxy = sum (d_i - dbar)(y_i - ybar)``: ``beta = Sxy/Sxx``, ``alpha = ybar - beta dbar``. Under the model
``y_i = alpha + beta d_i + e_i``, e_i independent N(0, sigma^2), ``s^2 = sum r_i^2 / (n - 2)`` (r_i the residuals)
is unbiased for sigma^2 and independent of (alpha, beta); the fitted line at d, ``yhat(d) = ybar + beta (d -
dbar)``, is a sum of ybar (variance sigma^2/n) and beta (d - dbar) (variance sigma^2 (d - dbar)^2/Sxx), which are
uncorrelated since ``sum (d_i - dbar) = 0``. So ``Var yhat(d) = sigma^2 (1/n + (d - dbar)^2/Sxx)``, and
``(yhat(d) - E yhat(d)) / (s sqrt(1/n + (d - dbar)^2/Sxx))`` has Student's t distribution with n - 2 degrees of
freedom: the band ``yhat(d) +- t_{n-2, 0.975} s sqrt(1/n + (d - dbar)^2/Sxx)`` covers the true mean line at each
d with probability 95% (pointwise). The slope's own interval is ``beta +- t_{n-2, 0.975} s / sqrt(Sxx)``. With
fewer than 3 sessions (n - 2 = 0: no residual freedom) there is no band; with sessions spanning less than
:data:`MIN_SPAN_DAYS` (one day: sessions minutes apart would give a slope in W/day from a few minutes' noise)
there is no trend at all, and the report says so.

The report names the user by display name (it is for the therapist) and is written only into the folder given.
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smartgym.profiles.store import parse_utc

__all__ = ["Trend", "trend", "SessionView", "Progress", "gather", "curves", "write_progress_report", "INDEX"]

INDEX = "progress.html"
NOT_RECORDED = "not recorded"
#: angles on which the curves are drawn and the mean strength is taken
GRID = 256
LEVEL = 0.95
#: the least span of session dates (days) that a trend per day is fitted over
MIN_SPAN_DAYS = 1.0


@dataclass(frozen=True)
class Trend:
    """A least-squares line ``y = intercept + slope d`` through ``n`` points, with its confidence band (module
    docstring). No band with fewer than 3 points; no line (:attr:`has_line` False, slope 0) when the points span
    less than :data:`MIN_SPAN_DAYS`."""

    n: int
    slope: float
    intercept: float
    slope_se: float | None
    residual_sd: float | None
    t_crit: float | None
    dbar: float
    sxx: float
    span_days: float = 0.0

    def line(self, d) -> np.ndarray:
        """The fitted line at ``d`` (days)."""
        return self.intercept + self.slope * np.asarray(d, float)

    def half_width(self, d) -> np.ndarray | None:
        """The band's half-width at ``d`` (None: no band)."""
        if self.residual_sd is None or self.t_crit is None:
            return None
        d = np.asarray(d, float)
        return self.t_crit * self.residual_sd * np.sqrt(1.0 / self.n + (d - self.dbar) ** 2 / self.sxx)

    @property
    def has_band(self) -> bool:
        return self.residual_sd is not None

    @property
    def has_line(self) -> bool:
        return self.span_days >= MIN_SPAN_DAYS


def trend(d: Sequence[float], y: Sequence[float], level: float = LEVEL) -> Trend | None:
    """The least-squares trend of ``y`` against ``d`` (module docstring); None with fewer than 2 points."""
    from scipy.stats import t as student_t

    d, y = np.asarray(d, float), np.asarray(y, float)
    n = d.size
    if n < 2:
        return None
    dbar, ybar = d.mean(), y.mean()
    sxx = float(np.sum((d - dbar) ** 2))
    span = float(d.max() - d.min())
    if span < MIN_SPAN_DAYS:
        return Trend(n, 0.0, float(ybar), None, None, None, float(dbar), sxx, span)
    slope = float(np.sum((d - dbar) * (y - ybar)) / sxx)
    intercept = float(ybar - slope * dbar)
    if n < 3:
        return Trend(n, slope, intercept, None, None, None, float(dbar), sxx, span)
    r = y - (intercept + slope * d)
    s = float(math.sqrt(np.sum(r**2) / (n - 2)))
    tc = float(student_t.ppf(0.5 + level / 2, n - 2))
    return Trend(n, slope, intercept, s / math.sqrt(sxx), s, tc, float(dbar), sxx, span)


def curves(surface: Mapping[str, Any], x: np.ndarray, rho: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(a(x), b(x), V*(x))`` of a stored surface (Part II eq. 9, Part I eq. 6), x in rad."""
    from smartgym.circle.basis import PeriodicBasis

    n = int(surface["basis_size"])
    theta = np.asarray(surface["theta"], float).reshape(-1)
    basis = PeriodicBasis(str(surface["basis_kind"]), n)
    psi = basis.values(np.asarray(x, float))
    a, b = psi @ theta[:n], psi @ theta[n : 2 * n]
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(b > 0, rho / (rho + 1.0) * a / np.where(b > 0, b, 1.0), np.nan)
    return a, b, v


@dataclass(frozen=True)
class SessionView:
    """One session as the report shows it (None: not recorded)."""

    id: int
    started: _dt.datetime
    days: float
    scenario: str
    simulated: bool
    duration_s: float
    work_kJ: float | None
    mean_power_W: float | None
    training_s: float | None
    rho: float
    a: np.ndarray | None = field(default=None, repr=False)
    v_star: np.ndarray | None = field(default=None, repr=False)
    mean_a: float | None = None
    fatigue: Mapping[str, Any] | None = None

    @property
    def date(self) -> str:
        return self.started.strftime("%Y-%m-%d %H:%M")


@dataclass(frozen=True)
class Progress:
    """What the report shows: the user, the angle grid, the sessions in time order and the two trends."""

    user: Mapping[str, Any]
    x: np.ndarray
    sessions: list[SessionView]
    power_trend: Trend | None
    strength_trend: Trend | None


def _started(text: str) -> _dt.datetime:
    """The session's start in UTC, as the page labels it."""
    return parse_utc(text)


def _number(mapping: Any, *keys: str) -> float | None:
    node = mapping
    for k in keys:
        if not isinstance(node, Mapping) or k not in node:
            return None
        node = node[k]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        return None
    return float(node)


def _finite_mean(values: np.ndarray | None) -> float | None:
    """The mean of the finite entries of ``values`` (V* is NaN where b <= 0), None when there are none (V* of a
    surface stored before its finiteness was checked, or b <= 0 everywhere): no NaN in the report."""
    if values is None:
        return None
    ok = np.asarray(values, float)
    ok = ok[np.isfinite(ok)]
    return float(np.mean(ok)) if ok.size else None


def _rho(scenario_toml: str) -> float:
    try:
        rho = tomllib.loads(scenario_toml).get("objective", {}).get("rho", 1.0)
    except tomllib.TOMLDecodeError:
        return 1.0
    return float(rho) if isinstance(rho, (int, float)) and not isinstance(rho, bool) else 1.0


def gather(store, user_id: str) -> Progress:
    """The report's data for ``user_id`` (:class:`~smartgym.profiles.store.UnknownUser` if none)."""
    from smartgym.families.registry import time_in_training

    user = store.user(user_id)  # the store's reads, not its access dump (export): arrays stay arrays
    x = np.linspace(0.0, 2 * math.pi, GRID, endpoint=False)
    # in time order: the store sorts the start's text, which is not the time's order across UTC offsets
    rows = sorted(store.sessions(user_id), key=lambda s: (_started(s["started"]), s["id"]))
    first = min((_started(s["started"]) for s in rows), default=None)
    sessions = []
    for s in rows:
        started = _started(s["started"])
        rho = _rho(store.scenario_toml(s["id"]))
        surface = store.surface(s["id"])
        a = v = mean_a = None
        if surface is not None:
            a, _, v = curves(surface, x, rho)
            mean_a = float(np.mean(a)) if np.all(np.isfinite(a)) else None  # abar is over the whole circle
        summary = s.get("summary") or {}
        sessions.append(
            SessionView(
                id=int(s["id"]), started=started, days=(started - first).total_seconds() / 86400.0,
                scenario=str(s["scenario"]), simulated=bool(s["simulated"]), duration_s=float(s["duration_s"]),
                work_kJ=_number(summary, "exercise", "work_kJ"),
                mean_power_W=_number(summary, "exercise", "mean_power_W"),
                training_s=time_in_training(s["controller"], summary), rho=rho, a=a, v_star=v, mean_a=mean_a,
                fatigue=store.fatigue(s["id"]),
            )
        )  # fmt: skip
    powered = [(s.days, s.mean_power_W) for s in sessions if s.mean_power_W is not None]
    strong = [(s.days, s.mean_a) for s in sessions if s.mean_a is not None]
    return Progress(
        user, x, sessions, trend(*zip(*powered, strict=True)) if powered else None,
        trend(*zip(*strong, strict=True)) if strong else None,
    )  # fmt: skip


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return NOT_RECORDED if v is None else format(v, spec)


def _fatigue(f: Mapping[str, Any] | None) -> str:
    """The session's fatigue cell: a fatigue model's residual capacity (3CC-r's ``least_capacity``, its time, and
    ``final_capacity``: fractions of the fresh maximum) when its data gives it, else that a row was recorded."""
    if f is None:
        return NOT_RECORDED
    data = f.get("data") if isinstance(f.get("data"), Mapping) else {}
    least, when, final = (_number(data, k) for k in ("least_capacity", "least_capacity_time", "final_capacity"))
    model = f.get("model") or "model not given"
    if least is not None and when is not None and final is not None:
        return f"least capacity {least:.0%} at {when:.0f} s, {final:.0%} at the end ({model})"
    return f"recorded ({model}, {f.get('recorded_at') or 'time not given'})"


def _figures(p: Progress) -> dict[str, tuple[bytes, str]]:
    import matplotlib
    from matplotlib.colors import Normalize

    from smartgym.results.pages import new_figure, png

    out: dict[str, tuple[bytes, str]] = {}
    who = f"user {p.user['id']}"
    days = [s.days for s in p.sessions]
    norm = Normalize(min(days, default=0.0), max(max(days, default=0.0), min(days, default=0.0) + 1e-9))
    cmap = matplotlib.colormaps["viridis"]
    surfaced = [s for s in p.sessions if s.a is not None]
    if surfaced:
        fig, (ax_a, ax_v) = new_figure(6.4, rows=2, sharex=True)
        for s in surfaced:
            c = cmap(norm(s.days))
            ax_a.plot(p.x, s.a, color=c, label=f"{s.date} (#{s.id})")
            ax_v.plot(p.x, s.v_star, color=c)
        ax_a.set(ylabel="strength a(x) (N m)", title=f"{who}: identified strength and optimal velocity per session")
        ax_v.set(xlabel="crank angle x (rad)", ylabel="optimal velocity V*(x) (rad/s)")
        ax_a.legend(fontsize="small", title="session (UTC)", ncol=2 if len(surfaced) > 6 else 1)
        caption = (
            "Strength a(x) (N m) and power-optimal velocity V*(x) = ρ/(ρ+1) a/b (rad/s) identified in each session "
            "(Li & Horowitz Part II eq. 9, Part I eq. 6), coloured by date"
        )
        out["strength"] = (png(fig), caption)

    def per_session(name: str, getter, ylabel: str, caption: str) -> None:
        pts = [(s.days, getter(s)) for s in p.sessions if getter(s) is not None]
        if not pts:
            return
        fig, ax = new_figure(3.2)
        d, y = zip(*pts, strict=True)
        ax.plot(d, y, "o-", color="#1f77b4")
        ax.set(xlabel="days since the first session (d)", ylabel=ylabel, title=f"{who}: {caption.lower()}")
        out[name] = (png(fig), caption)

    per_session("work", lambda s: s.work_kJ, "work (kJ)", "Work per session (kJ)")
    per_session("mean_power", lambda s: s.mean_power_W, "mean power (W)", "Mean power per session (W)")
    per_session("training", lambda s: s.training_s, "time in training (s)", "Time in training per session (s)")

    for name, tr, getter, ylabel in (
        ("trend_power", p.power_trend, lambda s: s.mean_power_W, "mean power (W)"),
        ("trend_strength", p.strength_trend, lambda s: s.mean_a, "mean strength ā (N m)"),
    ):
        if tr is None:
            continue
        pts = [(s.days, getter(s)) for s in p.sessions if getter(s) is not None]
        d, y = (np.asarray(v, float) for v in zip(*pts, strict=True))
        fig, ax = new_figure(3.4)
        ax.plot(d, y, "o", color="#1f77b4", label="sessions")
        grid = np.linspace(d.min(), d.max(), 100) if d.max() > d.min() else d
        if tr.has_line:
            slope = f"{tr.slope:+.3g} {_unit(ylabel)}/day"
            ax.plot(grid, tr.line(grid), color="#d62728", label=f"least-squares line: {slope}")
        hw = tr.half_width(grid)
        if hw is not None:
            ax.fill_between(grid, tr.line(grid) - hw, tr.line(grid) + hw, color="#d62728", alpha=0.2,
                            label="95% confidence band of the line")  # fmt: skip
        ax.set(xlabel="days since the first session (d)", ylabel=ylabel, title=f"{who}: trend of the {ylabel}")
        ax.legend(fontsize="small")
        out[name] = (png(fig), f"Trend of the {ylabel} against the session date: " + _trend_text(tr, ylabel))
    return out


def _unit(ylabel: str) -> str:
    return ylabel[ylabel.rfind("(") + 1 : -1] if "(" in ylabel else ""


def _trend_text(tr: Trend | None, ylabel: str) -> str:
    if tr is None:
        return f"no session recorded the {ylabel.split(' (')[0]}"
    unit = _unit(ylabel)
    if not tr.has_line:
        return f"{tr.n} session(s), all within {MIN_SPAN_DAYS:g} day: no trend"
    if not tr.has_band:
        return (
            f"{tr.slope:+.3g} {unit}/day through {tr.n} sessions; fewer than 3 sessions: too few for its "
            "uncertainty (no confidence band)"
        )
    hw = tr.t_crit * tr.slope_se
    return (
        f"{tr.slope:+.3g} {unit}/day (95% CI {tr.slope - hw:+.3g} to {tr.slope + hw:+.3g}) over {tr.n} sessions; "
        f"the band is the 95% confidence band of the line"
    )


def render(p: Progress, figs: Mapping[str, tuple[bytes, str]]) -> str:
    """The report's HTML (self-contained: :mod:`smartgym.results.pages`)."""
    from smartgym.results import pages

    u = p.user
    n = len(p.sessions)
    span = f", {p.sessions[0].date} to {p.sessions[-1].date} (UTC)" if n else ""
    sub = f"user {u['id']}; {n} session(s){span}"
    fig = lambda name: pages.figure_html(f"{name}.png", *figs[name]) if name in figs else ""  # noqa: E731
    rows = [
        [str(s.id), s.date, s.scenario, "simulation" if s.simulated else "machine", f"{s.duration_s:.4g}",
         _fmt(s.work_kJ), _fmt(s.mean_power_W), _fmt(s.training_s), _fmt(s.mean_a),
         _fmt(_finite_mean(s.v_star)), _fatigue(s.fatigue)]
        for s in p.sessions
    ]  # fmt: skip
    header = ["#", "start (UTC)", "scenario", "kind", "duration (s)", "work (kJ)", "mean power (W)",
              "time in training (s)", "mean strength ā (N m)", "mean V* (rad/s)", "fatigue"]  # fmt: skip
    body = [f"<h2>Sessions</h2>\n{pages.table_html(header, rows) if rows else '<p>No session recorded.</p>'}"]
    body.append(
        '<p class="note">"not recorded": the session did not record it (work and power come from the session\'s '
        "exercise metrics, time in training from the self-optimizing controller's supervisor, strength from the "
        "Hill surface it identified).</p>"
    )
    body.append("<h2>Strength and optimal velocity</h2>\n" + (fig("strength") or f"<p>{NOT_RECORDED}: no session "
                "identified a Hill surface.</p>"))  # fmt: skip
    body.append("<h2>Work and mean power</h2>\n" + (fig("work") + fig("mean_power") or f"<p>{NOT_RECORDED}: no "
                "session recorded exercise metrics.</p>"))  # fmt: skip
    body.append("<h2>Time in training</h2>\n" + (fig("training") or f"<p>{NOT_RECORDED}: no session's controller "
                "trains (the self-optimizing controller's supervisor records it).</p>"))  # fmt: skip
    recorded = [s for s in p.sessions if s.fatigue is not None]
    body.append(
        "<h2>Fatigue within sessions</h2>\n<p>"
        + (
            f"{len(recorded)} of {n} session(s) recorded fatigue; see the table."
            if recorded
            else f"{NOT_RECORDED}: no session recorded the fatigue it saw (the profile store's fatigue table is "
            "empty for this user)."
        )
        + "</p>"
    )
    body.append("<h2>Trends</h2>")
    for name, tr, label in (("trend_power", p.power_trend, "mean power (W)"),
                            ("trend_strength", p.strength_trend, "mean strength ā (N m)")):  # fmt: skip
        body.append(f"<p><b>{pages.esc(label)}</b>: {pages.esc(_trend_text(tr, label))}.</p>\n{fig(name)}")
    return pages.page(f"Progress of {u['name']}", sub, "\n".join(body) + "\n")


def write_progress_report(store, user_id: str, out: str | Path) -> Path:
    """Write ``progress.html`` and its PNGs into ``out``, all or nothing; returns the folder."""
    from smartgym.results import pages

    p = gather(store, user_id)
    figs = _figures(p)
    files: dict[str, bytes | str] = {f"{name}.png": data for name, (data, _) in figs.items()}
    files[INDEX] = render(p, figs)
    return pages.write_page_folder(out, files, INDEX)
