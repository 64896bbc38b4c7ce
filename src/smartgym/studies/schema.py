"""The study file (``STUDY.toml``): what is compared, on whom, how often. Validated once, here, with the scenario's
types and error style (:class:`smartgym.scenarios.ScenarioError` naming the offending key and what would be valid).

::

    [study]
    name = "league"            # the study's name (a name: no '/', no control characters)
    description = "..."        # optional
    seed = 7                   # the population's and the cases' seeds derive from it
    replicates = 2             # seeds per (controller, user): the variability's, the noise's
    timeseries = false         # true: also each case's thinned time series (timeseries/), not only its row

    [[controller]]             # one entry of the league, at least one
    name = "part2"             # unique
    scenario = "crank-part2"   # a built-in scenario's name, or a scenario file (relative to the study file)
    set = { "simulation.duration" = 300.0 }   # optional: dotted keys, as `smartgym run --set`

    [population]
    size = 200                 # users (not with sampler = "table")
    sampler = "lhs"            # "lhs" (Latin hypercube), "sobol" (a power of 2), "table" (measured users)
    table = "users.csv"        # sampler = "table": one row per user, a header of dotted keys, numbers

    [population.parameters."user.a.cos.0"]    # a dotted scenario key (an array's item by its index)
    distribution = "uniform"   # uniform (low, high) | normal (mean, std; optional low, high: truncated)
                               # | lognormal (median, sigma)
    low = 30.0
    high = 42.0
    controllers = ["part2"]    # optional: the entries it applies to (default: every one)

Every parameter's key is checked where it is used, by the scenario's own validation of each case
(:mod:`smartgym.studies.cases`): an error there names the study's key too.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from smartgym.scenarios.nesting import check_depth, check_text_depth
from smartgym.scenarios.schema import (
    ANY,
    OPTIONAL,
    POSITIVE,
    ArrayOf,
    Boolean,
    Choice,
    Context,
    Field,
    FieldType,
    FilePath,
    Integer,
    Name,
    String,
    Table,
    _check_fields,
    fail,
    join,
    show,
    what,
)

#: the distributions a parameter can be drawn from, and their keys (required, optional)
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "lognormal": (("median", "sigma"), ()),
}

#: the largest population and replicate count a study file may ask for (a typo's 1e9 users is refused, not run)
MAX_USERS = 1_000_000
MAX_REPLICATES = 1000


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution: ``kind`` and its numbers (``low``/``high`` bound a normal: truncated)."""

    kind: str
    values: tuple[tuple[str, float], ...]

    def get(self, name: str) -> float | None:
        return dict(self.values).get(name)

    def frozen(self):
        """The scipy.stats distribution (its ``ppf`` maps the sampler's uniforms to values)."""
        from scipy import stats

        v = dict(self.values)
        if self.kind == "uniform":
            return stats.uniform(loc=v["low"], scale=v["high"] - v["low"])
        if self.kind == "normal":
            lo = (v["low"] - v["mean"]) / v["std"] if "low" in v else -math.inf
            hi = (v["high"] - v["mean"]) / v["std"] if "high" in v else math.inf
            if math.isinf(lo) and math.isinf(hi):
                return stats.norm(loc=v["mean"], scale=v["std"])
            return stats.truncnorm(lo, hi, loc=v["mean"], scale=v["std"])
        return stats.lognorm(s=v["sigma"], scale=v["median"])


@dataclass(frozen=True)
class Parameter:
    """A dotted scenario key drawn from a distribution, for the controllers named (None: every one)."""

    key: str
    distribution: Distribution
    controllers: tuple[str, ...] | None


@dataclass(frozen=True)
class ControllerEntry:
    """One entry of the league: a name, its base scenario (a built-in's name or a file's absolute path) and its
    overrides (``dotted.key=value`` strings, as ``smartgym run --set``)."""

    name: str
    scenario: str
    overrides: tuple[str, ...]
    index: int = 0  # its place among the [[controller]] entries (the study's keys name it so)


@dataclass(frozen=True)
class Population:
    """``size`` users drawn by ``sampler`` over ``parameters``, or the rows of a measured ``table``."""

    size: int
    sampler: str
    parameters: tuple[Parameter, ...]
    table: tuple[tuple[tuple[str, float], ...], ...] | None = None


@dataclass(frozen=True)
class Study:
    """A validated study file (:func:`load_study`)."""

    name: str
    description: str
    seed: int
    replicates: int
    controllers: tuple[ControllerEntry, ...]
    population: Population
    source: Path | None
    base_dir: Path
    timeseries: bool = False


class _Distribution(FieldType):
    """A parameter's table: ``distribution`` and its numbers, checked against each other."""

    def describe(self) -> str:
        return "a table with distribution = " + " | ".join(map(repr, DISTRIBUTIONS)) + " and its numbers"

    def check(self, value: Any, key: str, unit: str, ctx: Context) -> dict:
        if not isinstance(value, Mapping):
            fail(key, f"expected a table, got {what(value)}", "give " + self.describe())
        kind = Choice(tuple(DISTRIBUTIONS)).check(value.get("distribution", "uniform"), join(key, "distribution"),
                                                  "", ctx)  # fmt: skip
        required, optional = DISTRIBUTIONS[kind]
        allowed = {"distribution", "controllers", *required, *optional}
        for k in value:
            if k not in allowed:
                fail(join(key, str(k)), f"not a key of a {kind} distribution",
                     f"give {', '.join(required + optional)} (and optionally controllers)")  # fmt: skip
        nums = {}
        for k in required + optional:
            if k in value:
                nums[k] = ANY.check(value[k], join(key, k), "", ctx)
            elif k in required:
                fail(join(key, k), f"missing: a {kind} distribution needs {', '.join(required)}",
                     f"give {k} = a number")  # fmt: skip
        if kind == "uniform" and not nums["low"] < nums["high"]:
            fail(join(key, "high"), f"must be above low ({nums['low']:g}), not {nums['high']:g}",
                 "give low < high")  # fmt: skip
        if kind == "normal":
            POSITIVE.check(nums["std"], join(key, "std"), "", ctx)
            if "low" in nums and "high" in nums and not nums["low"] < nums["high"]:
                fail(join(key, "high"), f"must be above low ({nums['low']:g}), not {nums['high']:g}",
                     "give low < high")  # fmt: skip
        if kind == "lognormal":
            POSITIVE.check(nums["median"], join(key, "median"), "", ctx)
            POSITIVE.check(nums["sigma"], join(key, "sigma"), "", ctx)
        out = {"distribution": kind, **nums}
        if "controllers" in value:
            out["controllers"] = ArrayOf(Name(), min_len=1).check(value["controllers"], join(key, "controllers"),
                                                                  "", ctx)  # fmt: skip
        return out


class _Parameters(FieldType):
    """``population.parameters``: dotted scenario keys, each a distribution table."""

    def describe(self) -> str:
        return 'a table of "dotted.scenario.key" = {distribution = ..., ...}'

    def check(self, value: Any, key: str, unit: str, ctx: Context) -> dict:
        if not isinstance(value, Mapping):
            fail(key, f"expected a table, got {what(value)}", "give " + self.describe())
        out = {}
        for name, spec in _unique(_flatten(value, leaf=_is_leaf), key).items():
            sub = f'{key}."{name}"'
            if not name or any(not part for part in name.split(".")):
                fail(sub, f"{show(name)} is not a dotted scenario key", 'quote it: "user.a.cos.0" = {...}')
            out[name] = _Distribution().check(spec, sub, "", ctx)
        return out


def _flatten(value: Mapping, prefix: str = "", leaf=lambda v: not isinstance(v, Mapping)):
    """(dotted key, value) of a table of dotted keys: TOML reads ``[population.parameters.user.F]`` without quotes
    as nested tables; a value ``leaf`` accepts ends a key. A key reached twice (quoted and nested) is refused."""
    for k, v in value.items():
        name = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping) and not leaf(v):
            yield from _flatten(v, name, leaf)
        else:
            yield name, v


def _is_leaf(v: Any) -> bool:
    """A distribution's table: it has a ``distribution`` key, or a number in it."""
    return not isinstance(v, Mapping) or "distribution" in v or any(not isinstance(x, Mapping) for x in v.values())


def _unique(pairs, key: str) -> dict:
    out: dict = {}
    for name, v in pairs:
        if name in out:
            fail(f'{key}."{name}"', "is given twice (quoted and as nested tables)", "give it once")
        out[name] = v
    return out


class _Overrides(FieldType):
    """``controller.set``: dotted scenario keys and their values (the scenario's validation checks them)."""

    def describe(self) -> str:
        return 'a table of "dotted.scenario.key" = value'

    def check(self, value: Any, key: str, unit: str, ctx: Context) -> dict:
        if not isinstance(value, Mapping):
            fail(key, f"expected a table, got {what(value)}", "give " + self.describe())
        return _unique(_flatten(value), key)


SCHEMA = Table(
    (
        Field(
            "study",
            Table(
                (
                    Field("name", Name(), "", "The study's name."),
                    Field("description", String(), "", "What the study asks.", ""),
                    Field("seed", Integer(ge=0), "1", "The seed every user's and case's seed derives from.", 0),
                    Field("replicates", Integer(ge=1, le=MAX_REPLICATES), "1", "Seeds per (controller, user).", 1),
                    Field(
                        "timeseries",
                        Boolean(),
                        "",
                        "Also keep each case's time series, thinned as `smartgym run` thins timeseries.parquet "
                        "(the case's `output.record_rate`, 'auto' by default: every sample near an event, the rest "
                        "at the auto rate), one Parquet file per case under timeseries/. Off: a row per case only, "
                        "no record outlives its case's summary.",
                        False,
                    ),
                )
            ),
            "",
            "The study.",
        ),
        Field(
            "controller",
            ArrayOf(
                Table(
                    (
                        Field("name", Name(max_length=60), "", "The entry's name in the league (unique)."),
                        Field("scenario", String(), "", "A built-in scenario's name, or a scenario file."),
                        Field("set", _Overrides(), "", "Overrides of the scenario (dotted keys).", {}),
                    )
                ),
                min_len=1,
            ),
            "",
            "The league's entries: [[controller]] tables.",
        ),
        Field(
            "population",
            Table(
                (
                    Field(
                        "size", Integer(ge=1, le=MAX_USERS), "1", "Users (not with sampler = 'table').", OPTIONAL
                    ),  # fmt: skip
                    Field("sampler", Choice(("lhs", "sobol", "table")), "", "How the users are drawn.", "lhs"),
                    Field(
                        "table", FilePath(what="a CSV of measured users"), "", "sampler = 'table': the users.", OPTIONAL
                    ),  # fmt: skip
                    Field("parameters", _Parameters(), "", "The users' parameters and their distributions.", {}),
                )
            ),
            "",
            "The virtual users.",
        ),
    )
)


def load_study(path: str | Path) -> Study:
    """The validated study of the file at ``path``: a ScenarioError naming the key on bad input."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        fail(str(path), f"cannot read the study file: {e}", "give a readable TOML file")
    return parse_study(text, path.parent, source=path)


def parse_study(text_or_dict: str | Mapping, base_dir: str | Path | None = None, source: Path | None = None) -> Study:
    """Validate a study given as TOML text or a parsed dict (relative paths start from ``base_dir``)."""
    origin = str(source) if source is not None else "<study>"
    if isinstance(text_or_dict, str):
        check_text_depth(text_or_dict, origin)
        try:
            doc = tomllib.loads(text_or_dict)
        except ValueError as exc:
            fail(origin, f"invalid TOML: {exc}", "fix the syntax at that line")
    elif isinstance(text_or_dict, Mapping):
        check_depth(text_or_dict)
        doc = dict(text_or_dict)
    else:
        fail(origin, f"expected TOML text or a dict, got {what(text_or_dict)}", "pass a str or a dict")
    base = (Path(base_dir) if base_dir is not None else Path.cwd()).resolve()
    ctx = Context(base)
    data = _check_fields(SCHEMA.fields, doc, "", ctx, out=ctx.root)
    return _study(data, base, source)


def setting_key(index: int, key: str) -> str:
    """The study file's name of entry ``index``'s setting ``key`` (``controller[0].set."user.a"``)."""
    return f'controller[{index}].set."{key}"'


def _study(data: dict, base: Path, source: Path | None) -> Study:
    from smartgym.scenarios.loader import builtin_names

    names = [c["name"] for c in data["controller"]]
    for i, n in enumerate(names):
        if n in names[:i]:
            fail(f"controller[{i}].name", f"{n!r} names two entries", "give each [[controller]] its own name")
    entries = []
    for i, c in enumerate(data["controller"]):
        scenario = c["scenario"]
        if scenario not in builtin_names():
            p = Path(scenario).expanduser()
            p = p if p.is_absolute() else base / p
            if not p.is_file():
                fail(f"controller[{i}].scenario", f"neither a built-in scenario nor a file: {show(scenario, 80)}",
                     f"give one of {', '.join(builtin_names())}, or a path relative to {base}")  # fmt: skip
            scenario = str(p.resolve())
        overrides = tuple(f"{k}={_toml_value(v, setting_key(i, k))}" for k, v in c["set"].items())
        entries.append(ControllerEntry(c["name"], scenario, overrides, i))
    pop = data["population"]
    params = []
    for key, spec in pop["parameters"].items():
        sub = f'population.parameters."{key}"'
        only = spec.get("controllers")
        if only is not None:
            for name in only:
                if name not in names:
                    fail(join(sub, "controllers"), f"no [[controller]] is named {name!r}",
                         f"name one of {', '.join(map(repr, names))}")  # fmt: skip
        values = tuple((k, float(v)) for k, v in spec.items() if k not in ("distribution", "controllers"))
        params.append(Parameter(key, Distribution(spec["distribution"], values), tuple(only) if only else None))
    sampler = pop["sampler"]
    table = None
    if sampler == "table":
        if "table" not in pop:
            fail("population.table", "missing: sampler = 'table' reads its users from a CSV",
                 "give table = 'users.csv', or another sampler")  # fmt: skip
        if "size" in pop:
            fail("population.size", "not used by sampler = 'table' (the table's rows are the users)",
                 "remove it")  # fmt: skip
        if params:
            fail("population.parameters", "not used by sampler = 'table' (the table's columns are the keys)",
                 "remove it, or use sampler = 'lhs' or 'sobol'")  # fmt: skip
        table = read_users(Path(pop["table"]))
        size = len(table)
    else:
        if "table" in pop:
            fail("population.table", f"not used by sampler = {sampler!r}", "remove it, or use sampler = 'table'")
        if "size" not in pop:
            fail("population.size", "missing: how many users to draw", "give size = a whole number >= 1")
        size = int(pop["size"])
        if not params:
            fail("population.parameters", f"sampler = {sampler!r} draws nothing without parameters",
                 'give [population.parameters."user.key"] tables, or sampler = "table"')  # fmt: skip
        if sampler == "sobol" and size & (size - 1):
            fail(
                "population.size",
                f"a Sobol sequence is balanced at a power of 2, not at {size}",
                f"give {1 << (size - 1).bit_length()} or {1 << ((size).bit_length() - 1)}, or sampler = 'lhs'",
            )
    s = data["study"]
    return Study(s["name"], s["description"], int(s["seed"]), int(s["replicates"]), tuple(entries),
                 Population(size, sampler, tuple(params), table), source, base, bool(s["timeseries"]))  # fmt: skip


def resolved_text(text: str, study: Study) -> str:
    """The study file ``text`` with its paths absolute (each controller's scenario file, the users' table), so that
    it means the same read from anywhere."""
    import tomli_w

    doc = tomllib.loads(text)
    for entry, table in zip(study.controllers, doc.get("controller", []), strict=True):
        table["scenario"] = entry.scenario
    pop = doc.get("population", {})
    if "table" in pop:
        path = Path(pop["table"]).expanduser()
        pop["table"] = str((path if path.is_absolute() else study.base_dir / path).resolve())
    return tomli_w.dumps(doc)


def _toml_value(v: Any, key: str) -> str:
    """A value as an override's right-hand side (TOML)."""
    import tomli_w

    try:
        line = tomli_w.dumps({"v": v})
    except (TypeError, ValueError) as e:
        fail(key, f"cannot be written as a scenario value: {e}", "give a number, a string, a boolean or an array")
    return line.split("=", 1)[1].strip()


def read_users(path: Path) -> tuple[tuple[tuple[str, float], ...], ...]:
    """The rows of a measured users' CSV: a header of dotted scenario keys, then one row of numbers per user."""
    key = "population.table"
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        fail(key, f"cannot read {path}: {e}", "give a CSV file")
    if len(rows) < 2:
        fail(key, f"{path} has no users (a header and at least one row are needed)",
             "give a header of dotted keys, then one row per user")  # fmt: skip
    header = [h.strip() for h in rows[0]]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        fail(key, f"{path}: column {twice[0]} is given twice", "give each dotted key one column")
    for h in header:
        if not h or any(not p for p in h.split(".")):
            fail(key, f"column {show(h)} is not a dotted scenario key", "name each column e.g. user.a.cos.0")
    out = []
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            fail(key, f"{path} line {n}: {len(row)} values for {len(header)} columns", "give one value per column")
        values = []
        for h, cell in zip(header, row, strict=True):
            try:
                x = float(cell)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                fail(key, f"{path} line {n}, column {h}: {show(cell)} is not a finite number", "give numbers")
            values.append((h, x))
        out.append(tuple(values))
    return tuple(out)
