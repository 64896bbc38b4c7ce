"""The kind scanner of tests/kind_scan.py, on a source tree of its own: it must find a comparison with a kind
outside the kind's folder in each form the rule names, and nothing inside the folder or in a mere use of the string
(a registry line, a dict key), else the three package-wide checks built on it would pass on anything."""

from __future__ import annotations

import textwrap

from kind_scan import kind_comparisons


def _tree(tmp_path, files: dict[str, str]):
    for name, text in files.items():
        path = tmp_path / "pkg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return tmp_path / "pkg"


def test_the_scanner_finds_each_form_of_comparison_outside_the_folder(tmp_path):
    root = _tree(
        tmp_path,
        {
            "build.py": """
                def pick(kind, k):
                    if kind == "rise":
                        return 1
                    if kind in ("pvfc", "other"):
                        return 2
                    if "rise" != k:
                        return 3
                    return kind not in {"pvfc"}
            """,
            "families/rise/law.py": 'def own(kind):\n    return kind == "rise"\n',
        },
    )
    found = kind_comparisons(root, [(root / "families" / "rise", ["rise"]), (root / "families" / "pvfc", ["pvfc"])])
    assert sorted(found) == [
        "build.py:3 compares with 'rise'",
        "build.py:5 compares with 'pvfc'",
        "build.py:7 compares with 'rise'",
        "build.py:9 compares with 'pvfc'",
    ]


def test_the_scanner_passes_a_tree_that_only_names_its_kinds(tmp_path):
    """The folder's own comparison, a registry's list of kinds and a dispatch table are not choices by kind."""
    root = _tree(
        tmp_path,
        {
            "registry.py": 'BUILTIN = ("rise", "pvfc")\nTABLE = {"rise": 1}\n',
            "build.py": "def pick(family, kind):\n    return family.kinds == kind\n",
            "families/rise/law.py": 'def own(kind):\n    return kind in ("rise",)\n',
        },
    )
    assert kind_comparisons(root, [(root / "families" / "rise", ["rise"])]) == []
