"""`raybot-fmu study VEHICLE`: a grid or a random sample of runs of one kind, on Dask, into one table.

Writes DIR/study.parquet (DIR/study.csv with --csv; DIR/trajectories/<run_id>.npz with
--keep-trajectories), prints the varied inputs and the chosen metrics of every run, and exits 1 when a
run failed (its row holds the error). Runs already in DIR/study.parquet (or its part files) with status ok, made
by the same package sources, are not run again.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from ..cli_options import out, progress, scheduler, vehicle
from ..errors import RaybotError
from ..tables import did_you_mean
from ..vehicle.overrides import SECTIONS, check_keys, read_document
from .design import parse_sample, parse_set, runs as design_runs
from .engine import SCHEDULER_ENV, Run, connect, run_study
from .kinds import KINDS

TABLE = "study.parquet"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    vehicle(parser, deprecated=False)
    parser.add_argument("--kind", choices=tuple(KINDS), default="swim",
                        help="what each run does (default swim: a steady swim at a commanded tailbeat, Fig. 10)")
    parser.add_argument("--set", dest="grid", action="append", default=[], metavar="KEY=start:stop:n|a,b,c",
                        help="grid values of a setting of the kind (frequency, duration, ...) or of a vehicle-file "
                             "key (tail_root.stiffness, controller.amplitude, ...); repeatable")
    parser.add_argument("--sample", action="append", default=[], metavar="KEY=uniform(a,b)|loguniform(a,b)",
                        help="random values of a key, --n of them; repeatable")
    parser.add_argument("--n", type=int, default=0, help="number of sampled points (with --sample)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    parser.add_argument("--metric", action="append", default=None,
                        help="a metric to print (repeatable; default: all of the kind); the table keeps them all")
    out(parser, f"{TABLE} (and its part files while it runs), study.csv, trajectories/")
    parser.add_argument("--csv", action="store_true", help="also write DIR/study.csv")
    parser.add_argument("--keep-trajectories", action="store_true", help="write DIR/trajectories/<run_id>.npz per run")
    scheduler(parser)
    parser.add_argument("--workers", type=int, default=None,
                        help="workers of the embedded cluster (default: one per core)")
    progress(parser, "a progress bar over the runs")


def split_inputs(kind, document, point: dict) -> tuple[dict, dict]:
    """(settings, vehicle-file overrides) of one run's inputs: a key without a dot is a setting of the kind."""
    settings = dict(kind.settings)
    overrides = {}
    for key, value in point.items():
        if "." in key:
            overrides[key] = value
        elif key in settings:
            settings[key] = value
        else:
            raise RaybotError(f"'{key}': not a setting of this kind of run ({', '.join(settings)}) nor a "
                              f"vehicle-file key (SECTION.KEY or BODY.KEY){did_you_mean(key, [*settings, *SECTIONS])}")
    return settings, overrides


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return "-" if value is None else str(value)


def run(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise RaybotError(f"--workers must be at least 1, got {args.workers}")
    kind = KINDS[args.kind]
    unknown = [m for m in args.metric or () if m not in kind.metrics]
    if unknown:
        raise RaybotError(f"--metric '{unknown[0]}': not a metric of a {args.kind} run "
                          f"({', '.join(kind.metrics)}){did_you_mean(unknown[0], kind.metrics)}")
    points = design_runs([parse_set(t) for t in args.grid], [parse_sample(t) for t in args.sample], args.n, args.seed)
    document = read_document(args.vehicle)
    split = [split_inputs(kind, document, p) for p in points]
    check_keys(document, split[0][1])
    runs = [Run(kind.function, document, overrides, settings) for settings, overrides in split]
    table = args.out / TABLE
    where = args.scheduler or os.environ.get(SCHEDULER_ENV) or "an embedded local cluster"
    with connect(args.scheduler, args.workers) as client:
        result = run_study(runs, client, table, args.csv, args.keep_trajectories, args.progress,
                           label=f"{document.name} study")
    varied = [k for k in points[0] if len({repr(p[k]) for p in points}) > 1] or list(points[0])
    metrics = args.metric or list(kind.metrics)
    print(f"{document.name}: {len(runs)} {args.kind} runs on {where}: {result.skipped} already in {table}, "
          f"ran {result.executed}" + (f" ({result.stale} of them again: their rows were made by other package "
                                      "sources)" if result.stale else ""))
    header = varied + metrics + ["status"]
    width = [max(len(c), 10) for c in header]
    print("  ".join(c.rjust(w) for c, w in zip(header, width)))
    for row in result.rows:
        print("  ".join(_cell(row.get(c)).rjust(w) for c, w in zip(header, width)))
    failed = result.failures(varied)
    for name, error in failed:
        print(f"failed: {name}: {error}")
    print(f"wrote {table}" + (f" and {table.with_suffix('.csv')}" if args.csv else ""))
    return 1 if failed else 0
