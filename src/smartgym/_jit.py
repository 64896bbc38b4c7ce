"""One switch between the compiled and the pure-Python path.

Every hot function in smartgym is written once, as plain Python on floats and numpy arrays, and decorated
with :func:`kernel`. By default the decorator compiles it with numba (``cache=True``, so the first run of a
new install pays the compilation once). With the environment variable ``SMARTGYM_PURE_PYTHON=1`` set
before smartgym is imported, the same source runs as ordinary Python: slow, but steppable in a debugger
and the reference the compiled path is tested against.
"""

from __future__ import annotations

import os

PURE_PYTHON = os.environ.get("SMARTGYM_PURE_PYTHON", "") not in ("", "0")

if PURE_PYTHON:

    def kernel(func):
        """Pure-Python path: the function itself."""
        return func

else:
    from numba import njit

    def kernel(func):
        """Compiled path: numba, cached on disk."""
        # fastmath stays off: the energy ledger and the passivity margin depend on exact IEEE order.
        return njit(cache=True, nogil=True, error_model="numpy")(func)
