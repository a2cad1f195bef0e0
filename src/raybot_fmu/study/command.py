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
from ..components import components_for, vehicle_file
from ..errors import RaybotError
from ..fmi.build import ensure_system
from ..fmi.ssp import read_ssp
from ..tables import did_you_mean
from ..vehicle.overrides import SECTIONS, check_keys, read_document
from .design import parse_sample, parse_set, runs as design_runs
from .engine import SCHEDULER_ENV, SSV, Run, connect, run_study
from .kinds import KINDS

TABLE = "study.parquet"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    vehicle(parser, deprecated=False)
    parser.add_argument("--kind", choices=tuple(KINDS), default="swim",
                        help="what each run does (default swim: a steady swim at a commanded tailbeat, Fig. 10; "
                             "cosim: the swim through the vehicle's .ssp with our master, its FMU parameters as ssv: "
                             "keys)")
    parser.add_argument("--set", dest="grid", action="append", default=[], metavar="KEY=start:stop:n|a,b,c",
                        help="grid values of a setting of the kind (frequency, duration, ...), of a vehicle-file "
                             "key (tail_root.stiffness, controller.amplitude, ...) or, with --kind cosim, of an FMU "
                             "parameter of the .ssv (ssv:dynamics.tail_root.stiffness, ...); repeatable")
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


def split_inputs(kind, point: dict) -> tuple[dict, dict, dict]:
    """(settings, vehicle-file overrides, .ssv parameters) of one run's inputs: a key `ssv:NAME` is a parameter of
    the FMUs, a dotted key a vehicle-file key, a key without a dot a setting of the kind."""
    settings = dict(kind.settings)
    overrides, parameters = {}, {}
    for key, value in point.items():
        if key.startswith(SSV):
            parameters[key.removeprefix(SSV)] = value
        elif "." in key:
            overrides[key] = value
        elif key in settings:
            settings[key] = value
        else:
            raise RaybotError(f"'{key}': not a setting of this kind of run ({', '.join(settings)}) nor a "
                              f"vehicle-file key (SECTION.KEY or BODY.KEY){did_you_mean(key, [*settings, *SECTIONS])}")
    return settings, overrides, parameters


def plant(vehicle: str) -> Path:
    """The vehicle's .ssp of native FMUs (cached, built on demand): what a co-simulated kind's runs run."""
    path, spec = vehicle_file(vehicle)
    return ensure_system(path, components_for(spec), build="native")


def check_parameters(points: list[dict], ssp: Path) -> None:
    """Refuse an `ssv:` key that is no parameter of the .ssp's FMUs (with the closest name) or a value that is no
    number, in one line, before anything runs."""
    known = read_ssp(ssp).parameters
    for point in points:
        for key, value in point.items():
            if not key.startswith(SSV):
                continue
            name = key.removeprefix(SSV)
            if name not in known:
                raise RaybotError(f"'{key}': not a parameter of the FMUs of {ssp.name} (names as in its .ssv, "
                                  f"ELEMENT.VARIABLE){did_you_mean(name, list(known))}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RaybotError(f"'{key}': the value {value!r} is not a number")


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
    split = [split_inputs(kind, p) for p in points]
    check_keys(document, split[0][1])
    ssp = None
    if kind.cosimulated:
        if split[0][1]:
            raise RaybotError(f"'{next(iter(split[0][1]))}': a {args.kind} run co-simulates the vehicle's built FMUs: "
                              f"vary their parameters as {SSV}ELEMENT.VARIABLE keys (the names of its .ssv), not "
                              "vehicle-file keys")
        ssp = plant(args.vehicle)
        check_parameters(points, ssp)
    elif split[0][2]:
        raise RaybotError(f"'{SSV}{next(iter(split[0][2]))}': .ssv parameters set the FMUs of a co-simulation: only "
                          f"--kind {', '.join(k for k, v in KINDS.items() if v.cosimulated)} co-simulates")
    files = {} if ssp is None else {"plant": ssp.read_bytes()}
    runs = [Run(kind.function, document, overrides, settings, parameters, files,
                {"parameters": parameters} if kind.cosimulated else {}) for settings, overrides, parameters in split]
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
