"""Running a study's runs on Dask: an embedded local cluster, or a scheduler's cluster.

A `Run` is a pure function of its inputs: `function(spec, **settings) -> (metrics, trajectory)` on the
vehicle of a `VehicleDocument` (the file's content, shipped with the run) with dotted-key `overrides`; a run
may also ship `files` (an .ssp's, an FMU's bytes: hashed into its identity, `<name>_hash` columns) and
`arguments` derived from its inputs (not columns), both handed to the function as keywords:
`function(spec, **files, **arguments, **settings)`. A co-simulated run's `parameters` are the .ssv values
of its FMUs (its `ssv:` inputs).
Workers need only this package. `connect` gives a Dask client: to `scheduler` (or the environment's
RAYBOT_FMU_SCHEDULER), else to a LocalCluster of `workers` single-threaded processes (default: one per
core). `run_study` maps the runs over it; a run that raises is a row with status "failed" and its error,
and the study goes on; with a table file, each finished row is written at once as a part file (table.py),
and the runs already in it with status "ok" (same run_id: same function, vehicle content and inputs) and
the same package digest (the digest of the package's Python sources, `compiled.source_digest`, on the
worker that made the row) are not run again: a row made by other sources is run again and replaced.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from .. import __version__
from ..compiled import source_digest
from ..errors import RaybotError
from ..vehicle.overrides import VehicleDocument, spec_of
from .table import read_table, write_part, write_table

SCHEDULER_ENV = "RAYBOT_FMU_SCHEDULER"
CONNECT_TIMEOUT = "10s"


class StudyError(RaybotError):
    """A study cannot run (no scheduler at the address)."""


def package_digest() -> str:
    """The first 16 hex digits of the digest of this package's Python sources: which physics made a row."""
    return source_digest()[:16]


SSV = "ssv:"  # the prefix of an input that is an .ssv parameter of a co-simulated run's FMUs


@dataclass(frozen=True)
class Run:
    function: Callable[..., tuple[dict, dict | None]]
    document: VehicleDocument
    overrides: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)  # .ssv values, {'element.variable': value}
    files: dict[str, bytes] = field(default_factory=dict, repr=False)  # shipped with the run: an .ssp, an FMU
    arguments: dict[str, Any] = field(default_factory=dict, repr=False)  # derived from the inputs: not columns
    file_hashes: dict[str, str] = field(default_factory=dict, init=False)

    def __post_init__(self):
        self.file_hashes.update({name: hashlib.sha256(data).hexdigest()[:16] for name, data in self.files.items()})

    @property
    def kind(self) -> str:
        return self.function.__name__

    @property
    def inputs(self) -> dict[str, Any]:
        return {**self.settings, **self.overrides, **{SSV + k: v for k, v in self.parameters.items()}}

    @property
    def run_id(self) -> str:
        """Hash of the function, the vehicle's content, the shipped files' and the inputs: the identity a resumed
        study skips."""
        what = [f"{self.function.__module__}.{self.function.__qualname__}", self.document.content_hash,
                sorted(self.inputs.items())] + sorted(self.file_hashes.items())
        return hashlib.sha256(json.dumps(what, default=str).encode()).hexdigest()[:16]

    def row(self, **fields) -> dict:
        return {"run_id": self.run_id, "kind": self.kind, "vehicle": self.document.name,
                "vehicle_hash": self.document.content_hash,
                **{f"{name}_hash": h for name, h in self.file_hashes.items()}, **self.inputs, **fields}


def execute(run: Run, keep_trajectory: bool = False) -> tuple[dict, dict | None]:
    """(row, trajectory or None) of one run, on a worker: its metrics, or status "failed" and the error."""
    started = time.perf_counter()
    trajectory = None
    try:
        metrics, trajectory = run.function(spec_of(run.document, run.overrides), **run.files, **run.arguments,
                                           **run.settings)
        outcome = {**metrics, "status": "ok", "error": None}
    except Exception as error:  # the run's failure is its row; the study goes on
        outcome = {"status": "failed", "error": f"{type(error).__name__}: {error}".splitlines()[0]}
    outcome.update(wall_time_s=time.perf_counter() - started, package_version=__version__,
                   package_digest=package_digest())
    return run.row(**outcome), trajectory if keep_trajectory else None


@contextmanager
def connect(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A Dask client: to the scheduler's address (or $RAYBOT_FMU_SCHEDULER), else to an embedded LocalCluster."""
    from distributed import Client, LocalCluster

    address = scheduler or os.environ.get(SCHEDULER_ENV)
    if address:
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as error:
            origin = "--scheduler" if scheduler else SCHEDULER_ENV
            raise StudyError(f"{origin} {address}: no Dask scheduler answers there ({error})") from None
        with client:
            yield client
        return
    with tempfile.TemporaryDirectory(prefix="raybot_study_") as scratch, \
            LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                         dashboard_address=":0", silence_logs=logging.ERROR, local_directory=scratch) as cluster, \
            Client(cluster) as client:  # the workers' scratch space is removed with the cluster
        yield client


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


@dataclass
class StudyResult:
    rows: list[dict]  # one per run, in the order of the runs
    trajectories: dict[str, dict]  # run_id -> the run's trajectory (runs of this call, when kept)
    skipped: int  # runs found in the table, not run again
    executed: int  # runs executed by this call
    stale: int = 0  # runs executed again: their ok row in the table was made by another package digest

    @property
    def succeeded(self) -> list[dict]:
        """The rows of the runs with status ok, in the order of the runs."""
        return [row for row in self.rows if row["status"] == "ok"]

    def failures(self, keys) -> list[tuple[str, str]]:
        """(name, error) of each failed run, named by its inputs `keys`: ('frequency=1.5', 'FloatingPointError: ...')."""
        return [(", ".join(f"{k}={row[k]}" for k in keys), row["error"]) for row in self.rows if row["status"] != "ok"]


def _failure(run: Run, error: BaseException) -> dict:
    """The row of a run whose task Dask could not finish (its worker died too often, ...)."""
    return run.row(status="failed", error=f"{type(error).__name__}: {error}".splitlines()[0], wall_time_s=None,
                   package_version=__version__, package_digest=package_digest())


def run_study(runs: list[Run], client, table: Path | None = None, csv: bool = False,
              keep_trajectories: bool = False, show_progress: bool | None = None, label: str = "study") -> StudyResult:
    """Every run's row (rows of the table reused), the runs on the Dask `client`'s workers (None: one after
    another in this process); each finished run's row written as a part of the table at once, the parts
    compacted into the table at the end."""
    unique = list({r.run_id: r for r in runs}.values())
    existing = read_table(table) if table is not None else []
    ids = {r.run_id for r in unique}
    kept = [row for row in existing if row.get("run_id") not in ids]  # other studies' rows stay in the table
    ok = [row for row in existing if row.get("run_id") in ids and row.get("status") == "ok"]
    done = {row["run_id"]: row for row in ok if row.get("package_digest") == package_digest()}
    todo = [r for r in unique if r.run_id not in done]
    show = sys.stdout.isatty() if show_progress is None else show_progress
    started = time.perf_counter()
    trajectories: dict[str, dict] = {}
    if show:
        progress(0, len(todo), started, label)
    for k, (run, row, trajectory) in enumerate(_finished(todo, client, keep_trajectories, label), 1):
        if trajectory is not None:
            trajectories[run.run_id] = trajectory
            if table is not None:
                row["trajectory"] = str(_save_trajectory(table, run.run_id, trajectory).relative_to(table.parent))
        done[run.run_id] = row
        if table is not None:
            write_part(row, table)
        if show:
            progress(k, len(todo), started, label)
    if table is not None:
        write_table(kept + [done[r.run_id] for r in unique], table, csv)
    return StudyResult([done[r.run_id] for r in runs], trajectories, len(unique) - len(todo), len(todo),
                       len(ok) - (len(unique) - len(todo)))


def _finished(todo: list[Run], client, keep_trajectories: bool, label: str) -> Iterator[tuple[Run, dict, dict | None]]:
    """(run, row, trajectory) of each run as it finishes: on the client's workers, or here in order (client None)."""
    if client is None:
        for run in todo:
            yield (run, *execute(run, keep_trajectories))
        return
    from distributed import as_completed

    futures = {client.submit(execute, r, keep_trajectories, key=f"{label.replace(' ', '_')}-{r.run_id}",
                             pure=False): r for r in todo}
    try:
        for future in as_completed(futures):
            run = futures[future]
            try:
                row, trajectory = future.result()
            except Exception as error:
                row, trajectory = _failure(run, error), None
            yield run, row, trajectory
    finally:
        client.cancel(list(futures))


def _save_trajectory(table: Path, run_id: str, trajectory: dict) -> Path:
    """DIR/trajectories/<run_id>.npz beside the table."""
    path = table.parent / "trajectories" / f"{run_id}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: np.asarray(v) for k, v in trajectory.items()})
    return path


def run_local(runs: list[Run], workers: int | None = None, scheduler: str | None = None, label: str = "study",
              keep_trajectories: bool = False, show_progress: bool | None = None) -> StudyResult:
    """run_study without a table on a client of its own (embedded unless a scheduler is given): for the commands
    that make the seed's figures from the runs that succeed."""
    with connect(scheduler, workers or min(len(runs), os.cpu_count() or 1)) as client:
        return run_study(runs, client, keep_trajectories=keep_trajectories, show_progress=show_progress, label=label)
