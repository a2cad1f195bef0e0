"""The native FMUs of raybot_tail run anywhere and end cleanly.

- Every binary needs only libc, libm and the loader (ldd).
- In a fresh venv holding only fmpy (pip pulls in fmpy's own dependencies, numpy among them; no
  raybot_fmu, no casadi, no scipy) `fmpy simulate` of each FMU and `simulate_ssp` of the SSP succeed and
  exit normally, with no os._exit; benchmarks/exit_aborts.py counts the aborts of 5 such simulate_ssp
  runs in fresh processes (0 expected).
- benchmarks/fmu_c_host.c (dlopen, step, free, dlclose, return from main) runs each FMU with no
  LD_PRELOAD and exits 0.
- libcosim runs the native SSP in-process (no LD_PRELOAD) and agrees with our master in Jacobi mode
  (the same exchange) to round-off.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from fmu_common import build, run_child
from raybot_fmu.components import vehicle_file
from raybot_fmu.fmi.native.builder import fmi_headers
from raybot_fmu.fmi.ssp import read_ssp
from raybot_fmu.system import compile_system

ROOT = Path(__file__).parents[1]
VEHICLE = "raybot_tail"
LOADER_AND_LIBC = {"linux-vdso.so.1", "libc.so.6", "libm.so.6", "/lib64/ld-linux-x86-64.so.2"}


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    """(ssp, {model: (fmu path, unzipped folder)}) of the native build of raybot_tail."""
    _, ssp, specs = build(tmp_path_factory, VEHICLE, build="native")
    root = tmp_path_factory.mktemp("native_fmus")
    fmus = {s.model: (ssp.parent / f"{s.model}.fmu", Path(extract(str(ssp.parent / f"{s.model}.fmu"),
                                                                  str(root / s.model)))) for s in specs}
    return ssp, fmus


@pytest.fixture(scope="module")
def fmpy_python(fmpy_venv):
    """The python of the session's fmpy-only venv (conftest.fmpy_venv), checked: no raybot_fmu, casadi or scipy;
    numpy comes with fmpy."""
    python = str(fmpy_venv / "python")
    found = subprocess.run([python, "-c", "import importlib.util as u; print(*(u.find_spec(m) is not None "
                            "for m in ('raybot_fmu', 'casadi', 'scipy', 'numpy')))"],
                           capture_output=True, text=True, check=True).stdout.split()
    assert found == ["False", "False", "False", "True"]  # numpy comes with fmpy
    return python


def test_every_binary_needs_only_libc_libm_and_the_loader(native):
    for model, (_, unzipped) in native[1].items():
        so = unzipped / "binaries" / "linux64" / f"{model}.so"
        lines = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout.splitlines()
        libraries = {line.split()[0] for line in lines if line.strip()}
        assert libraries <= LOADER_AND_LIBC and "libc.so.6" in libraries, (model, libraries)


def test_fmpy_alone_simulates_each_fmu_in_a_fresh_venv(native, fmpy_python, tmp_path):
    for model, (fmu, _) in native[1].items():
        out = tmp_path / f"{model}.csv"
        done = subprocess.run([fmpy_python, "-m", "fmpy", "simulate", str(fmu), "--stop-time", "0.1",
                               "--output-file", str(out)], capture_output=True, text=True, cwd=tmp_path)
        assert done.returncode == 0, (model, done.stderr[-2000:])
        rows = out.read_text().strip().splitlines()
        assert len(rows) >= 3 and np.all(np.isfinite(np.array(rows[-1].split(","), dtype=float))), model


def test_fmpy_alone_runs_the_native_ssp_in_fresh_processes_without_aborts(native, fmpy_python):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from exit_aborts import count_aborts
    finally:
        sys.path.pop(0)
    result = count_aborts(native[0], runs=5, python=fmpy_python, stop_time=0.1, ssp_only=True)
    assert result["simulate_ssp"]["aborts"] == 0, result


def test_c_host_runs_each_fmu_without_preload_and_returns_from_main(native, tmp_path):
    host = tmp_path / "fmu_c_host"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-o", str(host),
                    str(ROOT / "benchmarks" / "fmu_c_host.c"), f"-I{fmi_headers()}", "-ldl"], check=True)
    for model, (fmu, unzipped) in native[1].items():
        md = read_model_description(str(fmu))
        output = next(v for v in md.modelVariables if v.causality == "output")
        h = md.defaultExperiment.stepSize if md.defaultExperiment and md.defaultExperiment.stepSize else 1e-3
        done = subprocess.run([str(host), str(unzipped / "binaries" / "linux64" / f"{model}.so"), md.guid,
                               (unzipped / "resources").as_uri(), str(output.valueReference), "100", str(h)],
                              capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"})
        assert done.returncode == 0, (model, done.stdout, done.stderr)
        value = float(done.stdout.strip().splitlines()[-1].split("value ")[1])
        assert np.isfinite(value), (model, done.stdout)


def test_libcosim_runs_the_native_ssp_with_its_own_algorithm_and_agrees_with_our_jacobi_master(native, tmp_path):
    """libcosim with the SSD's osp:FixedStepAlgorithm (its step and numWorkerThreads 0: stepped in one thread)."""
    pytest.importorskip("libcosimpy")
    model = compile_system(vehicle_file(VEHICLE)[1])
    names = ([f"dynamics.{b}.r[{k}]" for b in model.body.body_names for k in (1, 2, 3)]
             + [f"dynamics.{c}.angle" for c in model.body.coordinate_names] + ["actuator.servo_angle"])
    h, stop = model.body.time_step, 0.5
    assert read_ssp(native[0]).step_size == h
    cfg = {"ssp": str(native[0]), "names": names, "steps": [h], "step": h, "stop_time": stop, "jacobi": True,
           "ssd_algorithm": True}
    lc, ours = run_child("libcosim", cfg, tmp_path), run_child("series", cfg, tmp_path)  # no LD_PRELOAD
    n = min(len(lc["t"]), len(ours["t"]))  # libcosim's time series holds the samples before stop_time
    assert n >= round(stop / h)
    np.testing.assert_allclose(lc["t"][:n], ours["t"][:n], rtol=0, atol=1e-9)
    diff = max(np.max(np.abs(np.array(lc[k][:n]) - np.array(ours[k][:n]))) for k in names)
    print(f"\nlibcosim vs our Jacobi master, native {VEHICLE}, {stop} s: max difference {diff:.3g}")
    assert diff < 1e-12
    assert np.ptp(ours["actuator.servo_angle"]) > 0.1  # rad: the servo moved, the comparison is not of a rest state
