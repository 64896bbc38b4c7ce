"""Self-optimizing control (Li & Horowitz 1997, Part II): adaptive dynamic damping with a force observer, the
training and optimal fields, and the excitation supervisor that switches them."""

from smartgym.families.registry import CRANK_MACHINES, CRANK_USERS, Family

FAMILY = Family(
    name="self_optimizing",
    kinds=("self_optimizing",),
    schema="smartgym.families.self_optimizing.scenario:SCHEMA",
    build="smartgym.families.self_optimizing.scenario:build",
    assumptions="smartgym.families.self_optimizing.scenario:assumptions",
    summarize="smartgym.families.self_optimizing.summary:summarize",
    figures=("smartgym.results.figures_part2",),
    reproductions=("smartgym.reproductions:LI_HOROWITZ_PART2",),
    accepts={"machine.kind": CRANK_MACHINES, "user.kind": CRANK_USERS, "reference.kind": ("optimal",)},
    why={"reference.kind": "the self-optimizing controller generates its own reference (Part II Sec. IV)"},
    doc="Li & Horowitz Part II: identification of the Hill surface and optimal exercise.",
)
