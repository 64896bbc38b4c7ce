"""The league of a study (issue 17 item 2): its statistics, its page, in a real headless browser."""

from __future__ import annotations

from html.parser import HTMLParser

import numpy as np
import pytest
from click.testing import CliRunner

from browser import browser  # noqa: F401 (the fixture)
from smartgym.cli import cli
from smartgym.scenarios.loader import parse_scenario
from smartgym.studies.report import mean_ci, ranking
from test_studies_run import make


def test_the_bootstrap_interval_of_the_mean_is_the_normal_one_for_a_large_sample():
    """For n = 400 draws of N(0, 1), the bootstrap percentile interval of the mean is close to the normal theory's
    mean +/- 1.96 s / sqrt(n) (the bootstrap distribution of the mean is asymptotically normal with that spread:
    Efron & Tibshirani 1993 ch. 13): its half-width within 10%, centred on the mean within 0.1 s / sqrt(n). A
    constant sample's interval is the constant itself."""
    v = np.random.default_rng(5).standard_normal(400)
    mean, lo, hi = mean_ci(v)
    half = 1.96 * v.std(ddof=1) / np.sqrt(v.size)
    assert mean == pytest.approx(v.mean(), abs=1e-15)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.1)
    assert (hi + lo) / 2 == pytest.approx(mean, abs=0.1 / np.sqrt(v.size))
    assert mean_ci(np.full(7, 2.5)) == (2.5, 2.5, 2.5) and mean_ci(np.array([])) is None


def test_ranking_follows_each_metrics_direction_and_ties_share_a_rank():
    import pandas as pd

    df = pd.DataFrame({
        "controller": ["a"] * 3 + ["b"] * 3 + ["c"] * 3,
        "status": ["ok"] * 9,
        "mean_power_W": [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0],
        "power_gap": [0.3, 0.3, 0.3, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2],
    })  # fmt: skip
    by = {r["metric"]: [(k, c) for k, c, *_ in r["rows"]] for r in ranking(df)}
    assert by["mean_power_W"] == [(1, "b"), (2, "a"), (2, "c")]  # higher is better; a and c tie
    assert by["power_gap"] == [(1, "b"), (2, "c"), (3, "a")]  # lower is better


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links = []

    def handle_starttag(self, tag, attrs):
        self.links += [v for k, v in attrs if k in ("src", "href") and v and not v.startswith("data:")]


@pytest.fixture(scope="module")
def league(tmp_path_factory):
    root = tmp_path_factory.mktemp("league")
    text, path = make(root, size=3)
    res = CliRunner().invoke(cli, ["study", str(path), "--out", str(root / "out")])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli, ["study", "report", str(root / "out")])
    assert res.exit_code == 0, res.output
    return root / "out" / "report"


def test_the_league_links_every_failure_to_a_scenario_that_runs_alone(league):
    """The page embeds its figures and links only the cases' scenarios beside it: each failed case (the plug-in's 3)
    and each of the worst cases, every link a file there, the ones that ran parseable scenarios."""
    page = (league / "league.html").read_text()
    parser = _Links()
    parser.feed(page)
    assert parser.links and all(link.startswith("case-") and (league / link).is_file() for link in parser.links)
    failed = [link for link in parser.links if link.startswith("case-raises-")]
    assert len(failed) == 3 and "ZeroDivisionError" in page
    for link in parser.links:
        if link.startswith("case-damping-"):
            assert parse_scenario((league / link).read_text()).data["name"].startswith("small-damping-")


def test_the_league_renders_in_a_browser(league, browser):  # noqa: F811
    """In headless chromium: no script error, every figure decoded, nothing wider than a phone."""
    browser.open(league / "league.html")
    assert browser.script_errors() == [] and browser.broken_images() == []
    sizes = browser.driver.execute_script("return Array.from(document.images).map(i => i.naturalWidth);")
    assert sizes and all(w > 100 for w in sizes)
    browser.phone()
    assert browser.overflow() == 0


def test_the_markdown_league_holds_the_datasets_counts_and_means(league):
    """league.md: a row per controller with its cases (3 each: the damping controller's finished, the plug-in's
    failed), and per metric the mean over the finished cases, as pandas computes it from the dataset."""
    from smartgym.studies import dataset

    df = dataset.load(league.parent)
    text = (league / "league.md").read_text()
    assert "| damping | 3 | 3 | 0 |" in text and "| raises | 3 | 0 | 3 |" in text
    ok = df[df.status == "ok"]
    section = text.split("## mean power (W), higher is better", 1)[1].split("\n## ", 1)[0]
    row = next(line for line in section.splitlines() if line.startswith("| 1 | damping |"))
    assert float(row.split("|")[4]) == pytest.approx(float(ok.mean_power_W.mean()), rel=5e-4)
