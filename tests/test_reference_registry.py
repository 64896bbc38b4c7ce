"""Reference generators register as controller families and user models do (issue 13, item 2): a
``reference.kind`` names a :class:`~smartgym.references.registry.ReferenceModel`, which says what it provides; a
family takes the kinds that provide what it tracks, so a third party's velocity field runs with PVFC without
touching the family."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import smartgym
from smartgym.references import registry
from smartgym.references.registry import SELF, SET_POINT, SET_POINT_SEARCH, TRAJECTORY, VELOCITY_FIELD, ReferenceModel
from smartgym.scenarios import ScenarioError, parse_scenario
from smartgym.scenarios.schema import POSITIVE, Field, Kind

V = 2.5  # rad/s


def _data(reference: dict, controller: str = "pvfc") -> dict:
    """Part I's crank-part1 machine and user, shortened, tracking the given reference."""
    base = smartgym.load_scenario(smartgym.builtin_path("crank-part1")).data
    return {
        "name": "third-party-reference",
        "simulation": {**base["simulation"], "duration": 3.0},
        "machine": base["machine"],
        "user": base["user"],
        "reference": reference,
        "controller": {"kind": controller},
    }


# A third party's velocity field: a steady speed, from a key of its own. Its parts are this module's.
SCHEMA = Kind("A third party's steady speed.", (Field("speed", POSITIVE, "rad/s", "The speed."),))


def steady_field(d):
    from smartgym.references import ConstantField

    return ConstantField(d["speed"])


STEADY = ReferenceModel("steady", f"{__name__}:SCHEMA", {VELOCITY_FIELD: f"{__name__}:steady_field"})


@pytest.fixture
def steady():
    registry.register(STEADY)
    yield STEADY
    registry.unregister("steady")


def test_a_third_party_velocity_field_runs_pvfc_as_the_builtin_constant_does(steady):
    """Registered, "steady" is a valid reference.kind that PVFC takes (it provides a velocity field). Its V(x) is
    what the controller tracks: v_desired = V at every sample, and the run is, to the bit, that of kind =
    "constant" with value = V, the same field ConstantField(V) through the built-in kind's build."""
    from smartgym.families import family_of

    assert "steady" in family_of("pvfc").accepts["reference.kind"]
    mine = smartgym.simulate(parse_scenario(_data({"kind": "steady", "speed": V}))).timeseries
    builtin = smartgym.simulate(parse_scenario(_data({"kind": "constant", "value": V}))).timeseries
    assert np.all(mine["v_desired"].to_numpy() == V)
    assert np.array_equal(mine.to_numpy(), builtin.to_numpy(), equal_nan=True)  # the columns PVFC leaves nan


def test_a_family_refuses_a_reference_that_provides_nothing_it_tracks(steady):
    """The isokinetic loop holds a set-point: a velocity field that is no set-point is refused at reference.kind,
    naming the kinds it takes (those that provide a set-point)."""
    data = _data({"kind": "steady", "speed": V}, "isokinetic")
    data["machine"] = {"kind": "constant_inertia", "inertia": 1.0}
    with pytest.raises(ScenarioError) as err:
        smartgym.simulate(parse_scenario(data))
    assert err.value.key == "reference.kind" and "'constant'" in str(err.value), str(err.value)


def test_what_the_builtin_kinds_provide_decides_what_each_family_takes():
    """Part I tracks a velocity field or V* of its assumed surface (Sec. II-C, eq. 6); RISE a set-point or the
    online search for one (Kapadia et al. Sec. V); ICL a position trajectory (Allen et al. eq. 11); the
    self-optimizing controller and the isotonic load their own."""
    from smartgym.families import family_of

    takes = {name: tuple(family_of(name).accepts["reference.kind"]) for name in ("pvfc", "rise", "icl_switched")}
    assert takes == {
        "pvfc": ("optimal", "constant", "field"),
        "rise": ("extremum_search", "constant"),
        "icl_switched": ("trajectory",),
    }
    assert tuple(family_of("self_optimizing").accepts["reference.kind"]) == ("optimal",)
    assert tuple(family_of("isokinetic").accepts["reference.kind"]) == ("constant",)
    provided = {m.kind: set(m.provides) for m in registry.models()}
    assert provided == {
        "optimal": {SELF},
        "constant": {VELOCITY_FIELD, SET_POINT},
        "field": {VELOCITY_FIELD},
        "trajectory": {TRAJECTORY},
        "extremum_search": {SET_POINT_SEARCH},
    }


def test_an_unknown_reference_kind_names_the_key_and_the_kinds():
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_data({"kind": "constnat", "value": V}))
    assert err.value.key == "reference.kind"
    assert "'constant'" in str(err.value) and "'extremum_search'" in str(err.value)


def test_a_reference_that_provides_nothing_known_is_refused():
    with pytest.raises(ValueError, match="provides"):
        registry.register(ReferenceModel("vague", "x:SCHEMA", {"mood": "x:build"}))


def test_entry_point_references_load_and_a_broken_one_breaks_nothing(tmp_path):
    """A distribution registers a velocity field through the group ``smartgym.references``, another's module
    raises: the good kind runs PVFC (v_desired = its speed), the broken one is reported, the built-ins run."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "acme_reference.py").write_text(
        textwrap.dedent("""
        from smartgym.references.registry import VELOCITY_FIELD, ReferenceModel
        from smartgym.scenarios.schema import POSITIVE, Field, Kind

        SCHEMA = Kind("A steady speed.", (Field("speed", POSITIVE, "rad/s", "The speed."),))

        def build(d):
            from smartgym.references import ConstantField
            return ConstantField(d["speed"])

        REFERENCE_MODEL = ReferenceModel("acme_steady", "acme_reference:SCHEMA", {VELOCITY_FIELD: "acme_reference:build"})
    """)
    )
    (site / "broken_reference.py").write_text("raise ImportError('the vendor forgot a dependency')\n")
    for dist, target in (("acme", "acme_reference"), ("broken", "broken_reference")):
        info = site / f"{dist}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text(f"[smartgym.references]\n{dist} = {target}\n")
    data = _data({"kind": "acme_steady", "speed": V})
    code = textwrap.dedent(f"""
        import json, warnings
        warnings.simplefilter("always")
        import smartgym
        from smartgym.references.registry import plugin_errors, reference_kinds
        r = smartgym.simulate(smartgym.parse_scenario({data!r}))
        p1 = smartgym.load_scenario(smartgym.builtin_path("crank-part1"))
        d = dict(p1.data); d["simulation"] = {{**d["simulation"], "duration": 0.2}}
        smartgym.simulate(smartgym.parse_scenario(d))
        print(json.dumps({{"errors": plugin_errors(), "kinds": reference_kinds(),
                          "vd": sorted(set(r.timeseries["v_desired"].tolist()))}}))
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "acme_steady" in out["kinds"] and "optimal" in out["kinds"]
    assert len(out["errors"]) == 1 and "broken" in out["errors"][0] and "forgot a dependency" in out["errors"][0]
    assert "failed to load" in proc.stderr
    assert out["vd"] == [V]


def test_no_module_outside_the_references_chooses_by_a_reference_kind():
    """No comparison with a reference kind (``kind == "extremum_search"``, ``kind == "optimal"``) outside
    src/smartgym/references/: a family asks what a kind provides (tests/test_baselines.py's rule for families)."""
    from pathlib import Path

    from kind_scan import kind_comparisons

    root = Path(smartgym.__file__).parent
    assert kind_comparisons(root, [(root / "references", [m.kind for m in registry.models()])]) == []


def test_the_readme_example_registers_a_field_pvfc_takes():
    """The README's "User models and references register the same way" example, as written, run as a module of
    its own: its kind is then a reference PVFC builds with, V(x) = speed."""
    import re
    import types
    from pathlib import Path

    from smartgym.build import build

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text[text.index("**User models and references register the same way.**") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    module = types.ModuleType("readme_reference")
    sys.modules[module.__name__] = module
    try:
        exec(compile(code, "README.md", "exec"), module.__dict__)
        plan = build(parse_scenario(_data({"kind": "steady", "speed": V})))
        assert plan.loop.controller.field.evaluate(1.0)[0] == V
    finally:
        registry.unregister("steady")
        del sys.modules[module.__name__]
