"""One switch between the compiled and the pure-Python path.

Every hot function in smartgym is written once, as plain Python on floats and numpy arrays, and decorated
with :func:`kernel`. By default the decorator compiles it with numba (``cache=True``, so the first run of a
new install pays the compilation once). With the environment variable ``SMARTGYM_PURE_PYTHON=1`` set
before smartgym is imported, the same source runs as ordinary Python: slow, but steppable in a debugger
and the reference the compiled path is tested against.

Kernels never allocate: they work on arrays passed in. That lets them run without numba's reference
counting (``_nrt=False``), whose atomic increments on every array argument of every call were measured
as about half of the closed loop's time (benchmarks/README.md). A kernel that allocates fails to compile
in that mode, loudly, so the rule cannot be broken by accident.
"""

from __future__ import annotations

import os

PURE_PYTHON = os.environ.get("SMARTGYM_PURE_PYTHON", "") not in ("", "0")

if PURE_PYTHON:

    def kernel(func=None, *, inline: bool = False):
        """Pure-Python path: the function itself."""
        return func if func is not None else (lambda f: f)

else:
    from numba import njit

    def kernel(func=None, *, inline: bool = False):
        """Compiled path: numba, cached on disk, without reference counting.

        ``inline=True`` inlines the function into its callers at numba's IR level: for the small
        functions every right-hand side calls many times (periodic functions), where a call costs more
        than the body."""
        # fastmath stays off: the energy ledger and the passivity margin depend on exact IEEE order.
        # error_model="numpy": a division by zero gives inf/nan (then caught by the checks) instead of
        # raising inside the hot loop.
        options = {"cache": True, "nogil": True, "error_model": "numpy", "_nrt": False}
        if inline:
            options["inline"] = "always"
        decorate = njit(**options)
        return decorate(func) if func is not None else decorate
