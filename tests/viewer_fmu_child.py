"""Co-simulates a vehicle's SSP with and without Visualizer.fmu (pythonfmu build) with our master; while the
viewer's run goes, fetches its web page from the FMU's server. Prints JSON: the page's HTTP status and size, and
the first body's final position in both runs and its start (used by tests/test_viewer_fmu.py). FMUs are loaded here, never in
pytest (docs/fmi.md); the process ends with os._exit.
Usage: python viewer_fmu_child.py VEHICLE.toml PORT STOP_TIME
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import urllib.request
from pathlib import Path


def main() -> None:
    from raybot_fmu.components import components_for
    from raybot_fmu.fmi.build import ensure_system
    from raybot_fmu.fmi.master import simulate
    from raybot_fmu.fmi.ports import Port
    from raybot_fmu.fmi.ssp import Element, ssv_xml
    from raybot_fmu.vehicle import load_vehicle
    from raybot_fmu.viewer.fmu import VISUALIZER

    vehicle, port, stop_time = Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    spec = load_vehicle(str(vehicle))
    final = {}
    page = {}
    with tempfile.TemporaryDirectory() as tmp:
        ssv = Path(tmp) / "port.ssv"
        ssv.write_bytes(ssv_xml("port", [Element("visualizer", "", (Port("port", "parameter", "1", "-", "viewer port", port),))]))

        def observe(names, t, y):
            if not page and t > 0:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30) as response:
                    page.update(status=response.status, size=len(response.read()))

        for name, components in (("plain", components_for(spec)), ("viewer", components_for(spec) + [VISUALIZER])):
            ssp = ensure_system(vehicle, components, build="pythonfmu")
            result = simulate(ssp, stop_time, None, parameters=ssv if name == "viewer" else None,
                              observe=observe if name == "viewer" else None)
            final[name] = [float(result[f"dynamics.{spec.bodies[0].name}.r[{k}]"][-1]) for k in (1, 2, 3)]
            start = [float(result[f"dynamics.{spec.bodies[0].name}.r[{k}]"][0]) for k in (1, 2, 3)]
    print(json.dumps({"page": page, "final": final, "start": start}))


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)
