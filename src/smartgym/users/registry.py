"""The registry of user models: a ``user.kind`` names a model, the model says how to validate, build and check
it. Nothing outside a model's folder chooses by its kind (as :mod:`smartgym.families.registry` for controllers).

A :class:`UserModel` is data: its parts are ``"module:attribute"`` strings, imported when first needed, so
listing the kinds (the scenario schema, the families' ``accepts``) costs no import of their kernels. The
built-in models are the folders named in :data:`BUILTIN`, one line each; every such package defines
``USER_MODEL``. Other packages add theirs through the entry-point group ``smartgym.users`` (an entry point names
a :class:`UserModel` object or a module with a ``USER_MODEL``), loaded once, on the first lookup; one that fails
to load is reported by :func:`plugin_errors` and as a warning, and never breaks the built-in models.

A model's parts (each a ``"module:attribute"`` string):

- ``schema``: ``dict[str, Kind]``, the [user] table of each of its kinds (:mod:`smartgym.scenarios.schema`);
- ``build``: ``build(d, seed, base_dir) -> User`` from the validated [user] table ``d`` (``seed``: the
  simulation's, ``base_dir``: the scenario file's folder), a :class:`~smartgym.users.base.User`;
- ``rates`` (optional): ``rates(d, user, least_inertia) -> list[(key, rate in 1/s, what)]``, the fastest rates of
  the user's own dynamics (a damping over the least inertia, the angular frequency of a force varying in time),
  which the plant's integration step must resolve (smartgym.build's step rule, ``MAX_RATE_STEP``);
- ``check`` (optional): ``check(scenario, user)``, what the run needs of the model beyond its table (a
  recording's coverage of the run), raising :class:`~smartgym.scenarios.ScenarioError` with the key at fault.

``acts_on`` says what the user acts on: :data:`CRANK`, a force on the machine's crank (a function of the motion
and of time: the crank families take it), or :data:`STIMULATION`, a muscle whose torque answers a stimulation
command (the elbow and its ICL controller, Allen, Stubbs & Dixon eq. 4). A family's ``accepts["user.kind"]`` is
:func:`kinds_acting_on` of what it takes, so a model registered later is taken as soon as it is registered.

The built-in models' compiled force is dispatched by the code each folder's kernels define
(:mod:`smartgym.users.kernels`); a model registered here from outside the package runs through the plug-in
user's own compiled path, not that dispatch.
"""

from __future__ import annotations

import dataclasses
import importlib
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

#: the built-in user models, in the order of the scenario reference: one line per model
BUILTIN: tuple[str, ...] = (
    "smartgym.users.hill",
    "smartgym.users.damper",
    "smartgym.users.random",
    "smartgym.users.fes_muscle",
    "smartgym.users.recorded",
    "smartgym.users.plugin",
)

#: the entry-point group through which installed packages register user models
ENTRY_POINT_GROUP = "smartgym.users"

#: what a user acts on: a crank (a force from the motion and time), or a stimulated muscle (a torque for a command)
CRANK = "crank"
STIMULATION = "stimulation"
ACTS_ON = (CRANK, STIMULATION)


@dataclass(frozen=True)
class UserModel:
    """One user model, as data (see the module's docstring for what each part is)."""

    name: str
    kinds: tuple[str, ...]
    schema: str
    build: str
    rates: str | None = None
    check: str | None = None
    acts_on: str = CRANK
    doc: str = ""
    #: who provides it: "smartgym" for the built-ins, the distribution of an entry point's plug-in
    source: str = "smartgym"

    def load(self, part: str) -> Any:
        """The object a part names (``"module:attribute"``), imported now; None for an absent optional part."""
        spec = getattr(self, part)
        if spec is None:
            return None
        from smartgym.families.registry import load_object

        return load_object(spec)

    def kind_schemas(self) -> dict:
        return dict(self.load("schema"))


class _Registry:
    """The user models by name and by kind; filled with the built-ins on first use, then the plug-ins."""

    def __init__(self) -> None:
        self._models: dict[str, UserModel] = {}
        self._by_kind: dict[str, UserModel] = {}
        self._loaded = False
        self._plugin_errors: list[str] = []

    def _ensure(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for module in BUILTIN:
            self.register(importlib.import_module(module).USER_MODEL)
        self._load_plugins()

    def _load_plugins(self) -> None:
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINT_GROUP):
            try:
                obj = ep.load()
                model = obj if isinstance(obj, UserModel) else obj.USER_MODEL
                if not isinstance(model, UserModel):
                    raise TypeError(f"{ep.value} is not a smartgym.users.registry.UserModel")
                dist = getattr(getattr(ep, "dist", None), "name", None) or ep.value
                self.register(dataclasses.replace(model, source=dist))
            except Exception as exc:  # a broken plug-in never breaks the others
                message = f"plug-in user model {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
                self._plugin_errors.append(message)
                warnings.warn(message, RuntimeWarning, stacklevel=2)

    def register(self, model: UserModel) -> None:
        if not isinstance(model, UserModel):
            raise TypeError(f"register() takes a smartgym.users.registry.UserModel, not {type(model).__name__}")
        if model.acts_on not in ACTS_ON:
            raise ValueError(f"user model {model.name!r}: acts_on must be one of {ACTS_ON}, not {model.acts_on!r}")
        taken = [k for k in model.kinds if k in self._by_kind and self._by_kind[k].name != model.name]
        if taken:
            owner = self._by_kind[taken[0]]
            raise ValueError(f"user model {model.name!r}: user kind {taken[0]!r} is already {owner.name!r}'s")
        old = self._models.get(model.name)
        if old is not None:
            for k in old.kinds:
                self._by_kind.pop(k, None)
        self._models[model.name] = model
        for k in model.kinds:
            self._by_kind[k] = model
        _forget_schema()

    def unregister(self, name: str) -> None:
        model = self._models.pop(name)
        for k in model.kinds:
            self._by_kind.pop(k, None)
        _forget_schema()

    def models(self) -> list[UserModel]:
        self._ensure()
        return list(self._models.values())

    def of_kind(self, kind: str) -> UserModel:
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


def _forget_schema() -> None:
    from smartgym.scenarios import schema

    schema.forget_user_kinds()  # the scenario schema re-reads the kinds


_REGISTRY = _Registry()


def register(model: UserModel) -> None:
    """Add (or replace, by name) a user model; its kinds become valid ``user.kind`` values."""
    _REGISTRY._ensure()
    _REGISTRY.register(model)


def unregister(name: str) -> None:
    """Remove the user model ``name`` (``KeyError`` if none): e.g. a test's own model, when the test ends."""
    _REGISTRY._ensure()
    _REGISTRY.unregister(name)


def models() -> Iterator[UserModel]:
    """Every registered user model, the built-ins first, in :data:`BUILTIN` order."""
    return iter(_REGISTRY.models())


def model_of(kind: str) -> UserModel:
    """The model whose kinds include ``kind`` (``KeyError`` if none)."""
    return _REGISTRY.of_kind(kind)


def user_kinds() -> list[str]:
    """Every valid ``user.kind``, in the order of the models."""
    return _REGISTRY.kinds()


def plugin_errors() -> list[str]:
    """What went wrong loading the installed plug-in user models (empty: nothing)."""
    return _REGISTRY.plugin_errors()


class KindsActingOn(Sequence):
    """The ``user.kind`` values of the models that act on ``what`` (:data:`CRANK` or :data:`STIMULATION`), read
    from the registry at each use: a family's ``accepts["user.kind"]`` that follows the models registered."""

    def __init__(self, what: str) -> None:
        if what not in ACTS_ON:
            raise ValueError(f"acts_on must be one of {ACTS_ON}, not {what!r}")
        self.what = what

    def _kinds(self) -> tuple[str, ...]:
        return tuple(k for m in _REGISTRY.models() if m.acts_on == self.what for k in m.kinds)

    def __getitem__(self, i):
        return self._kinds()[i]

    def __len__(self) -> int:
        return len(self._kinds())

    def __contains__(self, kind: object) -> bool:
        return kind in self._kinds()

    def __iter__(self):
        return iter(self._kinds())

    def __repr__(self) -> str:
        return f"KindsActingOn({self.what!r}): {self._kinds()!r}"


def kinds_acting_on(what: str) -> KindsActingOn:
    """The user kinds that act on ``what``, kept current with the registry (:class:`KindsActingOn`)."""
    return KindsActingOn(what)
