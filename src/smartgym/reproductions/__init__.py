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
        return importlib.import_module(self.module).reproduce

    def run(self, outdir: Path, progress: Callable[[float], None] | None = None) -> dict:
        return self.runner(Path(outdir), progress)


#: across the families: no one family's
SAMPLED_PASSIVITY = Reproduction(
    "sampled-passivity",
    "Sampled control: passivity of every controller sampled from 2 kHz to 50 Hz, with an encoder, with and "
    "without the passivity layer",
    "smartgym.reproductions.sampled_passivity",
)


def _registered() -> dict[str, Reproduction]:
    """Every family's reproductions (:mod:`smartgym.families`), a plug-in's too, then those across families."""
    from smartgym.families.registry import families, load_object

    found = [load_object(spec) for family in families() for spec in family.reproductions]
    return {r.name: r for r in (*found, SAMPLED_PASSIVITY)}


def __getattr__(name: str):
    """``REPRODUCTIONS``: name -> :class:`Reproduction`, read from the registry when asked (a family registered
    later, a plug-in's, is in it; and the families, which import this module, may load first)."""
    if name == "REPRODUCTIONS":
        return _registered()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "REPRODUCTIONS",
    "Reproduction",
    "SAMPLED_PASSIVITY",
]
