"""The registry of controller families: a ``controller.kind`` names a family, the family says how to build,
check, run and report it. Nothing outside a family chooses by its kind.

A :class:`Family` is data, as Gymnasium's ``EnvSpec`` is: its parts are ``"module:attribute"`` strings, imported
when first needed, so listing the families (``smartgym list``, the scenario reference) costs no import of their
kernels. The built-in families are the modules named in :data:`BUILTIN`, one line each; every such module
defines ``FAMILY``. Other packages add theirs through the entry-point group ``smartgym.families`` (an entry point
names a :class:`Family` object or a module with a ``FAMILY``), loaded once, on the first lookup; a plug-in that
fails to load is reported by :func:`plugin_errors` and as a warning, and never breaks the built-in families.

A family's parts (each a ``"module:attribute"`` string):

- ``schema``: ``dict[str, Kind]``, the [controller] table of each of its kinds (:mod:`smartgym.scenarios.schema`);
- ``build``: ``build(scenario, parts) -> controller design`` (:class:`Parts`: the machine, the user, the
  objective and the control rate), raising :class:`~smartgym.scenarios.ScenarioError` with the key at fault;
- ``assumptions``: ``assumptions(scenario, parts, controller) -> tuple[AssumptionCheck, ...]``, what its paper
  assumes, checked (refusing the scenario where the family refuses);
- ``summarize``: ``summarize(scenario, plan, df, trajectory) -> dict``, the run's summary.json (it may add
  categorical columns to ``df``);
- ``profile`` (optional): ``profile(result) -> dict | None``, what a run contributes to the profile store
  (:mod:`smartgym.profiles`) beyond its summary: the Hill surface it identified, as ``{"basis_kind",
  "basis_size", "theta", "p", "identified_t_s"}`` (arrays of float64; ``p`` may be None); None, or no hook: nothing;
- ``figures``: the modules that register its figures (:func:`smartgym.results.figures.figure`), imported
  before a report is drawn;
- ``reproductions``: ``"module:attribute"`` of each :class:`~smartgym.reproductions.Reproduction` it has.

``compiles`` maps the kernel name of each of its engine loops (``continuous_loop``, ``sampled_loop``) to what the
compile notice calls it and about how many seconds its first compilation takes (:mod:`smartgym._compiling`, until
this machine has measured its own).

What a family runs on is declared, not chosen: ``accepts`` maps ``"machine.kind"``, ``"user.kind"`` and
``"reference.kind"`` to the kinds it takes (``why``: the reason, for the error message), and
``measures_force`` says whether its law reads the user's measured force (a machine without a force sensor
runs only families that do not).
"""

from __future__ import annotations

import dataclasses
import importlib
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from smartgym.users.registry import CRANK, kinds_acting_on

#: the built-in families, in the order of the scenario reference: one line per family
BUILTIN: tuple[str, ...] = (
    "smartgym.families.velocity_field",
    "smartgym.families.self_optimizing",
    "smartgym.families.rise",
    "smartgym.families.icl",
    "smartgym.families.isokinetic",
    "smartgym.families.isotonic",
    "smartgym.families.plugin",
)

#: the entry-point group through which installed packages register families
ENTRY_POINT_GROUP = "smartgym.families"

#: the machines a crank controller runs on
CRANK_MACHINES = ("rotary", "constant_inertia")
#: the users that push a crank (not a stimulated muscle): the registered user models' that act on a crank, read
#: at each use (:func:`smartgym.users.registry.kinds_acting_on`), so a model registered later is taken
CRANK_USERS = kinds_acting_on(CRANK)


@dataclass(frozen=True)
class Family:
    """One controller family, as data (see the module's docstring for what each part is)."""

    name: str
    kinds: tuple[str, ...]
    schema: str
    build: str
    summarize: str
    assumptions: str | None = None
    figures: tuple[str, ...] = ()
    reproductions: tuple[str, ...] = ()
    accepts: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    why: Mapping[str, str] = field(default_factory=dict)
    measures_force: bool = True
    compiles: Mapping[str, tuple[str, float]] = field(default_factory=dict)
    doc: str = ""
    #: who provides it: "smartgym" for the built-ins, the distribution of an entry point's plug-in
    source: str = "smartgym"
    #: last, so that no positional construction of a Family shifts (see the module's docstring)
    profile: str | None = None

    def load(self, part: str) -> Any:
        """The object a part names (``"module:attribute"``), imported now."""
        spec = getattr(self, part)
        if spec is None:
            return None
        return load_object(spec)

    def kind_schemas(self) -> dict:
        return dict(self.load("schema"))


def load_object(spec: str) -> Any:
    """``"package.module:attribute"`` -> the attribute (``"package.module"`` -> the module)."""
    module, _, attr = spec.partition(":")
    obj = importlib.import_module(module)
    for name in attr.split(".") if attr else ():
        obj = getattr(obj, name)
    return obj


class _Registry:
    """The families by name and by kind; filled with the built-ins on first use, then the plug-ins."""

    def __init__(self) -> None:
        self._families: dict[str, Family] = {}
        self._by_kind: dict[str, Family] = {}
        self._loaded = False
        self._plugin_errors: list[str] = []

    def _ensure(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for module in BUILTIN:
            self.register(importlib.import_module(module).FAMILY)
        self._load_plugins()

    def _load_plugins(self) -> None:
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINT_GROUP):
            try:
                obj = ep.load()
                family = obj if isinstance(obj, Family) else obj.FAMILY
                if not isinstance(family, Family):
                    raise TypeError(f"{ep.value} is not a smartgym.families.Family")
                dist = getattr(getattr(ep, "dist", None), "name", None) or ep.value
                self.register(dataclasses.replace(family, source=dist))
            except Exception as exc:  # a broken plug-in never breaks the others
                message = f"plug-in family {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
                self._plugin_errors.append(message)
                warnings.warn(message, RuntimeWarning, stacklevel=2)

    def register(self, family: Family) -> None:
        if not isinstance(family, Family):
            raise TypeError(f"register() takes a smartgym.families.Family, not {type(family).__name__}")
        taken = [k for k in family.kinds if k in self._by_kind and self._by_kind[k].name != family.name]
        if taken:
            owner = self._by_kind[taken[0]]
            raise ValueError(f"family {family.name!r}: controller kind {taken[0]!r} is already {owner.name!r}'s")
        old = self._families.get(family.name)
        if old is not None:
            for k in old.kinds:
                self._by_kind.pop(k, None)
        self._families[family.name] = family
        for k in family.kinds:
            self._by_kind[k] = family
        from smartgym.scenarios import schema

        schema.forget_controller_kinds()  # the scenario schema re-reads the kinds

    def unregister(self, name: str) -> None:
        family = self._families.pop(name)
        for k in family.kinds:
            self._by_kind.pop(k, None)
        from smartgym.scenarios import schema

        schema.forget_controller_kinds()

    def families(self) -> Iterator[Family]:
        self._ensure()
        return iter(list(self._families.values()))

    def of_kind(self, kind: str) -> Family:
        self._ensure()
        try:
            return self._by_kind[kind]
        except KeyError:
            raise KeyError(kind) from None

    def kinds(self) -> list[str]:
        self._ensure()
        return list(self._by_kind)

    def plugin_errors(self) -> list[str]:
        self._ensure()
        return list(self._plugin_errors)


_REGISTRY = _Registry()


def register(family: Family) -> None:
    """Add (or replace, by name) a family; its kinds become valid ``controller.kind`` values."""
    _REGISTRY._ensure()
    _REGISTRY.register(family)


def unregister(name: str) -> None:
    """Remove the family ``name`` (``KeyError`` if none): e.g. a test's own family, when the test ends."""
    _REGISTRY._ensure()
    _REGISTRY.unregister(name)


def families() -> Iterator[Family]:
    """Every registered family, the built-ins first, in :data:`BUILTIN` order."""
    return _REGISTRY.families()


def family_of(kind: str) -> Family:
    """The family whose kinds include ``kind`` (``KeyError`` if none)."""
    return _REGISTRY.of_kind(kind)


def controller_kinds() -> list[str]:
    """Every valid ``controller.kind``, in the order of the families."""
    return _REGISTRY.kinds()


def plugin_errors() -> list[str]:
    """What went wrong loading the installed plug-in families (empty: nothing)."""
    return _REGISTRY.plugin_errors()
