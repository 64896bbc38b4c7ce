"""Reproductions of the papers' results: ``smartgym reproduce NAME``.

Each reproduction runs a set of scenarios, saves every run in a subfolder of its output folder (each one
keeps the output contract), draws the comparison figures the paper's claims call for, and checks the
claims as numbers: ``run(outdir)`` returns ``{"checks": [{"name", "passed", "detail"}], ...}``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Reproduction:
    """A reproduction: its name, a one-line description, and the module whose ``reproduce(outdir, progress)``
    runs it (imported only then: listing the reproductions loads none of them, nor numba or matplotlib)."""

    name: str
    description: str
    module: str

    @property
    def runner(self) -> Callable[..., dict]:
        return importlib.import_module(f"smartgym.reproductions.{self.module}").reproduce

    def run(self, outdir: Path, progress: Callable[[float], None] | None = None) -> dict:
        return self.runner(Path(outdir), progress)


LI_HOROWITZ_PART1 = Reproduction(
    "li-horowitz-part1",
    "Li & Horowitz 1997 Part I: Theorem 1 (PVFC), Theorem 2 (decay >= zeta/2), passivity for non-Hill users",
    "li_horowitz_part1",
)
LI_HOROWITZ_PART2 = Reproduction(
    "li-horowitz-part2",
    "Li & Horowitz 1997 Part II Sec. V: identification, optimal exercise, training rarer, fatigue, Figs. 3-8",
    "li_horowitz_part2",
)
KAPADIA_2009 = Reproduction(
    "kapadia-2009",
    "Kapadia, Tatlicioglu & Dawson 2009 Sec. VI: RISE tracking, the online Brent search, Figs. 1-5",
    "kapadia_2009",
)
ALLEN_2020 = Reproduction(
    "allen-2020",
    "Allen, Stubbs & Dixon 2020 Sec. V: switched FES/motor curls with ICL, both subsystems identified",
    "allen_2020",
)
#: across the families: no one family's
SAMPLED_PASSIVITY = Reproduction(
    "sampled-passivity",
    "Sampled control: passivity of every controller sampled from 2 kHz to 50 Hz, with an encoder, with and "
    "without the passivity layer",
    "sampled_passivity",
)


def _registered() -> dict[str, Reproduction]:
    """Every family's reproductions (:mod:`smartgym.families`), a plug-in's too, then those across families."""
    from smartgym.families.registry import families, load_object

    found = [load_object(spec) for family in families() for spec in family.reproductions]
    return {r.name: r for r in (*found, SAMPLED_PASSIVITY)}


REPRODUCTIONS: dict[str, Reproduction] = _registered()
__all__ = [
    "ALLEN_2020",
    "KAPADIA_2009",
    "LI_HOROWITZ_PART1",
    "LI_HOROWITZ_PART2",
    "REPRODUCTIONS",
    "Reproduction",
    "SAMPLED_PASSIVITY",
]
