"""A study on a real Dask cluster: a `dask scheduler` and two `dask worker` processes on 127.0.0.1 (random free
ports, always stopped), reached through --scheduler. Its rows equal the embedded run's; killing a worker in the
middle of a study loses no run. Runs: 4 swims of raybot_tail, 0.5 s at dt = 2.5 ms."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from raybot_fmu.cli import main
from raybot_fmu.study.table import has_table, read_table

# 8 s swims: long enough (about a second each with the steps from the trace cache) that a worker can be killed
# while runs are still in flight; 0.5 s swims finished all four before the test saw the table's first row
STUDY = ["study", "raybot_tail", "--set", "frequency=1.5,2,2.5,3", "--set", "duration=8", "--set", "window=4",
         "--set", "step_size=0.0025", "--no-progress"]
TIMING = {"wall_time_s"}  # the only columns that differ between two executions of the same runs


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(process: subprocess.Popen) -> None:
    """End a process group we started: SIGTERM, then SIGKILL after 10 s."""
    if process.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 30)):
        try:
            os.killpg(process.pid, sig)
            process.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            return


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """(address, [worker processes]) of a scheduler and two single-threaded workers."""
    from distributed import Client

    logs = tmp_path_factory.mktemp("dask_logs")
    dask = [sys.executable, "-m", "dask"]
    address = f"tcp://127.0.0.1:{_free_port()}"
    started = []

    def start(name, *args):
        log = open(logs / f"{name}.log", "w")
        started.append(subprocess.Popen([*dask, *args], stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        return started[-1]
    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
              "--dashboard-address", f"127.0.0.1:{_free_port()}")
        workers = [start(f"worker{k}", "worker", address, "--nworkers", "1", "--nthreads", "1", "--name", f"w{k}",
                         "--host", "127.0.0.1", "--dashboard-address", f"127.0.0.1:{_free_port()}",
                         "--local-directory", str(logs)) for k in (1, 2)]
        deadline = time.monotonic() + 120
        while True:  # the scheduler takes a moment to listen
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(2, timeout=120)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield address, workers
    finally:
        for process in reversed(started):
            _stop(process)


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    """The study's rows from the embedded local cluster."""
    out = tmp_path_factory.mktemp("embedded")
    assert main([*STUDY, "--workers", "2", "--out", str(out)]) == 0
    return read_table(out / "study.parquet")


def _same(rows, reference):
    strip = lambda r: {k: v for k, v in r.items() if k not in TIMING}
    return [strip(r) for r in rows] == [strip(r) for r in reference]


def test_rows_through_the_scheduler_equal_the_embedded_rows(cluster, embedded, tmp_path, capsys):
    address, _ = cluster
    assert main([*STUDY, "--scheduler", address, "--out", str(tmp_path)]) == 0
    assert f"4 swim runs on {address}: 0 already in" in capsys.readouterr().out
    rows = read_table(tmp_path / "study.parquet")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert _same(rows, embedded)


def test_the_environment_names_the_scheduler_when_no_option_does(cluster, embedded, tmp_path, capsys, monkeypatch):
    address, _ = cluster
    monkeypatch.setenv("RAYBOT_FMU_SCHEDULER", address)
    one = [*STUDY[:3], "frequency=2", *STUDY[4:]]
    assert main([*one, "--out", str(tmp_path)]) == 0
    assert f"1 swim runs on {address}: 0 already in" in capsys.readouterr().out
    assert _same(read_table(tmp_path / "study.parquet"), [r for r in embedded if r["frequency"] == 2])


def test_killing_a_worker_in_the_middle_of_a_study_loses_no_run(cluster, embedded, tmp_path):
    address, workers = cluster
    table = tmp_path / "study.parquet"
    study = subprocess.Popen([sys.executable, "-m", "raybot_fmu.cli", *STUDY, "--scheduler", address, "--out",
                              str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        deadline = time.monotonic() + 600
        while not has_table(table) and study.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert study.poll() is None, "the study ended before a worker could be killed"
        assert len(read_table(table)) < 4
        os.killpg(workers[0].pid, signal.SIGKILL)  # the worker (and its nanny), with a run in progress
        out, err = study.communicate(timeout=900)
    finally:
        _stop(study)
    assert study.returncode == 0, err
    rows = read_table(table)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert _same(rows, embedded)
