"""Run independent experiment points in parallel over local cores, with a progress bar on stderr (when stdout is a
terminal, or asked for)."""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Callable, Sequence

import numpy as np


def progress(done: int, total: int, started: float, label: str, stream=sys.stderr) -> None:
    """One carriage-return line: [#####.....] done/total, elapsed and estimated remaining time."""
    width = 30
    filled = int(width * done / max(total, 1))
    elapsed = time.perf_counter() - started
    left = f"{elapsed / done * (total - done):6.1f} s left" if done else "   -- s left"
    stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}  "
                 f"{elapsed:6.1f} s elapsed, {left}")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_points(function: Callable, points: Sequence, jobs: int | None = None, label: str = "points",
               show: bool | None = None) -> list:
    """[function(p) for p in points], in parallel processes (jobs: default all cores), order kept; a progress bar
    on stderr if `show` (default: when stdout is a terminal)."""
    jobs = min(len(points), jobs or os.cpu_count() or 1)
    started = time.perf_counter()
    show = sys.stdout.isatty() if show is None else show

    def report(done: int) -> None:
        if show:
            progress(done, len(points), started, label)

    report(0)
    if jobs <= 1:
        results = []
        for k, point in enumerate(points, 1):
            results.append(function(point))
            report(k)
        return results
    results = [None] * len(points)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(function, p): i for i, p in enumerate(points)}
        for k, future in enumerate(as_completed(futures), 1):
            results[futures[future]] = future.result()
            report(k)
    return results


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
