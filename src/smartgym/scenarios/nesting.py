"""The nesting limit of a scenario, checked before anything recurses into it.

Python's parser of TOML (``tomllib``), ``copy.deepcopy`` and the schema's checks all recurse once per
level of nested arrays and tables, so a document nested some 600 levels deep ends in a ``RecursionError``
traceback instead of an error naming the problem. No scenario key is nested deeper than 5 levels (e.g.
``user.effort.a.cos``: a table in a table in a table holding an array), so anything deeper than
:data:`MAX_DEPTH` is refused: in TOML text by a scan of its brackets and braces before it is parsed, in a
dict (the Python API) by an iterative walk before it is copied or validated.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from smartgym.scenarios.schema import fail

__all__ = ["MAX_DEPTH", "check_depth", "check_text_depth"]

#: Most levels of arrays and tables a scenario may nest, counted from the document (``a = [1]``: 1 level,
#: ``[controller.bounds]``: 2). The deepest key of the schema is 5 levels down; Python's recursion limit
#: (1000 frames, a few per level) is far above.
MAX_DEPTH = 16

_HINT = f"a scenario nests arrays and tables at most {MAX_DEPTH} levels deep (no smartgym key needs more than 5)"

# Strings and comments (whose brackets do not nest), brackets, and newlines (for the line number). Each
# string form also matches when it is unterminated, so its content is never read as brackets.
_TOKENS = re.compile(
    r'"""(?:[^\\]|\\.)*?(?:"""|\Z)'
    r"|'''.*?(?:'''|\Z)"
    r'|"(?:[^"\\\n]|\\.)*(?:"|$)'
    r"|'[^'\n]*(?:'|$)"
    r"|#[^\n]*"
    r"|[\[\]{}\n]",
    re.DOTALL | re.MULTILINE,
)


def check_text_depth(text: str, origin: str) -> None:
    """Refuse TOML ``text`` whose brackets and braces nest deeper than :data:`MAX_DEPTH`.

    The brackets of TOML text nest no deeper than the arrays and tables they build (a table header
    ``[a.b]`` is one bracket for two levels), so text that passes may still build a deeper document:
    :func:`check_depth` on the parsed document has the last word. This scan only keeps ``tomllib``, which
    recurses once per bracket, from overflowing the stack.
    """
    depth, line = 0, 1
    for m in _TOKENS.finditer(text):
        token = m[0]
        if token in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                fail(origin, f"line {line}: arrays and tables nested more than {MAX_DEPTH} levels deep", _HINT)
        elif token in "]}":
            depth = max(depth - 1, 0)  # a stray closing bracket is tomllib's syntax error to report
        else:
            line += token.count("\n")


def _key(path: list[Any]) -> str:
    """A dotted key (array items as ``[i]``), its middle elided when it is long (``a.b.c...y.z``)."""

    def dotted(parts: list[Any]) -> str:
        return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts).lstrip(".")

    if len(path) > 6:
        return f"{dotted(path[:3])}...{dotted(path[-2:])}"
    return dotted(path) or "<scenario>"


def check_depth(doc: Any) -> None:
    """Refuse a document (dict, list...) whose arrays and tables nest deeper than :data:`MAX_DEPTH`.

    Iterative, so it cannot overflow the stack itself, and it stops at the first node below the limit, so a
    dict that contains itself is refused too instead of looping.
    """
    stack: list[tuple[Any, int, list[Any]]] = [(doc, 0, [])]
    while stack:
        node, depth, path = stack.pop()
        if isinstance(node, Mapping):
            children = [(str(k), v) for k, v in node.items()]
        elif isinstance(node, list | tuple):
            children = list(enumerate(node))
        else:
            continue
        if depth > MAX_DEPTH:
            fail(_key(path), f"arrays and tables nested more than {MAX_DEPTH} levels deep", _HINT)
        stack += [(v, depth + 1, [*path, k]) for k, v in children]
