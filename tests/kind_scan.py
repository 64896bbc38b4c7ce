"""The source scanner behind issue 13's rule "nothing outside a kind's folder chooses by its kind": every comparison
with a registered kind (``kind == "rise"``, ``kind in ("hill", "exponential")``, ``"damper" != k``) in a module
outside the folder that owns the kind. tests/test_baselines.py (families), tests/test_user_registry.py (user models)
and tests/test_reference_registry.py (reference kinds) run it on the package; tests/test_kind_scan.py on a tree of
its own, so that the scanner is shown to find what it must."""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path


def kind_comparisons(root: Path, owners: Iterable[tuple[Path, Iterable[str]]]) -> list[str]:
    """``"path:line compares with 'kind'"`` for each comparison, in a module below ``root`` (a ``.py`` file), with a
    string constant among ``kinds``, for each ``(folder, kinds)`` of ``owners``, unless the module is inside that
    ``folder`` (which owns those kinds). A constant counts alone or as an element of a literal tuple, list or set
    on either side of the comparison."""
    owners = [(Path(folder), frozenset(kinds)) for folder, kinds in owners]
    trees = {path: ast.parse(path.read_text()) for path in sorted(Path(root).rglob("*.py"))}
    offenders = []
    for folder, kinds in owners:
        for path, tree in trees.items():
            if folder in path.parents:
                continue
            for node in ast.walk(tree):
                if not isinstance(node, ast.Compare):
                    continue
                for c in [node.left, *node.comparators]:
                    items = c.elts if isinstance(c, ast.Tuple | ast.List | ast.Set) else [c]
                    hits = [i.value for i in items if isinstance(i, ast.Constant) and i.value in kinds]
                    if hits:
                        offenders.append(f"{path.relative_to(root).as_posix()}:{node.lineno} compares with {hits[0]!r}")
    return offenders
