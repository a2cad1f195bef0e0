"""What an FMI tool sees in the FMUs of a shipped vehicle, in both builds (pythonfmu and native).

Every Real has a unit defined in UnitDefinitions with its SI base exponents, angles display in degrees,
parameters carry the min/max their rules imply; every output declares its dependencies (the dynamics:
none, its outputs are states; the hydro loads of a body: that body's state inputs); every FMU has a
DefaultExperiment with start, stop and step, documentation/index.html listing its ports, a model.png,
and passes `fmpy validate`. Both builds write the same modelDescription apart from the GUID, the
generation tool, the description and the capability flags. A pythonfmu FMU loaded by a Python without
raybot_fmu says what it needs (on stderr, and in the FMU log when logging is on).
"""

from __future__ import annotations

import html
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

import raybot_fmu
from fmu_common import build
from raybot_fmu.components import components_for, vehicle_file
from raybot_fmu.fmi.build import system_elements
from raybot_fmu.fmi.ports import rule_bounds, unit_exponents

VEHICLE = "raybot_tail"
BUILDS = ("pythonfmu", "native")
MODELS = ("TailbeatController", "TendonServoActuator", "HydrodynamicLoads", "RigidBodyDynamics")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """(build, model) -> (FMU path, its component), for the shipped tail-only RayBot."""
    found = {}
    for kind in BUILDS:
        path, ssp, specs = build(tmp_path_factory, VEHICLE, build=kind)
        assert [s.model for s in specs] == list(MODELS)
        for spec in specs:
            found[kind, spec.model] = ssp.parent / f"{spec.model}.fmu", spec.create(path)
    return found


def _root(fmu: Path) -> ET.Element:
    return ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))


CASES = [(b, m) for b in BUILDS for m in MODELS]


@pytest.mark.parametrize("kind,model", CASES)
def test_fmpy_validate_finds_no_problem(fmus, kind, model):
    assert validate_fmu(str(fmus[kind, model][0])) == []


@pytest.mark.parametrize("kind,model", CASES)
def test_every_real_has_a_unit_defined_with_its_base_exponents(fmus, kind, model):
    root = _root(fmus[kind, model][0])
    defined = {u.get("name"): u for u in root.find("UnitDefinitions")}
    reals = [v.find("Real") for v in root.find("ModelVariables")]
    assert reals and all(r is not None for r in reals)
    for real, port in zip(reals, fmus[kind, model][1].ports):
        unit = real.get("unit")
        assert unit == port.unit and unit in defined
        base = {k: int(v) for k, v in defined[unit].find("BaseUnit").attrib.items()}
        assert base == unit_exponents(unit)
    assert set(defined) == {r.get("unit") for r in reals}  # no unit defined that no variable uses


@pytest.mark.parametrize("kind,model", CASES)
def test_angles_display_in_degrees_and_rules_give_min_max(fmus, kind, model):
    root = _root(fmus[kind, model][0])
    for unit in root.find("UnitDefinitions"):
        display = unit.find("DisplayUnit")
        if unit.get("name").startswith("rad"):
            assert display.get("name") == unit.get("name").replace("rad", "deg", 1)
            assert float(display.get("factor")) == 180.0 / math.pi
        else:
            assert display is None
    for v, port in zip(root.find("ModelVariables"), fmus[kind, model][1].ports):
        real = v.find("Real")
        assert real.get("displayUnit") == (port.unit.replace("rad", "deg", 1) if port.unit.startswith("rad") else None)
        bounds = [None if real.get(k) is None else float(real.get(k)) for k in ("min", "max")]
        assert bounds == [port.min, port.max], port.name
        assert v.get("variability") == ("fixed" if port.causality == "parameter" else "continuous")


def test_parameter_rules_become_bounds(fmus):
    ports = {p.name: p for p in fmus["native", "RigidBodyDynamics"][1].ports}
    assert (ports["disc.mass"].min, ports["disc.mass"].max) == (0.0, None)  # "must be positive and finite"
    assert (ports["gravity"].min, ports["gravity"].max) == (None, None)  # "must be finite"
    actuator = {p.name: p for p in fmus["native", "TendonServoActuator"][1].ports}
    assert (actuator["servo.travel"].min, actuator["servo.travel"].max) == (0.0, math.pi)
    assert rule_bounds("must stay 0 (the vehicle file sets no current)") == (0.0, 0.0)
    assert rule_bounds("must be finite and >= 0 and <= 1.5") == (0.0, 1.5)
    assert rule_bounds("must give a symmetric M_A with M_RB + M_A positive definite") == (None, None)


@pytest.mark.parametrize("kind", BUILDS)
def test_outputs_declare_their_true_dependencies(fmus, kind):
    dynamics = _root(fmus[kind, "RigidBodyDynamics"][0])
    unknowns = dynamics.find("ModelStructure/Outputs")
    assert len(unknowns) > 0 and all(u.get("dependencies") == "" for u in unknowns)  # outputs are states
    hydro = _root(fmus[kind, "HydrodynamicLoads"][0])
    names = [v.get("name") for v in hydro.find("ModelVariables")]
    causality = [v.get("causality") for v in hydro.find("ModelVariables")]
    unknowns = hydro.find("ModelStructure/Outputs")
    assert [int(u.get("index")) - 1 for u in unknowns] == [i for i, c in enumerate(causality) if c == "output"]
    for u in unknowns:
        body = names[int(u.get("index")) - 1].split(".")[0]
        depends = {names[int(i) - 1] for i in u.get("dependencies").split()}
        assert all(causality[names.index(n)] == "input" for n in depends)
        name = names[int(u.get("index")) - 1]
        if ".F_" in name and not depends:  # identically 0: a lift (and reactive) force has no spanwise component
            continue
        assert {n.split(".")[0] for n in depends} == {body}  # a body's loads from its own state only
        velocity = {f"{body}.{x}[{k}]" for x in "vw" for k in (1, 2, 3)}
        if ".F_buoyancy[" in name:  # the water's push: from the pose alone
            assert not velocity & depends and f"{body}.r[3]" in depends
        elif ".F_" in name:  # one part (drag, lift, added mass, reactive thrust): on some of v, w
            assert velocity & depends, name
        else:
            assert velocity <= depends  # the total wrench: drag and lift need all of v, w


@pytest.mark.parametrize("kind,model", CASES)
def test_default_experiment_has_start_stop_and_step(fmus, kind, model):
    fmu, component = fmus[kind, model]
    experiment = _root(fmu).find("DefaultExperiment").attrib
    assert set(experiment) == {"startTime", "stopTime", "stepSize"}
    system_step = system_elements(vehicle_file(VEHICLE)[0], components_for(vehicle_file(VEHICLE)[1]))[1]
    step = component.internal_step if math.isfinite(component.internal_step) else system_step
    assert (float(experiment["startTime"]), float(experiment["stepSize"])) == (0.0, step)
    assert float(experiment["stopTime"]) > 0.0


@pytest.mark.parametrize("kind,model", CASES)
def test_documentation_and_icon_are_inside(fmus, kind, model):
    fmu, component = fmus[kind, model]
    with zipfile.ZipFile(fmu) as z:
        page, icon = z.read("documentation/index.html").decode(), z.read("model.png")
    assert icon.startswith(b"\x89PNG\r\n\x1a\n")
    assert f"<h1>{model}</h1>" in page and "What it needs to run" in page
    assert all(f"<td>{html.escape(p.unit)}</td><td>{html.escape(p.frame)}</td>" in page for p in component.ports)
    needs = {"pythonfmu": f"A host Python with raybot_fmu {raybot_fmu.__version__} installed (with numpy, scipy and casadi)",
             "native": "Nothing but the C library and libm"}
    assert needs[kind] in page
    description = _root(fmu).get("description")
    assert ("needs raybot_fmu" in description) == (kind == "pythonfmu")


@pytest.mark.parametrize("model", MODELS)
def test_both_builds_write_the_same_model_description(fmus, model):
    py, native = (_root(fmus[kind, model][0]) for kind in BUILDS)
    for section in ("UnitDefinitions", "LogCategories", "DefaultExperiment", "ModelVariables", "ModelStructure"):
        assert ET.tostring(py.find(section)) == ET.tostring(native.find(section)), section
    assert (py.get("guid"), native.get("guid")) != (None, None) and py.get("guid") != native.get("guid")
    flags = py.find("CoSimulation").attrib
    assert (flags["modelIdentifier"], flags["needsExecutionTool"], flags["canGetAndSetFMUstate"]) == \
        (model, "true", "true")


_WITHOUT_RAYBOT = """
import importlib.abc, json, sys
class Missing(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "raybot_fmu":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, Missing())
import fmpy
lines = []
try:
    fmpy.simulate_fmu(sys.argv[1], stop_time=0.01, debug_logging=True,
                      logger=lambda c, name, status, category, message: lines.append(message.decode()))
    print(json.dumps({"error": None, "log": lines}))
except Exception as error:
    print(json.dumps({"error": str(error), "log": lines}))
"""


def test_pythonfmu_fmu_without_raybot_fmu_on_the_host_says_what_it_needs(fmus, tmp_path):
    fmu = fmus["pythonfmu", "HydrodynamicLoads"][0]
    done = subprocess.run([sys.executable, "-c", _WITHOUT_RAYBOT, str(fmu)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    result = json.loads(done.stdout)
    need = (f"HydrodynamicLoads.fmu runs on the Python that loads it, which needs raybot_fmu {raybot_fmu.__version__} "
            "installed (with numpy, scipy and casadi); importing it failed: No module named 'raybot_fmu'")
    assert result["error"] == "Failed to instantiate model"
    assert need in done.stderr
    assert any(need in line for line in result["log"]), result["log"]
