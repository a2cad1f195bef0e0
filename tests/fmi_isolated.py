"""Runs the toy FMUs in a child process and prints the results as JSON (used by test_fmi_fmus.py).

Loading pythonfmu 0.7.0 FMUs can corrupt the heap when the process exits (its library
destructor runs after Python finalization; measured ~1 exit in 10 with three instances), so the
tests never load FMU binaries in the pytest process: this script does, and ends with os._exit.
Usage: python fmi_isolated.py fmpy|libcosim CONFIG.json
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _fmu(path, name, log, md=None):
    """An initialized FMU2Slave of the FMU at path and its name -> value reference map (md: its model
    description when the caller has read it already)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = md or read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate(callbacks=log.callbacks, loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def run_fmpy(cfg: dict) -> dict:
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException
    from fmpy.ssp.simulation import simulate_ssp
    from raybot_fmu.fmi.master import CosimError, _Log, simulate

    out: dict = {"master": {}}
    for h in cfg["steps"]:
        r = simulate(cfg["ssp"], 2.0, h, order=["controller", "plant"])
        out["master"][str(h)] = {"t": r.time.tolist(), "x": r["plant.x"].tolist(), "wall": r.wall_time}
    r = simulate(cfg["ssp"], 2.0, 0.01, jacobi=True)
    out["jacobi"] = {"t": r.time.tolist(), "x": r["plant.x"].tolist()}
    r = simulate(cfg["variant"], 2.0, 0.01)
    out["variant"] = {"t": r.time.tolist(), "x": r["plant.x"].tolist()}
    r = simulate(cfg["ssp"], 2.0, 0.01, parameters=cfg["user_ssv"])
    out["user"] = {"t": r.time.tolist(), "x": r["plant.x"].tolist()}
    start = time.perf_counter()
    s = simulate_ssp(cfg["ssp"], stop_time=2.0, step_size=0.01)
    out["fmpy_ssp"] = {"t": s["time"].tolist(), "x": s["plant.x"].tolist(), "wall": time.perf_counter() - start}
    rows = {}
    for loop in ("c", "python"):  # the pythonfmu FMUs' Python steps called from the C loop and from Python
        r = simulate(cfg["ssp"], 2.0, 0.01, order=["controller", "plant"], output_interval=0.05, loop=loop)
        rows[loop] = {"t": r.time.tolist(), "values": r.values.tolist(), "loop": r.info["loop"]}
        try:
            simulate(cfg["ssp"], 2.0, 0.01, parameters=cfg["fault_ssv"], loop=loop)
            out["fault" if loop == "c" else "fault_python"] = None
        except CosimError as e:
            out["fault" if loop == "c" else "fault_python"] = {"message": str(e), "component": e.component,
                                                               "time": e.time, "status": e.status}
    out["loops"] = rows

    for name, path in cfg["fmus"].items():
        res = simulate_fmu(path, stop_time=1.0)
        out.setdefault("alone", {})[name] = bool(all(np.all(np.isfinite(res[n])) for n in res.dtype.names))

    log = _Log()
    plant, vr = _fmu(cfg["fmus"]["plant"], "plant", log)
    plant.setReal([vr["F"]], [float("nan")])
    try:
        plant.doStep(0.0, 0.01)
        out["nan"] = {"status": "ok"}
    except FMICallException as e:
        out["nan"] = {"status": e.status, "log": log.lines.get("plant", [])}
    plant.setReal([vr["F"]], [1.0])  # the instance stays usable after a Discard
    plant.doStep(0.0, 0.01)
    state = plant.getFMUstate()
    blob = plant.serializeFMUstate(state)
    plant.setReal([vr["F"]], [2.0])
    plant.doStep(0.01, 0.01)
    first = plant.getReal([vr["x"], vr["v"]])
    plant.setFMUstate(state)
    plant.setReal([vr["F"]], [2.0])
    plant.doStep(0.01, 0.01)
    again = plant.getReal([vr["x"], vr["v"]])
    plant.setFMUstate(plant.deSerializeFMUstate(blob))
    plant.setReal([vr["F"]], [2.0])
    plant.doStep(0.01, 0.01)
    out["rollback"] = {"first": first, "again": again, "deserialized": plant.getReal([vr["x"], vr["v"]])}

    ctrl, _ = _fmu(cfg["fmus"]["controller"], "controller", log)

    extra = [_fmu(cfg["fmus"]["plant"], f"plant{i}", log)[0] for i in range(3)]  # many instances, one module
    out["instances"] = len(extra)
    for f in [plant, ctrl, *extra]:
        f.terminate()
        f.freeInstance()
    return out


def run_libcosim(cfg: dict) -> dict:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    out = {}
    for key in ("ssp", "variant"):
        execution = CosimExecution.from_ssp_file(cfg[key], step_size=int(round(0.01 * 1e9)))
        observer = CosimObserver.create_time_series()
        execution.add_observer(observer)
        index = {i.name.decode(): i.index for i in execution.slave_infos()}["plant"]
        ref = {v.name.decode(): v.reference for v in execution.slave_variables(index)}["x"]
        observer.start_time_series(index, ref, CosimVariableType.REAL)
        start = time.perf_counter()
        execution.simulate_until(int(2e9))
        wall = time.perf_counter() - start
        times, _, values = observer.time_series_real_samples(index, ref, 0, 1000)
        out[key] = {"t": [t * 1e-9 for t in times], "x": list(values), "wall": wall}
    return out


if __name__ == "__main__":
    config = json.loads(Path(sys.argv[2]).read_text())
    result = {"fmpy": run_fmpy, "libcosim": run_libcosim}[sys.argv[1]](config)
    sys.stdout.write(json.dumps(result))
    sys.stdout.flush()
    os._exit(0)
