"""Runs the RayBot FMUs in a child process and prints JSON (used by tests/test_fmu_*.py).

FMU binaries are never loaded in the pytest process (pythonfmu 0.7.0 can abort at process exit,
see docs/fmi.md); this script loads them and ends with os._exit.
Usage: python fmu_isolated.py MODE CONFIG.json, MODE one of contract, cosim, series, loops, no_compiler,
libcosim.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _instance(path: str, name: str, log):
    from fmpy import read_model_description

    from fmi_isolated import _fmu  # the toy tests' instantiation (this script's folder is on sys.path)
    md = read_model_description(path)
    fmu, vr = _fmu(path, name, log, md)
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    step = md.defaultExperiment.stepSize if md.defaultExperiment and md.defaultExperiment.stepSize else 1e-3
    return fmu, vr, inputs, outputs, float(step)


def _zero_input_run(path: str, name: str, log, steps: int = 5) -> list[float]:
    """Outputs after `steps` internal steps from all-zero inputs (set before the first step)."""
    fmu, _, inputs, outputs, h = _instance(path, name, log)
    if inputs:
        fmu.setReal(inputs, [0.0] * len(inputs))
    for k in range(steps):
        fmu.doStep(k * h, h)
    values = fmu.getReal(outputs)
    fmu.terminate()
    fmu.freeInstance()
    return values


def run_contract(cfg: dict) -> dict:
    """Per FMU: outputs of two zero-input runs, and whether `fmpy simulate` alone gives finite outputs."""
    from fmpy import simulate_fmu
    from raybot_fmu.fmi.master import _Log
    log, out = _Log(), {}
    for key, path in cfg["fmus"].items():
        first = _zero_input_run(path, f"{key}_a", log)
        second = _zero_input_run(path, f"{key}_b", log)
        alone = simulate_fmu(path, stop_time=cfg["alone_stop_time"])
        out[key] = {"first": first, "second": second,
                    "alone_finite": bool(all(np.all(np.isfinite(alone[n])) for n in alone.dtype.names)),
                    "alone_rows": int(len(alone)), "log": log.lines.get(f"{key}_a", [])}
    return out


def _series(result, names):
    return {"t": result.time.tolist(), **{n: result[n].tolist() for n in names}}


def run_cosim(cfg: dict) -> dict:
    from fmpy.fmi1 import FMICallException
    from fmpy.ssp.simulation import simulate_ssp
    from raybot_fmu.fmi.master import CosimError, _Log, simulate

    names, out = cfg["names"], {"gauss_seidel": {}}
    for h in cfg["steps"]:
        r = simulate(cfg["ssp"], cfg["stop_time"], h)
        out["gauss_seidel"][str(h)] = {**_series(r, names), "wall": r.wall_time}
    r = simulate(cfg["ssp"], cfg["swim_time"], cfg["steps"][0], jacobi=True)
    out["jacobi"] = {**_series(r, names), "wall": r.wall_time}
    start = time.perf_counter()
    s = simulate_ssp(cfg["ssp"], stop_time=cfg["swim_time"], step_size=cfg["steps"][0])
    out["fmpy_ssp"] = {"t": s["time"].tolist(), **{n: s[n].tolist() for n in names},
                       "wall": time.perf_counter() - start}
    try:
        simulate(cfg["ssp"], cfg["stop_time"], cfg["steps"][0], parameters=cfg["bad_ssv"])
        out["bad"] = None
    except CosimError as e:
        out["bad"] = {"message": str(e), "component": e.component, "time": e.time, "status": e.status}

    log = _Log()
    fmu, vr, inputs, outputs, h = _instance(cfg["dynamics_fmu"], "dynamics", log)
    nan_input = cfg["nan_input"]
    fmu.setReal([vr[nan_input]], [float("nan")])
    try:
        fmu.doStep(0.0, h)
        out["nan"] = {"status": "ok"}
    except FMICallException as e:
        out["nan"] = {"status": e.status, "log": log.lines.get("dynamics", [])}
    fmu.setReal([vr[nan_input]], [0.5])  # the instance stays usable after a Discard
    fmu.doStep(0.0, h)
    before = fmu.getReal(outputs)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    repeats = []
    for restore in (None, lambda: fmu.setFMUstate(state), lambda: fmu.setFMUstate(fmu.deSerializeFMUstate(blob))):
        if restore is not None:
            restore()
        fmu.setReal([vr[nan_input]], [1.5])
        for k in range(3):
            fmu.doStep((1 + k) * h, h)
        repeats.append(fmu.getReal(outputs))
    out["rollback"] = {"before": before, "repeats": repeats}
    fmu.terminate()
    fmu.freeInstance()
    return out


def run_series(cfg: dict) -> dict:
    """Our master, Gauss-Seidel (Jacobi when cfg["jacobi"]), one run (with the optional parameter set
    cfg["parameters"]): the named outputs."""
    from raybot_fmu.fmi.master import simulate
    return _series(simulate(cfg["ssp"], cfg["stop_time"], cfg["step"], parameters=cfg.get("parameters"),
                            jacobi=cfg.get("jacobi", False)), cfg["names"])


def run_loops(cfg: dict) -> dict:
    """Our master's runs cfg["runs"] (keyword arguments of simulate; "inputs": {name: [[t_from, value], ...]}
    piecewise constant; "observe": true records every observed y) each with loop="c" and loop="python": per run
    and loop its times, values, observed arrays and info["loop"], or its CosimError's text."""
    from raybot_fmu.fmi.master import CosimError, simulate

    def schedule(table: dict):
        def inputs(t: float) -> dict[str, float]:
            return {k: next(value for start, value in reversed(rows) if t >= start) for k, rows in table.items()}
        return inputs

    out = []
    for run in cfg["runs"]:
        both = {}
        for loop in ("c", "python"):
            options, seen = dict(run), []
            if "inputs" in options:
                options["inputs"] = schedule(options["inputs"])
            if options.pop("observe", False):
                options["observe"] = lambda names, t, y: seen.append([t, *y.tolist()])
            try:
                r = simulate(cfg["ssp"], progress=False, loop=loop, **options)
                both[loop] = {"t": r.time.tolist(), "values": r.values.tolist(), "observed": seen,
                              "loop": r.info["loop"]}
            except CosimError as error:
                both[loop] = {"error": str(error), "component": error.component, "call": error.call}
        out.append(both)
    return out


def run_no_compiler(cfg: dict) -> dict:
    """Our master's run of cfg["ssp"] in a process whose environment names no C compiler: Result.info."""
    from raybot_fmu.fmi.master import simulate
    r = simulate(cfg["ssp"], cfg["stop_time"], progress=False)
    return {"loop": r.info["loop"], "note": r.info["loop_note"], "rows": len(r.time)}


def run_libcosim(cfg: dict) -> dict:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    h = cfg["steps"][0]
    if cfg.get("ssd_algorithm"):  # the SSD's osp:FixedStepAlgorithm: its step (h) and its numWorkerThreads
        execution = CosimExecution.from_ssp_file(cfg["ssp"])
    else:
        execution = CosimExecution.from_ssp_file(cfg["ssp"], step_size=int(round(h * 1e9)))
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    index = {i.name.decode(): i.index for i in execution.slave_infos()}
    refs = {}
    for name in cfg["names"]:
        component, _, variable = name.partition(".")
        ref = {v.name.decode(): v.reference for v in execution.slave_variables(index[component])}[variable]
        observer.start_time_series(index[component], ref, CosimVariableType.REAL)
        refs[name] = (index[component], ref)
    start = time.perf_counter()
    execution.simulate_until(int(round(cfg["stop_time"] * 1e9)))
    out = {"wall": time.perf_counter() - start}
    n = int(round(cfg["stop_time"] / h)) + 2
    for name, (i, ref) in refs.items():
        times, _, values = observer.time_series_real_samples(i, ref, 0, n)
        out["t"], out[name] = [t * 1e-9 for t in times], list(values)
    return out


if __name__ == "__main__":
    config = json.loads(Path(sys.argv[2]).read_text())
    result = {"contract": run_contract, "cosim": run_cosim, "series": run_series, "loops": run_loops,
              "no_compiler": run_no_compiler, "libcosim": run_libcosim}[sys.argv[1]](config)
    sys.stdout.write(json.dumps(result))
    sys.stdout.flush()
    os._exit(0)
