"""The machinery shared by smartgym's registries: controller families (:mod:`smartgym.families.registry`), user
models (:mod:`smartgym.users.registry`) and reference kinds (:mod:`smartgym.references.registry`).

Each registry maps a scenario ``kind`` to a spec, a frozen dataclass whose parts are ``"module:attribute"``
strings imported when first needed (as Gymnasium's ``EnvSpec``). A :class:`Registry` holds the specs by name and by
kind; it is filled on its first lookup with its built-ins (each a ``"module"`` defining the spec under a given
attribute, or a ``"module:attribute"`` naming the spec itself), then with the entry points of its group, which
name a spec or a module defining one. An entry point that fails to load is kept as a message
(:meth:`Registry.plugin_errors`) and a warning: it never breaks ``import smartgym`` or the other entries.
"""

from __future__ import annotations

import dataclasses
import importlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Generic, TypeVar

S = TypeVar("S")


def load_object(spec: str) -> Any:
    """``"package.module:attribute"`` -> the attribute (``"package.module"`` -> the module)."""
    module, _, attr = spec.partition(":")
    obj = importlib.import_module(module)
    for name in attr.split(".") if attr else ():
        obj = getattr(obj, name)
    return obj


class Registry(Generic[S]):
    """Specs of type ``spec_type`` by name and by kind.

    ``what`` is how messages call one (``"family"``, ``"user model"``), ``kind_label`` one of its kinds
    (``"controller kind"``); ``attribute`` the name under which a module defines its spec (``"FAMILY"``);
    ``name`` and ``kinds`` read a spec's name and kinds; ``check`` refuses a spec (``ValueError``) beyond its type;
    ``forget`` names the function of :mod:`smartgym.scenarios.schema` called after every change, for the scenario
    schema to re-read the kinds.
    """

    def __init__(
        self,
        spec_type: type[S],
        *,
        what: str,
        kind_label: str,
        group: str,
        builtin: Sequence[str],
        attribute: str,
        name: Callable[[S], str] = lambda s: s.name,
        kinds: Callable[[S], tuple[str, ...]] = lambda s: s.kinds,
        check: Callable[[S], None] | None = None,
        forget: str | None = None,
    ) -> None:
        self.spec_type = spec_type
        self.what = what
        self.kind_label = kind_label
        self.group = group
        self.builtin = builtin
        self.attribute = attribute
        self._name = name
        self._kinds = kinds
        self._check = check
        self._forget = forget
        self._specs: dict[str, S] = {}
        self._by_kind: dict[str, S] = {}
        self._loaded = False
        self._plugin_errors: list[str] = []

    @property
    def _type_name(self) -> str:
        return f"{self.spec_type.__module__}.{self.spec_type.__qualname__}"

    def _spec_of(self, obj: Any, where: str) -> S:
        spec = obj if isinstance(obj, self.spec_type) else getattr(obj, self.attribute)
        if not isinstance(spec, self.spec_type):
            raise TypeError(f"{where} is not a {self._type_name}")
        return spec

    def ensure(self) -> None:
        """Load the built-ins, then the entry points, once."""
        if self._loaded:
            return
        self._loaded = True
        for spec in self.builtin:
            self.register(self._spec_of(load_object(spec), spec))
        self._load_plugins()

    def _load_plugins(self) -> None:
        from importlib.metadata import entry_points

        for ep in entry_points(group=self.group):
            try:
                spec = self._spec_of(ep.load(), ep.value)
                dist = getattr(getattr(ep, "dist", None), "name", None) or ep.value
                self.register(dataclasses.replace(spec, source=dist))
            except Exception as exc:  # a broken plug-in never breaks the others
                message = f"plug-in {self.what} {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
                self._plugin_errors.append(message)
                warnings.warn(message, RuntimeWarning, stacklevel=2)

    def register(self, spec: S) -> None:
        """Add (or replace, by name) ``spec``; a kind another spec has is refused."""
        if not isinstance(spec, self.spec_type):
            raise TypeError(f"register() takes a {self._type_name}, not {type(spec).__name__}")
        if self._check is not None:
            self._check(spec)
        name = self._name(spec)
        taken = [k for k in self._kinds(spec) if k in self._by_kind and self._name(self._by_kind[k]) != name]
        if taken:
            owner = self._name(self._by_kind[taken[0]])
            raise ValueError(f"{self.what} {name!r}: {self.kind_label} {taken[0]!r} is already {owner!r}'s")
        old = self._specs.get(name)
        if old is not None:
            for k in self._kinds(old):
                self._by_kind.pop(k, None)
        self._specs[name] = spec
        for k in self._kinds(spec):
            self._by_kind[k] = spec
        self._forget_schema()

    def add(self, spec: S) -> None:
        """:meth:`register` after the built-ins and the entry points (which it may then replace)."""
        self.ensure()
        self.register(spec)

    def remove(self, name: str) -> None:
        """:meth:`unregister` after the built-ins and the entry points."""
        self.ensure()
        self.unregister(name)

    def unregister(self, name: str) -> None:
        """Remove the spec ``name`` (``KeyError`` if none)."""
        spec = self._specs.pop(name)
        for k in self._kinds(spec):
            self._by_kind.pop(k, None)
        self._forget_schema()

    def _forget_schema(self) -> None:
        if self._forget is not None:
            getattr(importlib.import_module("smartgym.scenarios.schema"), self._forget)()

    def specs(self) -> list[S]:
        """Every spec, the built-ins first, in their order."""
        self.ensure()
        return list(self._specs.values())

    def of_kind(self, kind: str) -> S:
        """The spec whose kinds include ``kind`` (``KeyError`` if none)."""
        self.ensure()
        try:
            return self._by_kind[kind]
        except KeyError:
            raise KeyError(kind) from None

    def kinds(self) -> list[str]:
        """Every valid kind, in the order of the specs."""
        self.ensure()
        return list(self._by_kind)

    def plugin_errors(self) -> list[str]:
        self.ensure()
        return list(self._plugin_errors)


class LiveKinds(Sequence):
    """A tuple of kinds read from a registry at each use (``compute()``), so that a spec's ``accepts`` follows the
    kinds registered after it; ``label`` is its repr's head."""

    def __init__(self, compute: Callable[[], tuple[str, ...]], label: str) -> None:
        self._compute = compute
        self._label = label

    def __getitem__(self, i):
        return self._compute()[i]

    def __len__(self) -> int:
        return len(self._compute())

    def __contains__(self, kind: object) -> bool:
        return kind in self._compute()

    def __iter__(self) -> Iterator[str]:
        return iter(self._compute())

    def __repr__(self) -> str:
        return f"{self._label}: {self._compute()!r}"
