"""Reference generators: the desired velocity fields V_d(x, t), set-points and trajectories a controller tracks,
registered by kind (:mod:`smartgym.references.registry`).

The classes load on first use (PEP 562), so that the registry, which the scenario schema and the families read,
costs no import of the compiled kernels.
"""

from __future__ import annotations

import importlib as _importlib
from typing import TYPE_CHECKING, Any

_LAZY: dict[str, str] = {
    name: "smartgym.references.fields"
    for name in ("ConstantField", "ModulatedField", "PeriodicField", "RatioField", "VelocityField")
}

__all__ = sorted(_LAZY)

if TYPE_CHECKING:
    from smartgym.references.fields import ConstantField as ConstantField
    from smartgym.references.fields import ModulatedField as ModulatedField
    from smartgym.references.fields import PeriodicField as PeriodicField
    from smartgym.references.fields import RatioField as RatioField
    from smartgym.references.fields import VelocityField as VelocityField


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'smartgym.references' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*__all__, *(n for n in globals() if n.startswith("__"))})
