"""Compiling a family's kernels ahead, on the machine's other core, into numba's on-disk cache.

A first run after an install or an edit compiles its loop with every kernel it calls (the Part II loop, 90 s of
one core: benchmarks/README.md, "First demo"). numba compiles in one thread, but its cache is on disk, and its
dispatcher tries that cache before it compiles anything (``Dispatcher.compile`` calls ``load_overload`` first),
also for a callee met while the caller is typed. So independent kernels can be compiled by another process into
the cache while this one compiles the others, and this one then loads them instead of compiling them again.

What to compile is declared by the controller design, never guessed: ``compile_ahead`` of a
:class:`~smartgym.controllers.base.Controller` maps a mode (``"continuous"``, ``"sampled"``) to groups of
``"module:kernel(signature)"`` entries (the signature in numba's notation, e.g. ``(f8[::1], i8)``: the exact
types the loop calls the kernel with, so that it is the overload the loop uses). The first group is compiled
here, before the loop; the others in one background process (``python -m smartgym._ahead``), in order. When the
loop's compilation here reaches a kernel the background process owns, it waits for it (the process says so on
its stdout after each kernel) and then loads it from the cache.

Safety:

- nothing happens on the pure-Python path (``SMARTGYM_PURE_PYTHON``), with ``NUMBA_DISABLE_JIT``, with
  ``SMARTGYM_COMPILE_AHEAD=0``, or when every declared kernel is in the cache already (no process is started);
- numba writes each cache file to a temporary name and renames it (``os.replace``), so a process killed in the
  middle leaves no half entry that a later run would load (an index entry whose data file is missing is a miss);
- the background process exits when its standard input closes, which happens when this process ends for any
  reason (a crash, Ctrl-C, a kill), and on Linux it also asks the kernel to kill it with its parent
  (``PR_SET_PDEATHSIG``); this process stops it at exit (:func:`stop`).
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import os
import subprocess
import sys
import threading
from collections.abc import Iterable, Sequence
from typing import Any

#: the environment variable that turns compiling ahead off ("0"); on by default
SWITCH = "SMARTGYM_COMPILE_AHEAD"


def enabled() -> bool:
    """Whether compiling ahead may start here (compiled path, the JIT on, not switched off)."""
    from smartgym._jit import PURE_PYTHON

    if PURE_PYTHON or os.environ.get(SWITCH, "1").strip() in ("0", "false", "no", "off"):
        return False
    from numba.core import config

    return not config.DISABLE_JIT


def parse(entry: str) -> tuple[Any, tuple]:
    """``"module:kernel(signature)"`` -> (the kernel's dispatcher, its argument types)."""
    from numba.core import sigutils

    spec, paren, sig = entry.partition("(")
    module, _, name = spec.strip().partition(":")
    dispatcher = getattr(importlib.import_module(module), name)
    text = (paren + sig).strip()[1:-1].strip().rstrip(",")
    if not text:
        return dispatcher, ()
    args, _ = sigutils.normalize_signature(f"({text},)")  # a tuple, also of one type
    return dispatcher, tuple(args)


def cached(dispatcher: Any, args: tuple) -> bool:
    """Whether numba's cache holds this overload already (in memory or on disk), without loading it."""
    if tuple(args) in dispatcher.overloads:
        return True
    try:
        cache = dispatcher._cache
        key = cache._index_key(args, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # a numba whose cache is laid out otherwise: assume not, compiling is always right
        return False


class Background:
    """The background compiling process and what it has done so far (a line per kernel on its stdout)."""

    def __init__(self, entries: Sequence[str], owned: dict[tuple[int, tuple], str]):
        self.owned = owned  # (id of the dispatcher, args) -> its entry
        self.done: set[str] = set()
        self.finished = False
        self.cond = threading.Condition()
        # this process's import path, so that the other finds the same smartgym and the kernels' modules however
        # this one found them (an editable install, a source tree, a test's folder)
        path = os.pathsep.join(p for p in sys.path if p)
        env = dict(os.environ, **{SWITCH: "0", "PYTHONPATH": path})
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "smartgym._ahead", *entries],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            text=True,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self.cond:
                self.done.add(line.rstrip("\n"))
                self.cond.notify_all()
        self.proc.wait()  # its stdout closes when it ends: reaped now, not left a zombie until this process ends
        with self.cond:
            self.finished = True
            self.cond.notify_all()

    def wait_for(self, dispatcher: Any, args: tuple) -> None:
        """Block until the background process has compiled this overload (or ended): then it is in the cache."""
        entry = self.owned.get((id(dispatcher), tuple(args)))
        if entry is None:
            return
        with self.cond:
            while entry not in self.done and not self.finished:
                self.cond.wait(0.5)

    def stop(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()  # it exits on its own between two kernels or at once
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


_current: Background | None = None


def current() -> Background | None:
    """The background process of this run, if one was started and not stopped."""
    return _current


def stop() -> None:
    """Stop the background process, if any (at exit, and before another one starts)."""
    global _current
    if _current is not None:
        _current.stop()
        _current = None


atexit.register(stop)


def start(groups: Sequence[Sequence[str]]) -> Background | None:
    """Compile the declared ``groups`` (module docstring): the first here, now, the others in a background
    process that this process's compilations wait for. Returns the background process (None: none started)."""
    global _current
    if not groups or not enabled():
        return None
    parsed = [[(e, *parse(e)) for e in group] for group in groups]
    later = [(e, d, a) for group in parsed[1:] for e, d, a in group if not cached(d, a)]
    if later:
        stop()
        _current = Background([e for e, _, _ in later], {(id(d), a): e for e, d, a in later})
    for _, dispatcher, args in parsed[0] if parsed else ():
        dispatcher.compile(args)
    return _current


def start_for(loop: Any, args: Sequence[Any], groups: Sequence[Sequence[str]]) -> Background | None:
    """:func:`start`, unless ``loop`` called on ``args`` is compiled or cached already: then its callees are in it
    (numba links them into the loop's code) and need not be loaded on their own."""
    if not groups or not enabled():
        return None
    from numba import typeof

    sig = tuple(typeof(a) for a in args)
    if cached(loop, sig):
        return None
    from numba.core import event

    # One compilation of the loop to the user (the compile notice, smartgym._compiling, which listens for the loop's
    # numba:compile events): from the first kernel compiled here to the loop's own end.
    with event.trigger_event("numba:compile", data={"dispatcher": loop, "args": sig, "return_type": None}):
        background = start(groups)
        loop.compile(sig)
    return background


def compile_entries(entries: Iterable[str], report=None) -> None:
    """Compile each entry into the cache (the background process's work), saying each one when done."""
    for entry in entries:
        try:
            dispatcher, args = parse(entry)
            dispatcher.compile(args)
        except Exception:  # a wrong declaration costs the time only: the loop compiles what it needs itself
            pass
        if report is not None:
            report(entry)


def _die_with_parent() -> None:
    """Linux: be killed by the kernel when the parent ends, even by SIGKILL; and quit when stdin closes."""
    with contextlib.suppress(Exception):
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG

    def watch() -> None:
        sys.stdin.read()
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def main(argv: list[str]) -> None:
    """The background process: compile each ``"module:kernel(signature)"`` of ``argv``, a line on stdout after each."""
    _die_with_parent()
    import smartgym._jit  # noqa: F401  (the cache folder, as in the parent)

    def report(entry: str) -> None:
        print(entry, flush=True)

    compile_entries(argv, report)


if __name__ == "__main__":
    main(sys.argv[1:])
