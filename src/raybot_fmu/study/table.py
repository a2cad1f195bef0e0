"""A study's results: one tidy table, one row per run, as Parquet (and CSV on request).

Columns: run_id, kind, vehicle, vehicle_hash, the run's inputs (settings, then vehicle-file keys), its
metrics, status ("ok" | "failed"), error, wall_time_s, package_version, package_digest (and trajectory,
the file of its kept trajectory). While a study runs, each finished run is one small part file,
DIR/<table stem>.parts/<run_id>.json, its row as JSON (append-only: O(1) work per run, ~0.2 ms); at its
end the parts are compacted into the one table and removed. Every file is written beside and renamed, so a study that is
killed leaves a folder that reads as the table plus its parts (`read_table`) and resumes from them.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ..errors import RaybotError


def columns(rows: list[dict]) -> list[str]:
    """Every key of the rows, in the order of first appearance."""
    seen: dict[str, None] = {}
    for row in rows:
        seen.update(dict.fromkeys(row))
    return list(seen)


def _arrow(rows: list[dict]):
    import pyarrow as pa

    try:
        return pa.Table.from_pydict({c: [row.get(c) for row in rows] for c in columns(rows)})
    except (pa.ArrowInvalid, pa.ArrowTypeError) as error:
        raise RaybotError(f"the study's rows do not make a table (a column mixes kinds of values): {error}") from None


def _replace(table, target: Path) -> None:
    """Write the Arrow table to target (Parquet, or CSV by its suffix) beside it, then rename it into place."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    partial = target.with_name(f".{target.name}.partial")
    if target.suffix == ".csv":
        pcsv.write_csv(table, partial)
    else:
        pq.write_table(table, partial)
    os.replace(partial, target)


def parts_folder(path: Path) -> Path:
    """DIR/<stem>.parts: the part files of the table DIR/<stem>.parquet."""
    return path.with_name(f"{path.stem}.parts")


def write_part(row: dict, path: Path) -> Path:
    """One finished run's row as its own part file (JSON) of the table at path, written beside and renamed
    (replacing an earlier part of that run)."""
    part = parts_folder(path) / f"{row['run_id']}.json"
    part.parent.mkdir(parents=True, exist_ok=True)
    partial = part.with_name(f".{part.name}.partial")
    partial.write_text(json.dumps(row))
    os.replace(partial, part)
    return part


def write_table(rows: list[dict], path: Path, csv: bool = False) -> list[Path]:
    """PATH (Parquet) and, with csv, PATH with suffix .csv, then the parts folder removed (its rows are in `rows`);
    returns the files written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table = _arrow(rows)
    written = [path] + ([path.with_suffix(".csv")] if csv else [])
    for target in written:
        _replace(table, target)
    shutil.rmtree(parts_folder(path), ignore_errors=True)
    return written


def _read(path: Path) -> list[dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as error:
        raise RaybotError(f"{path}: not a study table (Parquet): {error}") from None


def read_table(path: Path) -> list[dict]:
    """The rows of a study's Parquet table and of its parts not yet compacted (a part replaces the table's row of
    the same run_id; new runs follow, by part file name); none if neither exists."""
    rows = {row.get("run_id"): row for row in (_read(path) if path.is_file() else [])}
    for part in sorted(parts_folder(path).glob("*.json")):
        try:
            row = json.loads(part.read_text())
        except (OSError, ValueError) as error:
            raise RaybotError(f"{part}: not a part of a study table (one run's row as JSON): {error}") from None
        rows[row.get("run_id")] = row
    return list(rows.values())


def has_table(path: Path) -> bool:
    """Whether a study wrote anything at path: its table or a part of it."""
    return path.is_file() or any(parts_folder(path).glob("*.json"))
