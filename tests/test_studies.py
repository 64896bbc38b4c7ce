"""The study file, its population and its cases (issue 17 item 1; smartgym.studies)."""

from __future__ import annotations

import numpy as np
import pytest

from smartgym.scenarios import ScenarioError
from smartgym.scenarios.loader import parse_scenario
from smartgym.studies.cases import cases, check
from smartgym.studies.population import strata, users
from smartgym.studies.schema import parse_study

STUDY = """
[study]
name = "demo"
seed = 3
replicates = 2

[[controller]]
name = "part2"
scenario = "crank-part2"
set = { "simulation.duration" = 30.0 }

[[controller]]
name = "part1"
scenario = "crank-part1"

[population]
size = 16
sampler = "{sampler}"

[population.parameters."user.a.cos.0"]
distribution = "uniform"
low = 30.0
high = 42.0

[population.parameters."user.b.cos.0"]
distribution = "normal"
mean = 4.0
std = 0.4
low = 3.0
high = 5.5
"""


def study(sampler="lhs", **replace):
    text = STUDY.replace("{sampler}", sampler)
    for old, new in replace.items():
        text = text.replace(old.replace("_", " "), new)
    return parse_study(text)


@pytest.mark.parametrize("sampler", ["lhs", "sobol"])
def test_every_parameter_has_one_user_in_each_stratum_of_probability(sampler):
    """A Latin hypercube of n points puts exactly one point in each of the n strata [k/n, (k+1)/n) of every
    coordinate (McKay, Beckman & Conover 1979); so does a scrambled Sobol sequence of n = 2^m points (its 1-D
    projections are (0, m, 1)-nets in base 2: Sobol 1967, Owen 1995). The inverse CDF maps the strata of the cube to
    strata of probability, so each parameter's values, through their distribution's CDF, fill the n strata once
    each: a permutation of 0..n-1. The truncated normal stays within its bounds."""
    s = study(sampler)
    people = users(s.population, s.seed)
    assert len(people) == 16
    for p in s.population.parameters:
        values = np.array([u[p.key] for u in people])
        assert sorted(strata(values, p.distribution.frozen())) == list(range(16))
    b = np.array([u["user.b.cos.0"] for u in people])
    assert b.min() >= 3.0 and b.max() <= 5.5
    a = np.array([u["user.a.cos.0"] for u in people])
    assert a.min() >= 30.0 and a.max() < 42.0


def test_the_same_seed_gives_the_same_users_and_another_seed_others():
    one, two = study(), study()
    assert users(one.population, one.seed) == users(two.population, two.seed)
    other = study(**{"seed = 3": "seed = 4"})
    assert users(other.population, other.seed) != users(one.population, one.seed)


def test_cases_are_controllers_by_users_by_replicates_with_common_seeds():
    """2 controllers x 16 users x 2 replicates = 64 cases, unique ids. A (user, replicate)'s seed is the same for
    every controller (common random numbers: each controller meets the same person with the same noise), and the
    32 (user, replicate) pairs have 32 different seeds."""
    all_cases = list(cases(study()))
    assert len(all_cases) == 64 and len({c.id for c in all_cases}) == 64
    by_pair: dict = {}
    for c in all_cases:
        by_pair.setdefault((c.user, c.replicate), set()).add(c.seed)
    assert all(len(seeds) == 1 for seeds in by_pair.values())
    assert len({next(iter(s)) for s in by_pair.values()}) == 32


def test_a_case_is_a_scenario_that_runs_alone():
    """The case's scenario holds its user's drawn values where the keys say (an array's item by its index), its
    entry's overrides, its name and seed; written out as TOML it parses back to the same scenario, so `smartgym run`
    on that file runs this case alone."""
    s = study()
    people = users(s.population, s.seed)
    case = [c for c in cases(s) if c.id == "part2/u00005/r01"][0]
    data = case.scenario.data
    assert data["user"]["a"]["cos"][0] == people[5]["user.a.cos.0"]
    assert data["user"]["b"]["cos"][0] == people[5]["user.b.cos.0"]
    assert data["simulation"]["duration"] == 30.0 and data["simulation"]["seed"] == case.seed
    assert data["name"] == "demo-part2-u00005-r01"
    assert parse_scenario(case.scenario.to_toml()).data == data
    assert case.digest == [c for c in cases(study()) if c.id == case.id][0].digest


def test_a_parameter_can_be_restricted_to_some_controllers():
    s = study(**{"high = 42.0\n": 'high = 42.0\ncontrollers = ["part1"]\n'})
    for c in cases(s):
        keys = dict(c.values)
        assert ("user.a.cos.0" in keys) == (c.controller.name == "part1") and "user.b.cos.0" in keys


def test_measured_users_from_a_table(tmp_path):
    (tmp_path / "users.csv").write_text("# two measured users\nuser.a.cos.0,user.b.cos.0\n35.5,4.1\n40,3.8\n")
    text = (
        STUDY.replace("{sampler}", "table").split("[population]")[0] + '[population]\nsampler = "table"\n'
        'table = "users.csv"\n'
    )
    s = parse_study(text, tmp_path)
    assert [dict(r) for r in s.population.table] == [
        {"user.a.cos.0": 35.5, "user.b.cos.0": 4.1},
        {"user.a.cos.0": 40.0, "user.b.cos.0": 3.8},
    ]
    assert check(s) == 2 * 2 * 2


@pytest.mark.parametrize(
    "old, new, key",
    [
        ('name = "demo"', "", "study.name"),
        ('name = "part1"', 'name = "part2"', "controller[1].name"),
        ('scenario = "crank-part1"', 'scenario = "no-such"', "controller[1].scenario"),
        ("low = 30.0", "low = 50.0", 'population.parameters."user.a.cos.0".high'),
        ("std = 0.4", "std = 0.0", 'population.parameters."user.b.cos.0".std'),
        ("std = 0.4", "std = 0.4\nscale = 2.0", 'population.parameters."user.b.cos.0".scale'),
        ('distribution = "uniform"', 'distribution = "beta"', 'population.parameters."user.a.cos.0".distribution'),
        ("size = 16", "size = 0", "population.size"),
        ("size = 16", "", "population.size"),
        ("replicates = 2", "replicates = -1", "study.replicates"),
        ("high = 42.0\n", 'high = 42.0\ncontrollers = ["part3"]\n', 'population.parameters."user.a.cos.0".controllers'),
        ("[study]", "[studdy]", "studdy"),
    ],
)
def test_a_bad_study_file_is_refused_naming_its_key(old, new, key):
    with pytest.raises(ScenarioError) as e:
        parse_study(STUDY.replace("{sampler}", "lhs").replace(old, new, 1))
    assert e.value.key == key


def test_sobol_needs_a_power_of_two():
    with pytest.raises(ScenarioError) as e:
        parse_study(STUDY.replace("{sampler}", "sobol").replace("size = 16", "size = 12"))
    assert e.value.key == "population.size" and "16" in str(e.value) and "8" in str(e.value)


@pytest.mark.parametrize(
    "parameter, key",
    [
        ('"user.no_such_key" = { distribution = "uniform", low = 1.0, high = 2.0 }', "user.no_such_key"),
        ('"simulation.duration" = { distribution = "uniform", low = -5.0, high = -1.0 }', "simulation.duration"),
    ],
)
def test_a_parameter_the_scenario_refuses_is_named_with_its_case(parameter, key):
    """The scenario's own validation judges every case's values (an unknown key; a drawn duration below 0): the
    error names the study's parameter and the case."""
    s = parse_study(STUDY.replace("{sampler}", "lhs") + "\n[population.parameters]\n" + parameter + "\n")
    with pytest.raises(ScenarioError) as e:
        check(s)
    assert e.value.key == f'population.parameters."{key}"' and "case part2/u00000/r00" in str(e.value)


@pytest.mark.parametrize(
    "setting, key",
    [
        ('"controller.gamma" = -1.0', 'controller[0].set."controller.gamma"'),
        ('"controller.no_such_key" = 1.0', 'controller[0].set."controller.no_such_key"'),
    ],
)
def test_a_setting_the_scenario_refuses_is_named_as_the_study_file_writes_it(setting, key):
    """A [[controller]] entry's ``set`` that its scenario refuses is named by the entry's index in the file (the
    schema's ``controller[i]``, as every other refusal of an entry), and by the setting, not by the entry's name."""
    text = STUDY.replace("{sampler}", "lhs").replace(
        '"simulation.duration" = 30.0', f'"simulation.duration" = 30.0, {setting}'
    )
    with pytest.raises(ScenarioError) as e:
        check(parse_study(text))
    assert e.value.key == key and "case part2/u00000/r00" in str(e.value)


def test_an_override_can_set_an_arrays_item():
    """`--set user.a.cos.0=40` sets the first cosine coefficient, and only it (the study's parameters use it)."""
    from smartgym.scenarios.loader import builtin_path, load_scenario

    base = load_scenario(builtin_path("crank-part2")).data["user"]["a"]["cos"]
    s = load_scenario(builtin_path("crank-part2"), ["user.a.cos.0=40.0"])
    assert s.data["user"]["a"]["cos"] == [40.0, *base[1:]] and base[0] != 40.0


def test_the_docs_hold_the_study_files_reference():
    """docs/studies.md's reference is the one the schema generates (every key documented, with its unit)."""
    from pathlib import Path

    from smartgym.scenarios.schema import render_markdown
    from smartgym.studies.schema import SCHEMA

    body = render_markdown(SCHEMA).split("## Top level", 1)[1].replace("\n## ", "\n### ")
    doc = (Path(__file__).resolve().parents[1] / "docs" / "studies.md").read_text()
    assert doc.endswith(body)


def test_a_key_given_twice_is_refused(tmp_path):
    """A parameter quoted and also written as nested tables, or a table's column twice: two values for one key, one
    of them would be dropped silently."""
    text = (
        STUDY.replace("{sampler}", "lhs") + '\n[population.parameters.user.a.cos]\n0 = {distribution = "uniform", '
        "low = 1.0, high = 2.0}\n"
    )
    with pytest.raises(ScenarioError) as e:
        parse_study(text)
    assert e.value.key == 'population.parameters."user.a.cos.0"'
    (tmp_path / "users.csv").write_text("user.a.cos.0,user.a.cos.0\n35.5,36.0\n")
    table = (
        STUDY.replace("{sampler}", "table").split("[population]")[0] + '[population]\nsampler = "table"\n'
        'table = "users.csv"\n'
    )
    with pytest.raises(ScenarioError) as e:
        parse_study(table, tmp_path)
    assert e.value.key == "population.table" and "twice" in str(e.value)


@pytest.mark.parametrize("effort", [None, "user.effort={kind='step', at=0.0, factor=0.5}"])
def test_the_power_gap_is_zero_for_a_user_at_their_current_best(effort):
    """A user pedalling at V*(x) = a(x) / 2b(x) (Part I eq. 6, rho = 1) with the force of their current surface
    e (a - b V*) gives P = mean(e a^2 / 4b), their best: a gap of 0. With a step of the effort to e = 0.5 at t = 0,
    judged against the fresh surface the gap would be 1 - e = 0.5."""
    import pandas as pd

    from smartgym.build import build
    from smartgym.scenarios.loader import builtin_path, load_scenario
    from smartgym.studies.metrics import power_gap

    user = build(load_scenario(builtin_path("crank-part1"), [effort] if effort else [])).loop.user
    x = np.linspace(0.0, 20.0, 2001)
    a = 20.0 + 4.0 * np.cos(x) + 2.0 * np.sin(x)  # crank-part1's [user]
    b = 4.0 + 0.5 * np.cos(x)
    e = 0.5 if effort else 1.0
    v = a / (2.0 * b)
    df = pd.DataFrame({"t": np.linspace(0.0, 10.0, 2001), "x": x, "xdot": v, "user_force": e * (a - b * v)})
    assert power_gap(user, df) == pytest.approx(0.0, abs=1e-9)


def test_the_power_gap_follows_a_fluctuating_effort_too():
    """crank-part2's user, whose effort wanders within 3%: pedalling at V*(x) = a(x)/2b(x) (Part I eq. 6) with the
    force the user model itself gives there at each instant (``User.force``, the effort included) is the best that
    user can give at that instant: a gap of 0, whatever the effort's kind (judged against the effort's mean, 1, it
    would be the wander's weighted mean, not 0)."""
    import pandas as pd

    from smartgym.build import build
    from smartgym.scenarios.loader import builtin_path, load_scenario
    from smartgym.studies.metrics import power_gap

    user = build(load_scenario(builtin_path("crank-part2"))).loop.user
    t = np.linspace(0.0, 60.0, 3001)
    x = 4.0 * t
    a = 36.0 + 6.0 * np.cos(x) + 3.0 * np.sin(x)  # crank-part2's [user]
    b = 4.0 + 0.3 * np.cos(x)
    v = a / (2.0 * b)
    f = np.array([user.force(ti, xi, vi) for ti, xi, vi in zip(t, x, v, strict=True)])
    df = pd.DataFrame({"t": t, "x": x, "xdot": v, "user_force": f})
    assert power_gap(user, df) == pytest.approx(0.0, abs=1e-9)


def test_the_worked_example_study_is_valid_and_its_crank_controllers_meet_the_same_people():
    """examples/studies/league.toml (docs/studies.md's worked example): every one of its 1,200 cases validates, and
    the five crank entries give user k the same person (user table) on the same machine (where it starts aside) for
    the same time, whatever the entry's own scenario held: a league compares controllers, not users."""
    from pathlib import Path

    from smartgym.studies.schema import load_study

    study = load_study(Path(__file__).resolve().parents[1] / "examples" / "studies" / "league.toml")
    assert check(study) == 6 * 200
    by_user: dict = {}
    for case in cases(study):
        if case.user < 3 and case.controller.name != "allen-icl":
            data = case.scenario.data
            machine = {k: v for k, v in data["machine"].items() if k not in ("x0", "xdot0")}  # the start, not it
            by_user.setdefault(case.user, []).append((data["user"], machine, data["simulation"]["duration"]))
    for k, seen in by_user.items():
        assert len(seen) == 5 and all(s == seen[0] for s in seen[1:]), k
    assert by_user[0][0][0] != by_user[1][0][0]  # and two users are two people
