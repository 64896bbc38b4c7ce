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
  "basis_size", "theta", "p", "identified_t_s"}`` (arrays of float64; ``p`` may be None); None, or no hook: nothing.
  ``theta`` holds 2N entries, N = ``basis_size``: a(x)'s N coefficients (N m) then b(x)'s N (N m s/rad) on the
  :class:`~smartgym.circle.basis.PeriodicBasis` ``basis_kind`` of size N (Li & Horowitz Part II eq. 9), so that
  a(x) = Psi(x) theta[:N], b(x) = Psi(x) theta[N:]; the progress report and compare draw a(x) and V*(x) from it
  (:func:`smartgym.profiles.progress.curves`) and the warm start seeds a controller with it;
- ``training_time`` (optional): ``training_time(summary) -> float | None``, the time (s) the run's controller
  spent in a training (identification) phase, read from the summary its ``summarize`` wrote; None, or no hook:
  not recorded (compare's and the progress report's "time in training");
- ``warm_start`` (optional): ``warm_start(data, surface, age_days, session_id) -> dict``, the scenario keys
  (dotted, as ``--set`` overrides) that start the controller of the scenario ``data`` from a stored surface (a
  ``profile`` of an earlier session, ``age_days`` old), or ``ValueError`` saying why that surface cannot; no hook:
  the family refuses ``--warm-start`` (:mod:`smartgym.profiles.warm_start`);
- ``live`` (optional): ``live(controller) -> view``, what the live view (:mod:`smartgym.live`) shows of the
  running controller: ``view(z, q) -> {"phase": str, "curve": {"label", "x_label", "unit", "x", "y"}}`` (either
  key may be absent) from copies of its continuous and discrete state; no hook: the view shows neither;
- ``v_star`` (optional): ``v_star(scenario, plan, df) -> ndarray | None``, the optimal velocity V* its controller
  holds at each sample (NaN where none: a training phase), which the summary's ``exercise.time_in_zone_s`` is
  measured against (:mod:`smartgym.results.exercise`); None, or no hook: the controller knows no V*;
- ``figures``: the modules that register its figures (:func:`smartgym.results.figures.figure`), imported
  before a report is drawn;
- ``echoes`` (data, not a part): summary key -> the scenario key whose setting the entry copies (``"design.gamma":
  "controller.gamma"``), so that the report shows it in the unit the scenario schema declares for that setting
  (:mod:`smartgym.results.units`); an entry not declared keeps its name's unit;
- ``truth`` (data): the summary sections its ``summarize`` computes against the scenario's user model (the truth:
  Part II's ``estimate_errors``), which a machine session can compute only against that model, never the person
  (the session's summary says so for these sections, :func:`smartgym.hardware.record.build_result`);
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

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from smartgym._registry import Registry, load_object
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
    #: after profile, for the same reason
    warm_start: str | None = None
    #: what the live view shows of the running controller (:mod:`smartgym.live`), see the module's docstring
    live: str | None = None
    #: ``"module:attribute"`` of ``v_star(scenario, plan, df) -> ndarray | None``: the optimal velocity V* (rad/s) its
    #: controller holds at each sample (NaN where it holds none), for the exercise's time in zone
    #: (:mod:`smartgym.results.exercise`); None: its controller knows no V*
    v_star: str | None = None
    #: ``"module:attribute"`` of ``training_time(summary) -> float | None``: the time in training (s) its summary
    #: records, for compare and the progress report; None: its controller has no training phase
    training_time: str | None = None
    #: summary key -> the scenario key whose setting it echoes (the report's units), see the module's docstring
    echoes: Mapping[str, str] = field(default_factory=dict)
    #: the summary sections computed against the scenario's user model (the truth), see the module's docstring
    truth: tuple[str, ...] = ()

    def load(self, part: str) -> Any:
        """The object a part names (``"module:attribute"``), imported now."""
        spec = getattr(self, part)
        if spec is None:
            return None
        return load_object(spec)

    def kind_schemas(self) -> dict:
        return dict(self.load("schema"))


_REGISTRY: Registry[Family] = Registry(
    Family,
    what="family",
    kind_label="controller kind",
    group=ENTRY_POINT_GROUP,
    builtin=BUILTIN,
    attribute="FAMILY",
    forget="forget_controller_kinds",
)


def register(family: Family) -> None:
    """Add (or replace, by name) a family; its kinds become valid ``controller.kind`` values."""
    _REGISTRY.add(family)


def unregister(name: str) -> None:
    """Remove the family ``name`` (``KeyError`` if none): e.g. a test's own family, when the test ends."""
    _REGISTRY.remove(name)


def families() -> Iterator[Family]:
    """Every registered family, the built-ins first, in :data:`BUILTIN` order."""
    return iter(_REGISTRY.specs())


def family_of(kind: str) -> Family:
    """The family whose kinds include ``kind`` (``KeyError`` if none)."""
    return _REGISTRY.of_kind(kind)


def family_hook(kind: str | None, part: str):
    """The part ``part`` of the family of controller kind ``kind``, or None: no such hook, or a kind no family
    registers now (e.g. a plug-in no longer installed). What a family's summary or final state holds is read by the
    family."""
    try:
        return family_of(str(kind)).load(part)
    except KeyError:
        return None


def time_in_training(kind: str | None, summary) -> float | None:
    """The time (s) the run's controller spent training, as its family reads its own summary
    (``Family.training_time``); None: not recorded."""
    hook = family_hook(kind, "training_time")
    return None if hook is None else hook(summary)


def controller_kinds() -> list[str]:
    """Every valid ``controller.kind``, in the order of the families."""
    return _REGISTRY.kinds()


def plugin_errors() -> list[str]:
    """What went wrong loading the installed plug-in families (empty: nothing)."""
    return _REGISTRY.plugin_errors()
