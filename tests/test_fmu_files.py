"""The generated files of the FMU set: committed SSD/SSV under ssp/, docs/fmu-ports.md, the CLI.

The SSD and SSV of every shipped vehicle and the port tables are regenerated from the port
declarations and compared with the committed files (regenerate with `raybot-fmu docs ssp` and
`raybot-fmu docs ports --out docs`); they must be valid against the SSP 1.0 schemas
shipped with fmpy, connect every consumed signal with matching units, and carry the vehicle's values.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from fmpy import __file__ as fmpy_file
from lxml import etree

from fmu_common import TAIL_TEST, cli, tail_vehicle
from raybot_fmu.components import components_for, port_docs, ssp_documents, vehicle_file
from raybot_fmu.fmi.ssp import NS
from raybot_fmu.vehicle import vehicle_names

ROOT = Path(__file__).parents[1]
SCHEMA = Path(fmpy_file).parent / "ssp" / "schema"
SHIPPED = vehicle_names()


@pytest.mark.parametrize("name", SHIPPED)
def test_committed_ssd_and_ssv_match_the_generator(name):
    generated = ssp_documents(name)
    assert sorted(generated) == ["SystemStructure.ssd", f"{name}.ssv"]
    for member, data in generated.items():
        committed = ROOT / "ssp" / name / member
        assert committed.is_file() and committed.read_bytes() == data, \
            f"{committed} is out of date: run `raybot-fmu docs ssp`"


def test_no_stale_vehicle_folders_under_ssp():
    assert sorted(p.name for p in (ROOT / "ssp").iterdir() if p.is_dir()) == sorted(SHIPPED)


def test_port_docs_are_up_to_date():
    assert (ROOT / "docs" / "fmu-ports.md").read_text() == port_docs(SHIPPED), \
        "docs/fmu-ports.md is out of date: run `raybot-fmu docs ports --out docs`"


@pytest.mark.parametrize("vehicle", [*SHIPPED, str(TAIL_TEST)])
def test_ssd_and_ssv_are_schema_valid_and_connect_every_signal(vehicle):
    path, spec = vehicle_file(vehicle)
    docs = ssp_documents(vehicle)
    ssd, ssv = docs["SystemStructure.ssd"], docs[f"{path.stem}.ssv"]
    for data, xsd in ((ssd, "SystemStructureDescription.xsd"), (ssv, "SystemStructureParameterValues.xsd")):
        schema = etree.XMLSchema(etree.parse(str(SCHEMA / xsd)))
        assert schema.validate(etree.fromstring(data)), schema.error_log
    root = etree.fromstring(ssd)
    ns = {k: v for k, v in NS.items()}
    components = root.findall(".//ssd:Component", namespaces=ns)
    assert [c.get("name") for c in components] == [c.name for c in components_for(spec)]
    unit = {(c.get("name"), k.get("name")): k.find("ssc:Real", namespaces=ns).get("unit")
            for c in components for k in c.findall(".//ssd:Connector", namespaces=ns)}
    wires = root.findall(".//ssd:Connection", namespaces=ns)
    fed = set()
    for w in wires:
        start, end = (w.get("startElement"), w.get("startConnector")), (w.get("endElement"), w.get("endConnector"))
        assert unit[start] == unit[end], (start, end)
        fed.add(end)
    inputs = {(c.get("name"), k.get("name")) for c in components
              for k in c.findall(".//ssd:Connector[@kind='input']", namespaces=ns)}
    assert inputs == fed  # every listed input is connected (unconnected ones keep their start value)
    bodies = [b.name for b in spec.bodies]
    hydro_inputs = {n for e, n in fed if e == "hydro"}
    assert hydro_inputs == {f"{b}.{x}[{k}]" for b in bodies for x, n in (("r", 3), ("q", 4), ("v", 3), ("w", 3))
                            for k in range(1, n + 1)}
    assert {n for e, n in fed if e == "dynamics"} >= {f"{b}.{x}[{k}]" for b in bodies for x in "FM" for k in (1, 2, 3)}
    if spec.actuator is not None:
        assert {("actuator", f"{j}.tau") for j in spec.actuator.joints} <= {(w.get("startElement"),
                                                                             w.get("startConnector")) for w in wires}
    values = {p.get("name"): float(p.find("ssv:Real", namespaces=ns).get("value"))
              for p in etree.fromstring(ssv).findall(".//ssv:Parameter", namespaces=ns)}
    for b in spec.bodies:
        assert values[f"dynamics.{b.name}.mass"] == b.mass
        assert values[f"dynamics.{b.name}.I[2,2]"] == b.inertia[1, 1]
    assert values["dynamics.time_step"] == spec.solver.time_step
    experiment = root.find("ssd:DefaultExperiment", namespaces=ns)
    assert float(experiment.get("stopTime")) == 10.0
    algorithm = root.find(".//osp:FixedStepAlgorithm", namespaces=ns)
    assert float(algorithm.get("baseStepSize")) == spec.solver.time_step
    assert algorithm.get("numWorkerThreads") == "0"  # libcosim steps the components in its calling thread


@pytest.mark.parametrize("args,message", [
    (("build", "no_such_vehicle", "--out", "x"), "no_such_vehicle"),
    (("simulate", "missing.ssp"), "missing.ssp: no such file"),
    (("simulate", "pendulum", "--stop-time", "0.1", "--step-size", "-1"),
     "argument --step-size: must be positive, got '-1'"),
    (("simulate", "pendulum", "--stop-time", "0.01", "--order", "dynamics,controller"), "Gauss-Seidel order"),
    (("simulate", "pendulum", "--stop-time", "0.01", "--out", "/nonexistent_dir/x.csv"),
     "the folder '/nonexistent_dir' of '/nonexistent_dir/x.csv' does not exist"),
], ids=["unknown vehicle", "missing ssp", "negative step", "bad order", "unwritable out"])
def test_cli_user_mistakes_are_one_line_and_exit_2(tmp_path_factory, args, message):
    done = cli(*args, cache=tmp_path_factory.getbasetemp() / "fmu_cache")
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("raybot-fmu: error:") and message in lines[0], done.stderr


def test_cli_build_and_simulate(tmp_path_factory, tmp_path):
    cache = tmp_path_factory.getbasetemp() / "fmu_cache"
    vehicle = tail_vehicle()
    done = cli("build", vehicle, "--out", str(tmp_path / "out"), cache=cache)
    assert done.returncode == 0, done.stderr
    _, spec = vehicle_file(vehicle)
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == sorted([f"{c.model}.fmu" for c in components_for(spec)] + [f"{spec.name}.ssp"])
    out = tmp_path / "results" / "simulate.csv"
    done = cli("simulate", str(tmp_path / "out" / f"{spec.name}.ssp"), "--stop-time", "0.04", "--step-size",
                str(2 * spec.solver.time_step), "--output-interval", str(4 * spec.solver.time_step),
                "--out", str(out.parent), "--no-progress", cache=cache)
    assert done.returncode == 0, done.stderr
    assert "real-time factor" in done.stdout
    with open(out) as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "time" and f"dynamics.{spec.root}.r[1]" in rows[0] and "controller.servo_command" in rows[0]
    times = np.array([float(r[0]) for r in rows[1:]])
    np.testing.assert_allclose(times, np.arange(0.0, 0.04 + 1e-12, 4 * spec.solver.time_step), atol=1e-12)
