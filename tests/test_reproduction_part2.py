"""The pieces of the Part II reproduction that its full run (tests/test_outputs.py) does not isolate."""

from __future__ import annotations

from smartgym.reproductions import li_horowitz_part2 as rep


def test_ensemble_seeds_reach_the_user_and_the_supervisor():
    """A scenario holds every seed resolved at loading, so changing [simulation] seed alone would leave the
    fluctuation and the supervisor's draws as they were: the ensemble must set all three."""
    a, b = rep.ensemble_scenario(11).data, rep.ensemble_scenario(12).data
    assert (a["simulation"]["seed"], a["user"]["effort"]["seed"], a["controller"]["supervisor"]["seed"]) == (11,) * 3
    assert (b["simulation"]["seed"], b["user"]["effort"]["seed"], b["controller"]["supervisor"]["seed"]) == (12,) * 3
