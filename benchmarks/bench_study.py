"""Runs per minute of the Fig. 10 sweep as a study on Dask (1, 2, 4 workers) against a plain local loop.

Run:  .venv/bin/python benchmarks/bench_study.py [--duration 4] [--workers 1,2,4] [--table-runs 500]

The sweep is the runs of `raybot-fmu sweep tailbeat` (raybot_tail, f = 0.5, 1, ..., 3 Hz, dt = 2 ms) with
`--duration` s swims. The plain loop calls experiments.tailbeat.steady_swim on each run in this process; a
study runs the same runs through study.engine.run_study on an embedded LocalCluster of n worker processes
(started before the clock, so the cluster's start-up is reported apart). The plain loop runs once untimed
(warm-up), then is timed before and after the studies (the machine's load drifts). Overhead per run, two ways: the 1-worker study's seconds per
run minus the plain loop's (mean of its two timings), and -- within the same study, immune to the drift --
its seconds per run minus the mean time a run took on its worker (the row's wall_time_s): what Dask and
shipping the run (vehicle document, inputs, row) cost.

The table's cost: the rows of a `--table-runs` study (the sweep's first row, run_id varied), written the way
run_study writes them -- one part file per finished run, compacted into the table at the end -- against
rewriting the whole table after every run (what it did before): the total and the cost per run, to set
beside the plain loop's seconds per run above.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from raybot_fmu.experiments.tailbeat import steady_swim
from raybot_fmu.study.engine import Run, connect, execute, run_study
from raybot_fmu.study.table import write_part, write_table
from raybot_fmu.vehicle.overrides import read_document, spec_of

FREQUENCIES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run (default 4)")
    parser.add_argument("--workers", default="1,2,4", help="worker counts (default 1,2,4)")
    parser.add_argument("--table-runs", type=int, default=500, help="rows of the table-cost study (default 500)")
    args = parser.parse_args()
    document = read_document("raybot_tail")
    settings = dict(amplitude=None, duration=args.duration, window=args.duration / 2, step_size=2e-3)
    runs = [Run(steady_swim, document, settings={**settings, "frequency": f}) for f in FREQUENCIES]
    row, _ = execute(runs[0])  # this process's first run traces the step functions: not timed

    def plain_loop() -> float:
        t0 = time.perf_counter()
        for run in runs:
            steady_swim(spec_of(document, {}), **run.settings)
        return time.perf_counter() - t0

    plain_loop()  # warm-up, not timed: this process's first runs pay one-time costs (measured 3x slower)
    loops = [plain_loop()]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {len(runs)} runs of {args.duration:g} s")
    print("| how | runs/min | s per run | cluster start [s] |")
    print("|---|---|---|---|")
    print(f"| plain loop, this process | {60 * len(runs) / loops[0]:.1f} | {loops[0] / len(runs):.2f} | - |")
    per_run, in_study = {}, {}
    for n in (int(w) for w in args.workers.split(",")):
        t0 = time.perf_counter()
        with connect(workers=n) as client:
            start = time.perf_counter() - t0
            client.run(lambda: execute(runs[0]))  # each worker traces once, as this process did: not timed
            t0 = time.perf_counter()
            result = run_study(runs, client, show_progress=False)
            wall = time.perf_counter() - t0
        assert all(r["status"] == "ok" for r in result.rows), [r["error"] for r in result.rows]
        per_run[n] = wall / len(runs)
        in_study[n] = per_run[n] - sum(r["wall_time_s"] for r in result.rows) / len(runs) / n
        print(f"| study, {n} worker{'s' if n > 1 else ''} | {60 * len(runs) / wall:.1f} | {per_run[n]:.2f} | {start:.1f} |")
    loops.append(plain_loop())
    print(f"| plain loop again | {60 * len(runs) / loops[1]:.1f} | {loops[1] / len(runs):.2f} | - |")
    if 1 in per_run:
        print(f"overhead per run: study at 1 worker - plain loop (mean of both): "
              f"{per_run[1] - sum(loops) / 2 / len(runs):+.3f} s; within the 1-worker study (s per run - mean "
              f"worker time of a run): {in_study[1]:+.3f} s")
    table_cost(row, args.table_runs)


def table_cost(row: dict, n: int) -> None:
    """Seconds to write the rows of an n-run study: a part per run + one compaction, against a rewrite per run."""
    rows = [{**row, "run_id": f"{k:016x}"} for k in range(n)]
    with tempfile.TemporaryDirectory() as tmp:
        table = Path(tmp) / "parts" / "study.parquet"
        t0 = time.perf_counter()
        for r in rows:
            write_part(r, table)
        parts = time.perf_counter() - t0
        write_table(rows, table)
        compact = time.perf_counter() - t0 - parts
        table = Path(tmp) / "rewrite" / "study.parquet"
        t0 = time.perf_counter()
        for k in range(1, n + 1):
            write_table(rows[:k], table)
        rewrite = time.perf_counter() - t0
    print(f"table of a {n}-run study (load average {os.getloadavg()[0]:.1f}): a part per run {1e3 * parts / n:.2f} ms, "
          f"compaction {compact:.2f} s, total {parts + compact:.2f} s ({1e3 * (parts + compact) / n:.2f} ms per run); "
          f"rewriting the table after every run (before): {rewrite:.2f} s ({1e3 * rewrite / n:.2f} ms per run)")


if __name__ == "__main__":
    main()
