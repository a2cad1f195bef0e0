"""The experiments' rows as CSV files and as aligned text tables."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def write_rows(rows: list[dict], columns: Sequence[str], path: Path) -> np.ndarray:
    """One CSV line per point (header: the column names); returns the table as an array."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table = np.array([[row[c] for c in columns] for row in rows])
    np.savetxt(path, table, delimiter=",", header=",".join(columns), comments="", fmt="%.6g")
    return table


def format_rows(rows: list[dict], columns: Sequence[str]) -> str:
    """The points as an aligned text table, one line per point."""
    width = [max(len(c), 10) for c in columns]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, width))]
    lines += ["  ".join(f"{row[c]:{w}.4g}" for c, w in zip(columns, width)) for row in rows]
    return "\n".join(lines)
