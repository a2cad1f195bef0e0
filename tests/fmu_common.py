"""Shared helpers of the RayBot FMU tests: which vehicle, the build cache, the child-process runner."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

from raybot_fmu.components import components_for, vehicle_file
from raybot_fmu.fmi.build import ensure_system
from raybot_fmu.vehicle import vehicle_names

HERE = Path(__file__).parent
TAIL_TEST = HERE / "data" / "tail_test.toml"


def tail_vehicle() -> str:
    """The shipped tail-only RayBot when it exists, else the test's own tail vehicle (same sections)."""
    return "raybot_tail" if "raybot_tail" in vehicle_names() else str(TAIL_TEST)


def build(tmp_path_factory, vehicle: str, **options) -> tuple[Path, Path, list]:
    """(vehicle file, cached .ssp, component specs); one cache for all FMU test modules of a session."""
    path, spec = vehicle_file(vehicle)
    cache = tmp_path_factory.getbasetemp() / "fmu_cache"
    components = components_for(spec)
    return path, ensure_system(path, components, cache_dir=cache, **options), components


def cli(*args, cache: Path) -> subprocess.CompletedProcess:
    """`raybot-fmu ARGS` in a child process with the build cache `cache`."""
    env = dict(os.environ, RAYBOT_FMU_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "raybot_fmu.cli", *args], env=env, capture_output=True,
                          text=True, timeout=600)


def run_child(mode: str, cfg: dict, work: Path, libcosim: bool = False, env: dict | None = None) -> dict:
    """Run tests/fmu_isolated.py MODE in a child process (the only place FMU binaries are loaded); `env`: variables
    set in its environment."""
    cfg_path = work / f"{mode}.json"
    cfg_path.write_text(json.dumps(cfg))
    env = dict(os.environ, **(env or {}))
    if libcosim:  # a C host loading pythonfmu FMUs needs libpython's symbols global (docs/fmi.md)
        env["LD_PRELOAD"] = str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))
    done = subprocess.run([sys.executable, str(HERE / "fmu_isolated.py"), mode, str(cfg_path)], env=env,
                          capture_output=True, text=True, timeout=600)  # the FMUs load their compiled steps
    # from the cache without tracing (compiled.Recipe); a cold cache compiles them here (raybot_full's dynamics ~1 min)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)
