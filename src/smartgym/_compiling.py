"""Saying so before numba compiles a family's loop, and for about how long.

The engine's loops (a controller's ``continuous_loop`` and ``sampled_loop``, :mod:`smartgym.engine.closed_loop`)
are compiled with every kernel they call on the first run after an install or an edit: tens of seconds, in the
first chunk of the run, which used to pass in silence. numba keeps them in its on-disk cache (one folder per
hash of the sources, :func:`smartgym._jit._cache_dir`), so this happens once.

What is not guessed: numba announces each real compilation, never a load from its cache, with a
``"numba:compile"`` event (:mod:`numba.core.event`) whose data names the dispatcher. :func:`watch` listens
for the loops' events, so the notice comes exactly when a loop starts compiling and only when it is not in
the cache, and times the compilation, which the progress bar then leaves out of its ETA.

What is estimated: how long the compilation takes. The time measured on this machine the last time the
same loop compiled is kept in ``compile-seconds.json`` beside the cache (in its parent folder, so that it
survives the new cache folder of an edit or an upgrade, which is exactly when it is needed); before any
measurement the loop's family gives it (``compiles`` of its :class:`~smartgym.families.registry.Family`).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


def estimates() -> dict[str, tuple[str, float]]:
    """A loop's kernel name -> what the notice calls it, and the seconds its compilation took on the reference
    machine: what the registered families declare (``Family.compiles``)."""
    from smartgym.families.registry import families

    table: dict[str, tuple[str, float]] = {}
    for family in families():
        table.update(family.compiles)
    return table


def timings_file() -> Path:
    """Where the measured compilation times are kept: beside the numba cache, outside its hashed folder."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "smartgym" / "numba" / "compile-seconds.json"


def _key(dispatcher: Any) -> str:
    func = dispatcher.py_func
    return f"{func.__module__}.{func.__qualname__}"


def _measured() -> dict[str, float]:
    try:
        data = json.loads(timings_file().read_text())
    except (OSError, ValueError):
        return {}
    return {k: float(v) for k, v in data.items() if isinstance(v, int | float)} if isinstance(data, dict) else {}


def _record(dispatcher: Any, seconds: float) -> None:
    """Keep the time for the next estimate; a cache that cannot be written only loses the estimate."""
    path = timings_file()
    data = _measured() | {_key(dispatcher): round(seconds, 1)}
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
        tmp.replace(path)  # atomic: a concurrent run reads the old or the new file, never half of one
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()


def describe(dispatcher: Any) -> tuple[str, float | None]:
    """What the notice calls the loop, and about how many seconds it takes to compile (None: unknown)."""
    name = dispatcher.py_func.__name__
    generated = [label for prefix, label in GENERATED_LOOPS if dispatcher.py_func.__module__.startswith(prefix)]
    label, table = estimates().get(name, (generated[0] if generated else f"the {name} loop", None))
    return label, _measured().get(_key(dispatcher), table)


def about(seconds: float | None) -> str:
    """'about 90 s': a rounded duration for a person (', about N s', or '' when unknown)."""
    if seconds is None:
        return ""
    step = 1 if seconds < 10 else 5 if seconds < 60 else 10
    return f", about {max(step, step * round(seconds / step)):.0f} s"


def _loops() -> list[Any]:
    """The engine's loops of every controller class defined so far (a loop compiles only once its class is)."""
    from smartgym.controllers.base import Controller

    found, stack = [], [Controller]
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        found.extend(d for d in (cls.__dict__.get("continuous_loop"), cls.__dict__.get("sampled_loop")) if d)
    return [getattr(d, "__func__", d) for d in found]  # staticmethod objects hold the dispatcher


#: the generated modules of a plug-in's loops (a plug-in controller's, a family's on a plug-in user): their loops
#: are no class's attribute, so they are known by their module's prefix and their name
GENERATED_LOOPS = (("smartgym_plugin_loops_", "the plug-in controller's loop"),
                   ("smartgym_user_loops_", "the loop on the plug-in user"))  # fmt: skip
LOOP_NAMES = ("continuous_loop", "sampled_loop")


def _is_loop(dispatcher: Any) -> bool:
    func = dispatcher.py_func
    if func.__name__ in LOOP_NAMES and func.__module__.startswith(tuple(p for p, _ in GENERATED_LOOPS)):
        return True
    return any(dispatcher is loop for loop in _loops())


@contextlib.contextmanager
def watch(
    before: Callable[[str, float | None], None],
    after: Callable[[float], None],
    compiled: Callable[[float], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> Iterator[None]:
    """Within the block, call ``before(label, estimated_seconds)`` when numba starts compiling an engine loop
    (a cache miss) and ``after(seconds)`` when it is done; and ``compiled(seconds)`` after every compilation
    (the loop's and the other kernels', e.g. an event handler's on its first event; the outermost only, a
    kernel compiled inside another counts in that one). Nothing on the pure-Python path."""
    from smartgym._jit import PURE_PYTHON

    if PURE_PYTHON:
        yield
        return
    from numba.core import event

    class Listener(event.Listener):
        loop: tuple[Any, float] | None = None
        depth, outer = 0, 0.0

        def on_start(self, ev: event.Event) -> None:
            dispatcher = ev.data["dispatcher"]
            if self.loop is None and _is_loop(dispatcher):
                before(*describe(dispatcher))
                self.loop = (dispatcher, clock())  # after the notice: its printing is not compilation
            self.depth += 1
            if self.depth == 1:
                self.outer = clock()

        def on_end(self, ev: event.Event) -> None:
            self.depth -= 1
            if self.depth == 0 and compiled is not None:
                compiled(clock() - self.outer)
            if self.loop is not None and ev.data["dispatcher"] is self.loop[0]:
                dispatcher, start = self.loop
                self.loop = None
                seconds = clock() - start
                _record(dispatcher, seconds)
                after(seconds)

    with event.install_listener("numba:compile", Listener()):
        yield
