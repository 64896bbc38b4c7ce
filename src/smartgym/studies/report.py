"""The league of a study (issue 17 item 2): ``smartgym study report DIR`` writes ``DIR/report/league.html`` (and
the ranking as Markdown, ``league.md``).

- **Ranking per metric** (:data:`smartgym.studies.metrics.LEAGUE`): each controller's mean over its finished cases
  with a 95% confidence interval (the bootstrap percentile interval of the mean, Efron & Tibshirani 1993 ch. 13,
  :data:`RESAMPLES` resamples from a fixed seed, so the page is the same every time), ranked by the mean in the
  metric's better direction; how many cases each mean is over.
- **Distributions per controller**: each metric's values per controller (a box of the quartiles, whiskers to the
  5th and 95th percentiles, every case a dot).
- **Where each controller fails**: its failed cases (the reason) and its worst cases by the power lost against the
  user's V*, with the users' parameters; each a link to the case's scenario (``case-<id>.toml`` beside the page,
  which ``smartgym run`` runs alone).

The page is written as every page of several runs (:mod:`smartgym.results.pages`): self-contained, all or nothing.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from smartgym.results import pages
from smartgym.studies import dataset
from smartgym.studies.metrics import LEAGUE, SHARES

INDEX = "league.html"
#: the ranking as Markdown tables (for a paper's notes, a README, the docs' worked example)
MARKDOWN = "league.md"
REPORT = "report"
#: the bootstrap's resamples and seed (the confidence intervals are the same on every run of the report)
RESAMPLES = 2000
SEED = 20261218
#: the worst cases listed per controller
WORST = 5


def mean_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float, float] | None:
    """(mean, low, high): the mean and its bootstrap percentile interval; None without values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    rng = np.random.default_rng(SEED)
    means = v[rng.integers(0, v.size, size=(RESAMPLES, v.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(v.mean()), float(lo), float(hi)


def ranking(df: pd.DataFrame) -> list[dict]:
    """Per metric, the controllers ranked: ``{"metric", "label", "unit", "better", "rows": [(rank, controller,
    n, mean, low, high)]}`` over the finished (ok) cases."""
    ok = df[df["status"] == "ok"]
    out = []
    for col, label, unit, better in LEAGUE:
        if col not in ok:
            continue
        rows = []
        for controller, group in ok.groupby("controller", observed=True):
            ci = mean_ci(pd.to_numeric(group[col], errors="coerce").to_numpy(dtype=float, na_value=np.nan))
            if ci is not None:
                n = int(pd.to_numeric(group[col], errors="coerce").notna().sum())
                rows.append((str(controller), n, *ci))
        rows.sort(key=lambda r: -r[2] if better == "higher" else r[2])
        ranks, previous = [], None
        for i, r in enumerate(rows):  # equal means share a rank (competition ranking: 1, 1, 3)
            ranks.append(ranks[-1] if previous is not None and r[2] == previous else i + 1)
            previous = r[2]
        out.append({"metric": col, "label": label, "unit": unit, "better": better,
                    "rows": [(k, *r) for k, r in zip(ranks, rows, strict=True)]})  # fmt: skip
    return out


def ranking_markdown(study, df: pd.DataFrame) -> str:
    """The ranking (:func:`ranking`) as Markdown: how many cases finished and failed per controller, then one table
    per metric, a row per controller."""
    lines = [f"# League: {study.name}", ""]
    if study.description:
        lines += [study.description, ""]
    lines += ["| controller | cases | finished | failed |", "|---|---:|---:|---:|"]
    for controller, group in df.groupby("controller", observed=True):
        ok = int((group["status"] == "ok").sum())
        lines.append(f"| {controller} | {len(group)} | {ok} | {len(group) - ok} |")
    for r in ranking(df):
        unit = f" ({r['unit']})" if r["unit"] != "1" else ""
        lines += ["", f"## {r['label']}{unit}, {r['better']} is better", "",
                  "| rank | controller | cases | mean | 95% interval |", "|---:|---|---:|---:|---|"]  # fmt: skip
        lines += [f"| {k} | {c} | {n} | {_num(m)} | {_num(lo)} .. {_num(hi)} |" for k, c, n, m, lo, hi in r["rows"]]
    return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _figure(df: pd.DataFrame, col: str, label: str, unit: str) -> bytes | None:
    from matplotlib.patches import Rectangle

    ok = df[df["status"] == "ok"]
    groups = [(str(c), pd.to_numeric(g[col], errors="coerce").dropna().to_numpy(float))
              for c, g in ok.groupby("controller", observed=True)]  # fmt: skip
    groups = [(c, v) for c, v in groups if v.size]
    if not groups:
        return None
    fig, ax = pages.new_figure(0.45 * len(groups) + 1.2)
    for i, (_, v) in enumerate(groups):
        q5, q25, q50, q75, q95 = np.quantile(v, [0.05, 0.25, 0.5, 0.75, 0.95])
        ax.add_patch(Rectangle((q25, i - 0.3), q75 - q25, 0.6, facecolor="#dde6f0", edgecolor="k", lw=0.8))
        ax.plot([q50, q50], [i - 0.3, i + 0.3], color="k", lw=1.2)
        ax.plot([q5, q25], [i, i], color="k", lw=0.8)
        ax.plot([q75, q95], [i, i], color="k", lw=0.8)
        jitter = np.random.default_rng(SEED + i).uniform(-0.2, 0.2, v.size)
        ax.plot(v, i + jitter, ".", ms=3, color="C0", alpha=0.6)
    ax.set_yticks(range(len(groups)), [c for c, _ in groups])
    ax.set_ylim(-0.7, len(groups) - 0.3)
    ax.set_xlabel(f"{label} ({unit})" if unit and unit != "1" else label)
    return pages.png(fig)


def write_report(out: Path, report: Path | None = None) -> Path:
    """Write the league of the study in ``out`` into ``report`` (default ``out/report``), all or nothing."""
    from smartgym.studies.cases import cases
    from smartgym.studies.schema import load_study

    out = Path(out)
    study_file = out / dataset.RESOLVED_FILE
    if not study_file.is_file():
        from smartgym.scenarios.schema import fail

        fail("DIR", f"{out} holds no study ({dataset.RESOLVED_FILE} is missing)",
             "give a folder `smartgym study` wrote")  # fmt: skip
    study = load_study(study_file)
    df = dataset.load(out)
    report = Path(report) if report is not None else out / REPORT
    _check_report_folder(report)
    by_id = {c.id: c for c in cases(study)}
    files: dict[str, bytes | str] = {}
    body = [f"<p>{pages.esc(study.description)}</p>\n"] if study.description else []
    total = len(by_id)
    failed = int((df["status"] == "failed").sum()) if len(df) else 0
    body.append(f"<p>{len(df)} of {total} cases finished, {failed} failed; {len(study.controllers)} controllers, "
                f"{study.population.size} users, {study.replicates} replicate(s).</p>\n")  # fmt: skip
    body.append("<h2>Ranking</h2>\n<p class=\"note\">Mean over each controller's finished cases, with its 95% "
                "bootstrap interval; rank 1 is the best in the metric's direction.</p>\n")  # fmt: skip
    for r in ranking(df):
        head = f"{r['label']} ({r['unit']}), {r['better']} is better" if r["unit"] != "1" else \
            f"{r['label']}, {r['better']} is better"  # fmt: skip
        body.append(f"<h3>{pages.esc(head)}</h3>\n")
        body.append(pages.table_html(["rank", "controller", "cases", "mean", "95% interval"],
                                     [[str(k), c, str(n), _num(m), f"{_num(lo)} .. {_num(hi)}"]
                                      for k, c, n, m, lo, hi in r["rows"]]))  # fmt: skip
    body.append("<h2>Distributions</h2>\n")
    for col, label, unit, _ in LEAGUE:
        if col in df and col not in SHARES:
            data = _figure(df, col, label, unit)
            if data is not None:
                files[f"{col}.png"] = data
                body.append(pages.figure_html(f"{col}.png", data, f"{label} per controller: quartiles, 5-95%, "
                                              "each case a dot"))  # fmt: skip
    body.append("<h2>Where each controller fails</h2>\n")
    params = [c for c in df.columns if c.startswith("p.")]
    for controller, group in df.groupby("controller", observed=True):
        body.append(f"<h3>{pages.esc(str(controller))}</h3>\n")
        rows = []
        bad = group[group["status"] == "failed"]
        worst = group[group["status"] == "ok"]
        if "power_gap" in worst:
            worst = worst.assign(_g=pd.to_numeric(worst["power_gap"], errors="coerce")).dropna(subset="_g")
            worst = worst.sort_values("_g", ascending=False).head(WORST)
        else:
            worst = worst.head(0)
        for _, row in pd.concat([bad, worst]).iterrows():
            case = by_id.get(row["case_id"])
            link = _case_file(files, case, row["case_id"])
            what = f"failed: {row['reason']}" if row["status"] == "failed" else \
                f"power lost {100 * float(row['power_gap']):.1f}%"  # fmt: skip
            rows.append((row["case_id"], what, ", ".join(f"{p[2:]} = {_num(float(row[p]))}" for p in params
                                                          if pd.notna(row[p])), link))  # fmt: skip
        if not rows:
            body.append("<p>No failed case.</p>\n")
            continue
        html = ['<div class="scroll"><table>\n<tr><th>case</th><th>what</th><th>user</th></tr>\n']
        for case_id, what, user, link in rows:
            html.append(f'<tr><td><a href="{pages.esc(link)}">{pages.esc(case_id)}</a></td>'
                        f"<td>{pages.esc(what)}</td><td>{pages.esc(user)}</td></tr>\n")  # fmt: skip
        html.append("</table></div>\n")
        body.append("".join(html))
    files[MARKDOWN] = ranking_markdown(study, df)
    files[INDEX] = pages.page(f"League: {study.name}", f"{len(study.controllers)} controllers on "
                              f"{study.population.size} virtual users", "".join(body))  # fmt: skip
    return _write(report, files)


def _ours(name: str) -> bool:
    """A file this report writes: the page, its Markdown ranking, its PNGs, the cases' scenarios."""
    return name in (INDEX, MARKDOWN) or name.endswith(".png") or (name.startswith("case-") and name.endswith(".toml"))


def _check_report_folder(folder: Path) -> None:
    from smartgym.scenarios.schema import fail

    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        fail("--out", f"{folder} exists and is not a folder", "choose a new folder")
    if folder.is_dir():
        foreign = sorted(p.name for p in folder.iterdir() if not (p.is_file() and _ours(p.name)))
        if foreign:
            fail("--out", f"{folder} holds {', '.join(foreign[:3])}, which the league does not write",
                 "choose a new folder, or one a previous report wrote")  # fmt: skip


def _write(folder: Path, files: dict) -> Path:
    """``files`` as the folder, all or nothing (:func:`smartgym.results.save.write_folder`)."""
    from smartgym.results.save import write_folder

    def write(tmp: Path) -> None:
        for name, content in files.items():
            (tmp / name).write_bytes(content.encode("utf-8") if isinstance(content, str) else content)

    return write_folder(
        folder,
        write,
        lambda: _check_report_folder(folder),
        is_ours=lambda p: p.is_dir() and all(q.is_file() and _ours(q.name) for q in p.iterdir()),
    )


def _case_file(files: dict, case, case_id: str) -> str:
    """The case's scenario as ``cases/<id>.toml`` in the report (its resolved TOML; a refused one's overrides)."""
    name = "case-" + case_id.replace("/", "-") + ".toml"
    if case is None:
        files[name] = f"# case {case_id}: not in the study file any more\n"
        return name
    try:
        files[name] = case.scenario.to_toml()
    except Exception as e:  # refused: the base and the overrides that made it, and why
        lines = [f"# case {case_id} was refused: {e}", f"# base scenario: {case.controller.scenario}",
                 "# overrides (smartgym run BASE --set ...):"] + [f"#   {o}" for o in case.overrides]  # fmt: skip
        files[name] = "\n".join(lines) + "\n"
    return name
