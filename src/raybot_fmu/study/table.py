"""A study's results: one tidy table, one row per run, as Parquet (and CSV on request).

Columns: run_id, kind, vehicle, vehicle_hash, the run's inputs (settings, then vehicle-file keys), its
metrics, status ("ok" | "failed"), error, wall_time_s, package_version (and trajectory, the file of its
kept trajectory). The file is replaced atomically (written beside, then renamed), so a study that is
killed leaves the table of the runs finished so far.
"""

from __future__ import annotations

import os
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


def write_table(rows: list[dict], path: Path, csv: bool = False) -> list[Path]:
    """PATH (Parquet) and, with csv, PATH with suffix .csv; returns the files written."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    table = _arrow(rows)
    written = [path] + ([path.with_suffix(".csv")] if csv else [])
    for target in written:
        partial = target.with_name(f".{target.name}.partial")
        if target.suffix == ".csv":
            pcsv.write_csv(table, partial)
        else:
            pq.write_table(table, partial)
        os.replace(partial, target)
    return written


def read_table(path: Path) -> list[dict]:
    """The rows of a study's Parquet table (none if the file does not exist)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not path.is_file():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as error:
        raise RaybotError(f"{path}: not a study table (Parquet): {error}") from None
