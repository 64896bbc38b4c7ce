"""The results of a study: a partitioned Parquet dataset, one row per case, written as cases finish.

Layout (``DIR``): ``study.toml`` (the study file as given), ``study.resolved.toml`` (the same, its paths made
absolute), ``results/controller=<name>/part-<k>.parquet`` (hive
partitioning: pandas, pyarrow, R's arrow and MATLAB's parquetDatastore read the folder, the partition as a
column), and with ``[study] timeseries = true`` ``timeseries/controller=<name>/u<user>-r<replicate>.parquet``, each
case's record thinned as ``smartgym run`` thins its timeseries.parquet, with a ``case_id`` column
(:func:`load_series`). A case's series is written before its row: a case with a row has its series. Each part is
written to a temporary name and renamed, so a part is whole or absent whatever kills the study; a case is finished
when its row is in a part. :func:`finished` reads them back, one row per case (the first, should a case appear
twice), so a resumed study runs only the cases that are not there.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pandas as pd

RESULTS = "results"
#: each case's thinned time series, when the study keeps them (``[study] timeseries = true``)
SERIES = "timeseries"
STUDY_FILE = "study.toml"
#: the study file with its paths made absolute (its scenario files, its users' table): what the report reads, from
#: any working directory
RESOLVED_FILE = "study.resolved.toml"


def partition(out: Path, controller: str) -> Path:
    """The folder of one controller's parts (hive partitioning: the folder's name gives the column)."""
    return out / RESULTS / f"controller={controller}"


def write_part(out: Path, controller: str, rows: list[dict]) -> Path:
    """Write ``rows`` (of one controller) as a new part, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = partition(out, controller)
    folder.mkdir(parents=True, exist_ok=True)
    name = f"part-{uuid.uuid4().hex[:12]}.parquet"
    table = pa.Table.from_pylist([{k: v for k, v in r.items() if k != "controller"} for r in rows])
    table = pa.table({name: _typed(name, table.column(name)) for name in table.column_names})
    tmp = folder / f".{name}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, folder / name)
    return folder / name


def sweep(out: Path) -> None:
    """Remove what a killed run left half-written: the temporary files of parts and series (``.NAME.tmp``). Every
    write renames a complete file into place, so a temporary one was never a result and nothing reads it; a study
    started again on the folder removes them before it writes."""
    for folder in (Path(out) / RESULTS, Path(out) / SERIES):
        if folder.is_dir():
            for path in folder.glob("*/.*.tmp"):
                path.unlink(missing_ok=True)


def series_path(out: Path, case_id: str) -> Path:
    """Where the time series of case ``<controller>/u<user>/r<replicate>`` is kept."""
    controller, rest = case_id.split("/", 1)
    return Path(out) / SERIES / f"controller={controller}" / f"{rest.replace('/', '-')}.parquet"


def write_series(out: Path, case_id: str, series: pd.DataFrame) -> Path:
    """Write a case's thinned time series (its ``case_id`` first), atomically; a case run again replaces it."""
    path = series_path(out, case_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    frame = series.reset_index(drop=True)
    frame.insert(0, "case_id", pd.Categorical([case_id] * len(frame)))
    tmp = path.parent / f".{path.name}.tmp"
    frame.to_parquet(tmp, engine="pyarrow", index=False)
    os.replace(tmp, path)
    return path


def load_series(out: Path, case_id: str | None = None, controller: str | None = None) -> pd.DataFrame:
    """The kept time series: one case's (``case_id``), one controller's, or every case's (then a ``controller``
    column says whose; the controllers' columns unified, missing where a controller records none)."""
    root = Path(out) / SERIES
    if case_id is not None:
        path = series_path(out, case_id)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: case {case_id} has no time series (the study keeps them with "
                                    "[study] timeseries = true; is the case finished?)")  # fmt: skip
        return pd.read_parquet(path)
    folders = [root / f"controller={controller}"] if controller is not None else sorted(root.glob("controller=*"))
    frames = []
    for folder in folders:
        for path in sorted(folder.glob("*.parquet")):
            frame = pd.read_parquet(path)
            frame.insert(1, "controller", folder.name.split("=", 1)[1])
            frames.append(frame)
    if not frames:
        return pd.DataFrame(columns=["case_id", "controller", "t"])
    frame = pd.concat(frames, ignore_index=True)
    frame["case_id"] = frame["case_id"].astype("category")
    return frame


#: the columns whose type does not depend on the values a part happens to hold (a part whose cases all failed has
#: no number in power_gap: its column would otherwise be of no type)
TYPES = {"case_id": "string", "status": "string", "reason": "string", "digest": "string", "user": "int64",
         "replicate": "int64", "seed": "int64", "attempts": "int64", "wall_s": "float64", "passive": "bool",
         "safety_events": "int64", "work_kJ": "float64", "mean_power_W": "float64", "peak_power_W": "float64",
         "cadence_rpm": "float64", "time_in_zone_s": "float64", "passivity_margin_J": "float64",
         "time_in_training_s": "float64", "power_gap": "float64"}  # fmt: skip


def _typed(name: str, column):
    import pyarrow as pa

    if name in TYPES:
        return column.cast(pa.type_for_alias(TYPES[name]))
    if name.startswith("p.") and pa.types.is_null(column.type):
        return column.cast(pa.float64())
    return column


def load(out: Path) -> pd.DataFrame:
    """Every finished case of the study in ``out``, one row each, with its ``controller`` column. The parts' columns
    are unified (a column a part lacks is missing there), and the dtypes are pandas' nullable ones (boolean, Int64,
    Float64, string: a missing value is ``pd.NA``), the same whichever parts a study has written so far."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    root = Path(out) / RESULTS
    for folder in sorted(root.glob("controller=*")) if root.is_dir() else []:
        controller = folder.name.split("=", 1)[1]
        for part in sorted(folder.glob("part-*.parquet")):
            t = pq.read_table(part)
            tables.append(t.add_column(1, "controller", pa.array([controller] * t.num_rows, pa.string())))
    if not tables:
        return pd.DataFrame(columns=["case_id", "controller", "status"])
    table = pa.concat_tables(tables, promote_options="permissive")
    df = table.to_pandas(types_mapper=_NULLABLE.get)
    return df.drop_duplicates(subset="case_id", keep="first").reset_index(drop=True)


def _nullable():
    import pyarrow as pa

    return {pa.bool_(): pd.BooleanDtype(), pa.int64(): pd.Int64Dtype(), pa.float64(): pd.Float64Dtype(),
            pa.string(): pd.StringDtype(), pa.large_string(): pd.StringDtype()}  # fmt: skip


class _Lazy(dict):
    def get(self, key, default=None):
        if not self:
            self.update(_nullable())
        return super().get(key, default)


_NULLABLE = _Lazy()


def compact(out: Path) -> None:
    """Rewrite each controller's parts as one (their columns unified), so that a reader of the folder (pandas,
    R's arrow, MATLAB) sees one schema per controller: the new part is written whole, then the old ones removed
    (killed in between, the rows are there twice, which :func:`load` keeps once and the next compaction mends)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(out) / RESULTS
    for folder in sorted(root.glob("controller=*")) if root.is_dir() else []:
        parts = sorted(folder.glob("part-*.parquet"))
        if len(parts) < 2:
            continue
        table = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="permissive")
        seen: set = set()
        keep = []
        for i, case in enumerate(table.column("case_id").to_pylist()):
            if case not in seen:
                seen.add(case)
                keep.append(i)
        table = table.take(pa.array(keep)).sort_by("case_id")
        name = f"part-{uuid.uuid4().hex[:12]}.parquet"
        tmp = folder / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, folder / name)
        for p in parts:
            p.unlink()


def finished(out: Path) -> dict[str, str | None]:
    """The ids of the finished cases and their scenario's digest."""
    df = load(out)
    if df.empty:
        return {}
    return dict(zip(df["case_id"], df["digest"], strict=True))
