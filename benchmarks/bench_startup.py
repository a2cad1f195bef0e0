"""Start-up of a fresh process: import raybot_fmu, make each component of a vehicle and configure it (what a
pythonfmu FMU does when it is instantiated, and the monolithic run before its first step).

Two cases, each in fresh child processes (best of --repeat; the child's wall and CPU time, the latter less
moved by other jobs on the machine):
- traced: the trace cache (compiled.Recipe records, `traced/`) is empty, so every step is traced before its
  C is looked up in `compiled/` (the libraries are there: no compilation) — what every process did before
  the trace cache;
- recorded: the records are there (the second process), so the steps are loaded without tracing.

    .venv/bin/python benchmarks/bench_startup.py raybot_full raybot_tail --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import importlib, json, sys, time
t0 = time.perf_counter()
from raybot_fmu.components import components_for, vehicle_file
t1 = time.perf_counter()
path, spec = vehicle_file(sys.argv[1])
times = {"import": t1 - t0}
for c in components_for(spec):
    start = time.perf_counter()
    module, name = c.factory.split(":")
    component = getattr(importlib.import_module(module), name)(path)
    component.configure({p.name: p.start for p in component.ports if p.causality == "parameter"})
    times[c.name] = time.perf_counter() - start
times["total"], times["cpu"] = time.perf_counter() - t0, time.process_time()
print(json.dumps(times))
"""


def run(vehicle: str, cache: Path) -> dict[str, float]:
    env = dict(os.environ, RAYBOT_FMU_CACHE=str(cache))
    done = subprocess.run([sys.executable, "-c", CHILD, vehicle], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def main() -> int:
    from raybot_fmu.compiled import default_cache_dir

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("vehicles", nargs="+")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    libraries = default_cache_dir() / "compiled"
    for vehicle in args.vehicles:
        run(vehicle, default_cache_dir())  # compile whatever is missing, and record: not timed
        best = {}
        for case in ("traced", "recorded"):
            for _ in range(args.repeat):
                with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
                    cache = Path(tmp)
                    (cache / "compiled").symlink_to(libraries)  # the libraries, no records
                    if case == "recorded":
                        run(vehicle, cache)  # the first process records
                    times = run(vehicle, cache)
                if case not in best or times["total"] < best[case]["total"]:
                    best[case] = times
        for case, times in best.items():
            parts = ", ".join(f"{k} {v:.2f}" for k, v in times.items() if k not in ("total", "cpu"))
            print(f"{vehicle}, {case}: {times['total']:.2f} s wall, {times['cpu']:.2f} s CPU ({parts} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
