"""The registry of reference kinds: a ``reference.kind`` names a :class:`ReferenceModel`, which says what it
provides and how to build it; a family takes the kinds that provide what its law tracks (as
:mod:`smartgym.families.registry` for controllers, :mod:`smartgym.users.registry` for users).

What a reference provides (the keys of :attr:`ReferenceModel.provides`, each with its build):

- :data:`VELOCITY_FIELD`: a periodic velocity field V(x) (:class:`~smartgym.references.fields.VelocityField`), from
  which a velocity field controller is built (Li & Horowitz Part I Sec. II-C): ``build(d) -> VelocityField``;
- :data:`SET_POINT`: a constant velocity set-point (rad/s): ``build(d) -> float``;
- :data:`SET_POINT_SEARCH`: the settings of an online search for the set-point (Kapadia, Tatlicioglu & Dawson
  Sec. V): ``build(d) -> dict``;
- :data:`TRAJECTORY`: a position trajectory q_d(t) (Allen, Stubbs & Dixon Sec. V): ``build(d) -> trajectory``;
- :data:`SELF`: nothing built here: the controller's own reference (V* of the Hill surface it assumes, Part I
  eq. 6, or the one it generates, Part II Sec. IV); its build is None.

A model is data, its parts ``"module:attribute"`` strings imported when first needed. The built-in kinds are
:data:`BUILTIN`, one line each; other packages add theirs through the entry-point group ``smartgym.references``
(an entry point names a :class:`ReferenceModel` or a module with a ``REFERENCE_MODEL``), loaded once, on the first
lookup; one that fails to load is reported by :func:`plugin_errors` and as a warning, and never breaks the others.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

#: the built-in reference kinds, in the order of the scenario reference: one line per kind
BUILTIN: tuple[str, ...] = (
    "smartgym.references.builtin:OPTIMAL",
    "smartgym.references.builtin:CONSTANT",
    "smartgym.references.builtin:FIELD",
    "smartgym.references.builtin:TRAJECTORY_CURL",
    "smartgym.references.builtin:EXTREMUM_SEARCH",
)

#: the entry-point group through which installed packages register reference kinds
ENTRY_POINT_GROUP = "smartgym.references"

VELOCITY_FIELD = "velocity_field"
SET_POINT = "set_point"
SET_POINT_SEARCH = "set_point_search"
TRAJECTORY = "trajectory"
SELF = "self"
PROVIDES = (VELOCITY_FIELD, SET_POINT, SET_POINT_SEARCH, TRAJECTORY, SELF)


@dataclass(frozen=True)
class ReferenceModel:
    """One reference kind, as data: ``schema`` names its :class:`~smartgym.scenarios.schema.Kind` (or a mapping
    holding it under ``kind``), ``provides`` maps what it provides to the ``"module:attribute"`` of its build
    (None for :data:`SELF`), ``value_key`` is the key of the velocity it gives, which a design that refuses the
    velocity names (e.g. ``"reference.value"``)."""

    kind: str
    schema: str
    provides: Mapping[str, str | None] = field(default_factory=dict)
    value_key: str | None = None
    doc: str = ""
    #: who provides it: "smartgym" for the built-ins, the distribution of an entry point's plug-in
    source: str = "smartgym"

    def kind_schema(self):
        from smartgym.families.registry import load_object

        obj = load_object(self.schema)
        return obj[self.kind] if isinstance(obj, Mapping) else obj

    def build(self, what: str, d: dict) -> Any:
        """What it provides as ``what``, built from the validated [reference] table ``d``."""
        from smartgym.families.registry import load_object

        spec = self.provides[what]
        return None if spec is None else load_object(spec)(d)


class _Registry:
    def __init__(self) -> None:
        self._by_kind: dict[str, ReferenceModel] = {}
        self._loaded = False
        self._plugin_errors: list[str] = []

    def _ensure(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        from smartgym.families.registry import load_object

        for spec in BUILTIN:
            self.register(load_object(spec))
        self._load_plugins()

    def _load_plugins(self) -> None:
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINT_GROUP):
            try:
                obj = ep.load()
                model = obj if isinstance(obj, ReferenceModel) else obj.REFERENCE_MODEL
                if not isinstance(model, ReferenceModel):
                    raise TypeError(f"{ep.value} is not a smartgym.references.registry.ReferenceModel")
                dist = getattr(getattr(ep, "dist", None), "name", None) or ep.value
                self.register(dataclasses.replace(model, source=dist))
            except Exception as exc:  # a broken plug-in never breaks the others
                message = f"plug-in reference {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
                self._plugin_errors.append(message)
                warnings.warn(message, RuntimeWarning, stacklevel=2)

    def register(self, model: ReferenceModel) -> None:
        if not isinstance(model, ReferenceModel):
            raise TypeError(
                f"register() takes a smartgym.references.registry.ReferenceModel, not {type(model).__name__}"
            )
        unknown = [p for p in model.provides if p not in PROVIDES]
        if unknown or not model.provides:
            raise ValueError(
                f"reference {model.kind!r}: provides must name some of {PROVIDES}, got {tuple(model.provides)}"
            )
        self._by_kind[model.kind] = model
        _forget_schema()

    def unregister(self, kind: str) -> None:
        self._by_kind.pop(kind)
        _forget_schema()

    def models(self) -> list[ReferenceModel]:
        self._ensure()
        return list(self._by_kind.values())

    def of_kind(self, kind: str) -> ReferenceModel:
        self._ensure()
        try:
            return self._by_kind[kind]
        except KeyError:
            raise KeyError(kind) from None

    def plugin_errors(self) -> list[str]:
        self._ensure()
        return list(self._plugin_errors)


def _forget_schema() -> None:
    from smartgym.scenarios import schema

    schema.forget_reference_kinds()


_REGISTRY = _Registry()


def register(model: ReferenceModel) -> None:
    """Add (or replace) a reference kind: it becomes a valid ``reference.kind``."""
    _REGISTRY._ensure()
    _REGISTRY.register(model)


def unregister(kind: str) -> None:
    """Remove the reference kind ``kind`` (``KeyError`` if none)."""
    _REGISTRY._ensure()
    _REGISTRY.unregister(kind)


def models() -> Iterator[ReferenceModel]:
    """Every registered reference kind, the built-ins first, in :data:`BUILTIN` order."""
    return iter(_REGISTRY.models())


def reference_of(kind: str) -> ReferenceModel:
    """The model of ``kind`` (``KeyError`` if none)."""
    return _REGISTRY.of_kind(kind)


def reference_kinds() -> list[str]:
    """Every valid ``reference.kind``."""
    return [m.kind for m in _REGISTRY.models()]


def plugin_errors() -> list[str]:
    """What went wrong loading the installed plug-in reference kinds (empty: nothing)."""
    return _REGISTRY.plugin_errors()


def provides(kind: str, what: str) -> bool:
    """Whether the reference ``kind`` provides ``what``."""
    return what in reference_of(kind).provides


def build_reference(d: dict, what: str) -> Any:
    """What the [reference] table ``d`` provides as ``what`` (its kind "optimal" when absent)."""
    return reference_of(d.get("kind", "optimal")).build(what, d)


class KindsProviding(Sequence):
    """The ``reference.kind`` values that provide any of ``what`` (in that order, then the registry's), read from the
    registry at each use: a family's ``accepts["reference.kind"]`` that follows the kinds registered."""

    def __init__(self, *what: str) -> None:
        unknown = [w for w in what if w not in PROVIDES]
        if unknown:
            raise ValueError(f"a reference provides one of {PROVIDES}, not {unknown[0]!r}")
        self.what = what

    def _kinds(self) -> tuple[str, ...]:
        out: list[str] = []
        for w in self.what:
            out += [m.kind for m in _REGISTRY.models() if w in m.provides and m.kind not in out]
        return tuple(out)

    def __getitem__(self, i):
        return self._kinds()[i]

    def __len__(self) -> int:
        return len(self._kinds())

    def __contains__(self, kind: object) -> bool:
        return kind in self._kinds()

    def __iter__(self):
        return iter(self._kinds())

    def __repr__(self) -> str:
        return f"KindsProviding{self.what!r}: {self._kinds()!r}"


def kinds_providing(*what: str) -> KindsProviding:
    """The reference kinds that provide any of ``what``, kept current with the registry (:class:`KindsProviding`)."""
    return KindsProviding(*what)
