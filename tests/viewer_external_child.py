"""Runs a vehicle's SSP without and with Visualizer.fmu in an external master, fmpy's `simulate_ssp` or libcosim
(libcosimpy, its file observer writing one CSV per component into OUT/plain and OUT/viewer), the Visualizer on
PORT; while the viewer's run goes, a thread fetches the viewer's page. Prints JSON: the page's HTTP status and
size, and (fmpy) each run's `dynamics.<first body>.r[1..3]` series. FMUs are loaded here, never in pytest; a
C host (libcosim) loading the pythonfmu Visualizer needs LD_PRELOAD of libpython (docs/fmi.md); ends with os._exit.
Usage: python viewer_external_child.py fmpy|libcosim PLAIN.ssp VIEWER.ssp PORT STOP_TIME STEP OUT BODY
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
import urllib.request
from pathlib import Path


def fetch_page(port: int, page: dict, done: threading.Event) -> None:
    """Poll http://127.0.0.1:PORT/ until it answers (or `done`): page = {status, size}."""
    while not done.is_set():
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as response:
                page.update(status=response.status, size=len(response.read()))
                return
        except OSError:
            time.sleep(0.02)


def run_fmpy(plain: str, viewer: str, port: int, stop: float, step: float, out: Path, body: str) -> dict:
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    from raybot_fmu.fmi.ports import Port
    from raybot_fmu.fmi.ssp import Element, ssv_xml

    ssv = out / "port.ssv"  # fmpy applies no .ssv of the SSP, only this parameter set
    ssv.write_bytes(ssv_xml("port", [Element("visualizer", "", (Port("port", "parameter", "1", "-", "port", port),))]))
    series = {}
    for name, ssp, parameters in (("plain", plain, None), ("viewer", viewer, read_ssv(str(ssv)))):
        result = simulate_ssp(ssp, stop_time=stop, step_size=step, parameter_set=parameters)
        series[name] = {k: result[f"dynamics.{body}.r[{k}]"].tolist() for k in (1, 2, 3)}
    return {"series": series}


def run_libcosim(plain: str, viewer: str, port: int, stop: float, step: float, out: Path, body: str) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    for name, ssp in (("plain", plain), ("viewer", viewer)):
        (out / name).mkdir()
        execution = CosimExecution.from_ssp_file(ssp, step_size=int(round(step * 1e9)))
        observer = CosimObserver.create_to_dir(str(out / name))
        execution.add_observer(observer)
        if name == "viewer":
            index = execution.slave_index_from_instance_name("visualizer")
            ref = {v.name.decode(): v.reference for v in execution.slave_variables(index)}["port"]
            execution.real_initial_value(index, ref, float(port))
        execution.simulate_until(int(round(stop * 1e9)))
        del execution, observer  # destroying them flushes and closes the observer's files
    return {}


def main() -> dict:
    master, plain, viewer, port, stop, step, out, body = sys.argv[1:9]
    page, done = {}, threading.Event()
    poller = threading.Thread(target=fetch_page, args=(int(port), page, done), daemon=True)
    poller.start()
    run = {"fmpy": run_fmpy, "libcosim": run_libcosim}[master]
    result = run(plain, viewer, int(port), float(stop), float(step), Path(out), body)
    done.set()
    return {"page": page, **result}


if __name__ == "__main__":
    print(json.dumps(main()))
    sys.stdout.flush()
    os._exit(0)
