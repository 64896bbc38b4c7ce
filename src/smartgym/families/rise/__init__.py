"""Robust (RISE) velocity tracking with an online extremum search (Kapadia, Tatlicioglu & Dawson 2009)."""

from smartgym.families.registry import CRANK_MACHINES, CRANK_USERS, Family

FAMILY = Family(
    name="rise",
    kinds=("rise",),
    schema="smartgym.families.rise.scenario:SCHEMA",
    build="smartgym.families.rise.scenario:build",
    assumptions="smartgym.families.rise.scenario:assumptions",
    summarize="smartgym.families.rise.summary:summarize",
    figures=("smartgym.results.figures_rise",),
    reproductions=("smartgym.reproductions:KAPADIA_2009",),
    accepts={
        "machine.kind": CRANK_MACHINES,
        "user.kind": CRANK_USERS,
        "reference.kind": ("extremum_search", "constant"),
    },  # fmt: skip
    why={"reference.kind": "the rise controller tracks a velocity set-point (Kapadia Sec. V), not a field"},
    doc="Kapadia, Tatlicioglu & Dawson: RISE tracking and the online Brent search.",
)
