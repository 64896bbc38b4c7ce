"""The cases of a study: controllers x users x replicates, each a validated scenario that ``smartgym run`` runs alone.

A case's scenario is its controller entry's scenario with, in this order, the entry's overrides, the user's values
(the parameters that apply to the entry), its name and its seed. Its seed derives from (study seed, user, replicate)
and not from the controller: every controller meets the same person with the same variability and noise (common
random numbers, so that the league's differences are the controllers', not the draws'). Its id,
``<controller>/u<user>/r<replicate>``, and its scenario's hash (:attr:`Case.digest`: the resolved scenario's TOML)
do not depend on the order in which cases are made or run, nor on the backend.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from smartgym.scenarios.schema import ScenarioError, fail
from smartgym.studies.population import users
from smartgym.studies.schema import ControllerEntry, Study, _toml_value

#: the stream of the cases' seeds, apart from the population's (smartgym.studies.population)
CASE_STREAM = 0x63617365  # "case"


def case_seed(study_seed: int, user: int, replicate: int) -> int:
    """The scenario seed of (user, replicate): 31 bits of the generator seeded by (study seed, "case", user,
    replicate), so that neighbouring users and replicates get unrelated seeds."""
    ss = np.random.SeedSequence([study_seed, CASE_STREAM, user, replicate])
    return int(ss.generate_state(1, np.uint32)[0] >> 1)


@dataclass(frozen=True)
class Case:
    """One run of a study: the entry, the user's index and values, the replicate, the seed."""

    study: str
    controller: ControllerEntry
    user: int
    values: tuple[tuple[str, float], ...]
    replicate: int
    seed: int

    @property
    def id(self) -> str:
        return f"{self.controller.name}/u{self.user:05d}/r{self.replicate:02d}"

    @property
    def name(self) -> str:
        """The case's scenario name: the study's and the id's, '/' made '-' (a name holds no '/')."""
        return f"{self.study}-{self.id.replace('/', '-')}"[:100]

    @property
    def overrides(self) -> tuple[str, ...]:
        return (
            *self.controller.overrides,
            *(f"{k}={_toml_value(v, k)}" for k, v in self.values),
            f"name={_toml_value(self.name, 'name')}",
            f"simulation.seed={self.seed}",
        )

    @cached_property
    def scenario(self):
        """The validated scenario (a ScenarioError names the study's key that made it invalid)."""
        from smartgym.scenarios.loader import builtin_names, builtin_path, load_scenario

        path = self.controller.scenario
        source = builtin_path(path) if path in builtin_names() else path
        try:
            return load_scenario(source, list(self.overrides))
        except ScenarioError as e:
            study_key = self._study_key(e.key)
            fail(study_key, f"case {self.id}: {e.key}: {e.problem}", e.hint)

    def _study_key(self, scenario_key: str) -> str:
        for k, _ in self.values:
            if _related(scenario_key, k):
                return f'population.parameters."{k}"'
        from smartgym.studies.schema import setting_key

        for item in self.controller.overrides:
            k = item.split("=", 1)[0]
            if _related(scenario_key, k):
                return setting_key(self.controller.index, k)
        return f"controller[{self.controller.index}].scenario"  # the entry's scenario itself, as its settings leave it

    @property
    def digest(self) -> str:
        """A hash of the resolved scenario: what a resumed study compares to know a stored case is this one."""
        return hashlib.sha256(self.scenario.to_toml().encode()).hexdigest()[:16]


def _related(a: str, b: str) -> bool:
    """True if dotted key a is b, inside it, or holds it (a refusal of ``user.a`` concerns ``user.a.cos.0``)."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def cases(study: Study) -> Iterator[Case]:
    """Every case of the study, controller by controller, user by user, replicate by replicate (not validated:
    :attr:`Case.scenario` validates, where it runs)."""
    people = users(study.population, study.seed)
    for entry in study.controllers:
        for i, values in enumerate(people):
            mine = tuple((k, v) for k, v in values.items() if _applies(study, k, entry.name))
            for r in range(study.replicates):
                yield Case(study.name, entry, i, mine, r, case_seed(study.seed, i, r))


def _applies(study: Study, key: str, controller: str) -> bool:
    for p in study.population.parameters:
        if p.key == key:
            return p.controllers is None or controller in p.controllers
    return True  # a measured user's column: every entry's


def check(study: Study) -> int:
    """Validate every case (a bad key or a drawn value out of its range fails here, before any run, naming the
    study's key and the case) and return the number of cases."""
    n = 0
    for case in cases(study):
        _ = case.scenario
        n += 1
    return n
