"""Public names that load on first use (PEP 562), for a package's ``__init__``: the package stays light to import
(``import smartgym`` loads neither numba nor pandas nor matplotlib, tests/test_startup.py) and a name's module
is imported only when the name is first read."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_names(
    namespace: dict[str, Any], names: dict[str, str], getters: dict[str, Callable[[Any], Any]] | None = None
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of the package whose globals are ``namespace``, for
    ``names``: public name -> the module that defines it. A name of ``getters`` is that function of its loaded
    module instead of the module's attribute of that name. A value once loaded is stored in ``namespace``, so
    later look-ups skip ``__getattr__``."""
    package = namespace["__name__"]
    getters = getters or {}

    def __getattr__(name: str) -> Any:
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        loaded = importlib.import_module(module)
        get = getters.get(name)
        value = get(loaded) if get is not None else getattr(loaded, name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*names, *(n for n in namespace if n.startswith("__"))})

    return __getattr__, __dir__
