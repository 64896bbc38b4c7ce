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

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from smartgym._registry import LiveKinds, Registry, load_object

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
        obj = load_object(self.schema)
        return obj[self.kind] if isinstance(obj, Mapping) else obj

    def build(self, what: str, d: dict) -> Any:
        """What it provides as ``what``, built from the validated [reference] table ``d``."""
        spec = self.provides[what]
        return None if spec is None else load_object(spec)(d)


def _check(model: ReferenceModel) -> None:
    unknown = [p for p in model.provides if p not in PROVIDES]
    if unknown or not model.provides:
        raise ValueError(
            f"reference {model.kind!r}: provides must name some of {PROVIDES}, got {tuple(model.provides)}"
        )


_REGISTRY: Registry[ReferenceModel] = Registry(
    ReferenceModel,
    what="reference",
    kind_label="reference kind",
    group=ENTRY_POINT_GROUP,
    builtin=BUILTIN,
    attribute="REFERENCE_MODEL",
    name=lambda m: m.kind,
    kinds=lambda m: (m.kind,),
    check=_check,
    forget="forget_reference_kinds",
)


def register(model: ReferenceModel) -> None:
    """Add (or replace) a reference kind: it becomes a valid ``reference.kind``."""
    _REGISTRY.add(model)


def unregister(kind: str) -> None:
    """Remove the reference kind ``kind`` (``KeyError`` if none)."""
    _REGISTRY.remove(kind)


def models() -> Iterator[ReferenceModel]:
    """Every registered reference kind, the built-ins first, in :data:`BUILTIN` order."""
    return iter(_REGISTRY.specs())


def reference_of(kind: str) -> ReferenceModel:
    """The model of ``kind`` (``KeyError`` if none)."""
    return _REGISTRY.of_kind(kind)


def reference_kinds() -> list[str]:
    """Every valid ``reference.kind``."""
    return _REGISTRY.kinds()


def plugin_errors() -> list[str]:
    """What went wrong loading the installed plug-in reference kinds (empty: nothing)."""
    return _REGISTRY.plugin_errors()


def provides(kind: str, what: str) -> bool:
    """Whether the reference ``kind`` provides ``what``."""
    return what in reference_of(kind).provides


def build_reference(d: dict, what: str) -> Any:
    """What the [reference] table ``d`` provides as ``what`` (its kind "optimal" when absent)."""
    return reference_of(d.get("kind", "optimal")).build(what, d)


def _kinds_providing(what: tuple[str, ...]) -> tuple[str, ...]:
    out: list[str] = []
    for w in what:
        out += [m.kind for m in _REGISTRY.specs() if w in m.provides and m.kind not in out]
    return tuple(out)


def kinds_providing(*what: str) -> LiveKinds:
    """The ``reference.kind`` values that provide any of ``what`` (in that order, then the registry's), read from the
    registry at each use: a family's ``accepts["reference.kind"]`` that follows the kinds registered."""
    unknown = [w for w in what if w not in PROVIDES]
    if unknown:
        raise ValueError(f"a reference provides one of {PROVIDES}, not {unknown[0]!r}")
    return LiveKinds(lambda: _kinds_providing(what), f"kinds_providing{what!r}")
