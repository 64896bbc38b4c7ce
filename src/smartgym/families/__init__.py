"""Controller families: each is one folder with its scenario table, its design, its summary and its figures,
and one line in :data:`smartgym.families.registry.BUILTIN`. Others add theirs from outside the package with
:func:`register` or the entry-point group ``smartgym.families`` (:mod:`smartgym.families.registry`)."""

from smartgym.families.registry import (
    Family,
    controller_kinds,
    families,
    family_of,
    plugin_errors,
    register,
    unregister,
)

__all__ = ["Family", "controller_kinds", "families", "family_of", "plugin_errors", "register", "unregister"]
