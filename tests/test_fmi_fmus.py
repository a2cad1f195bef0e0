"""The FMI layer end to end on the toy plant + PD controller (tests/fmi_toy.py).

FMUs are built once per module; all FMU binaries are loaded in two child processes
(tests/fmi_isolated.py: fmpy-based runs, and libcosim with LD_PRELOAD of libpython), whose
results the tests below check against each other and against the analytic closed loop.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from lxml import etree

import fmi_toy
from raybot_fmu.fmi.build import ensure_system
from raybot_fmu.fmi.component import ComponentSpec
from raybot_fmu.fmi.ssp import Element, read_ssp, ssv_xml, write_ssp

HERE = Path(__file__).parent
SCHEMA = Path(__import__("fmpy").__file__).parent / "ssp" / "schema"
SPECS = [ComponentSpec("controller", "ToyController", "fmi_toy:Controller"),
         ComponentSpec("plant", "ToyPlant", "fmi_toy:Plant")]
STEPS = (0.01, 0.005, 0.0025)


def _changed(elements, changes):
    """Elements whose parameter start values are replaced by changes {'element.port': value}."""
    return [replace(e, ports=tuple(replace(p, start=changes.get(f"{e.name}.{p.name}", p.start)) for p in e.ports))
            for e in elements]


def _run(mode: str, cfg_path: Path) -> dict:
    env = dict(os.environ)
    if mode == "libcosim":  # a C host loading pythonfmu FMUs needs libpython's symbols global
        env["LD_PRELOAD"] = str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))
    done = subprocess.run([sys.executable, str(HERE / "fmi_isolated.py"), mode, str(cfg_path)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    work = tmp_path_factory.mktemp("fmi_toy")
    vehicle = work / "toy.toml"
    vehicle.write_text(fmi_toy.TOY_VEHICLE)
    ssp = ensure_system(vehicle, SPECS, extra_files=[HERE / "fmi_toy.py"], stop_time=2.0, step_size=0.01,
                        cache_dir=work / "cache", build="pythonfmu")  # the toys have no step Functions
    fmus = {s.name: str(ssp.parent / f"{s.model}.fmu") for s in SPECS}
    elements = [Element(s.name, f"resources/{s.model}.fmu", s.create(vehicle).ports) for s in SPECS]
    variant = {"controller.target": 0.05, "plant.mass": 3.0}
    write_ssp(work / "variant.ssp", "variant", _changed(elements, variant), fmus, stop_time=2.0, step_size=0.01)
    (work / "user.ssv").write_bytes(ssv_xml("user", _changed(elements, {"controller.target": 0.05})))
    (work / "fault.ssv").write_bytes(ssv_xml("fault", _changed(elements, {"controller.fault_time": 0.5})))
    cfg = {"ssp": str(ssp), "variant": str(work / "variant.ssp"), "user_ssv": str(work / "user.ssv"),
           "fault_ssv": str(work / "fault.ssv"), "fmus": fmus, "steps": STEPS}
    (work / "cfg.json").write_text(json.dumps(cfg))
    return {"vehicle": vehicle, "ssp": ssp, "fmus": fmus, "work": work,
            "fmpy": _run("fmpy", work / "cfg.json"), "libcosim": _run("libcosim", work / "cfg.json")}


def _exact(text: str, t) -> np.ndarray:
    return fmi_toy.analytic(text, np.asarray(t))[:, 0]


VARIANT = fmi_toy.TOY_VEHICLE.replace("mass = 2.0", "mass = 3.0").replace("target = 0.02", "target = 0.05")
USER = fmi_toy.TOY_VEHICLE.replace("target = 0.02", "target = 0.05")


def test_each_fmu_validates_and_runs_alone(toy):
    for path in toy["fmus"].values():
        assert validate_fmu(path) == []  # what `fmpy validate` prints as "No problems found"
    assert toy["fmpy"]["alone"] == {"controller": True, "plant": True}


def test_ssd_and_ssv_valid_against_ssp_schema(toy):
    with zipfile.ZipFile(toy["ssp"]) as z:
        ssd, ssv = z.read("SystemStructure.ssd"), z.read("resources/toy.ssv")
    for data, xsd in ((ssd, "SystemStructureDescription.xsd"), (ssv, "SystemStructureParameterValues.xsd")):
        schema = etree.XMLSchema(etree.parse(str(SCHEMA / xsd)))
        assert schema.validate(etree.fromstring(data)), schema.error_log
    system = read_ssp(toy["ssp"])
    assert [c for c, _ in system.components] == ["controller", "plant"]
    wires = {(c.start_element, c.start_connector, c.end_element) for c in system.connections}
    assert wires == {("plant", "x", "controller"), ("plant", "v", "controller"), ("controller", "F", "plant")}
    assert system.parameters["plant.mass"] == 2.0 and system.stop_time == 2.0 and system.step_size == 0.01


def test_gauss_seidel_first_order_against_analytic(toy):
    errors = []
    for h in STEPS:
        run = toy["fmpy"]["master"][str(h)]
        errors.append(np.max(np.abs(np.array(run["x"]) - _exact(fmi_toy.TOY_VEHICLE, run["t"]))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.1), (errors, orders)  # measured 1.01, 1.01
    assert errors[0] < 0.2 * STEPS[0]  # measured 1.55e-3 m at H = 0.01 s (amplitude 0.08 m)


def test_three_masters_agree_with_analytic(toy):
    h = 0.01
    gs = toy["fmpy"]["master"][str(h)]
    jac, lc = toy["fmpy"]["jacobi"], toy["libcosim"]["ssp"]
    fm = toy["fmpy"]["fmpy_ssp"]
    # fmpy's simulate_ssp labels each row with the step's start time; its values are at t + H
    fm_t = np.array(fm["t"]) + h
    for t, x, tol in ((gs["t"], gs["x"], 0.2 * h), (jac["t"], jac["x"], 0.5 * h), (lc["t"], lc["x"], 0.5 * h),
                      (fm_t, fm["x"], 0.5 * h)):
        assert np.max(np.abs(np.array(x) - _exact(fmi_toy.TOY_VEHICLE, t))) < tol
    # libcosim's fixed-step algorithm is our Jacobi mode (initial exchange, step all, exchange):
    # same trajectory to rounding (measured 6e-17 m); Gauss-Seidel differs by O(H) (measured 2.8e-3 m)
    common = np.intersect1d(np.round(jac["t"], 9), np.round(lc["t"], 9))
    assert common.size >= 199
    ours = np.interp(common, jac["t"], jac["x"])
    theirs = np.interp(common, lc["t"], lc["x"])
    assert np.max(np.abs(ours - theirs)) < 1e-12


def test_parameter_bindings_applied_by_libcosim_and_our_master(toy):
    """variant.ssp binds target 0.05, mass 3.0 while its FMUs' start values stay 0.02, 2.0."""
    h = 0.01
    for run in (toy["fmpy"]["variant"], toy["libcosim"]["variant"]):
        assert np.max(np.abs(np.array(run["x"]) - _exact(VARIANT, run["t"]))) < 0.5 * h
        assert abs(run["x"][-1] - _exact(fmi_toy.TOY_VEHICLE, run["t"][-1:])[0]) > 0.005  # not the defaults
    user = toy["fmpy"]["user"]
    assert np.max(np.abs(np.array(user["x"]) - _exact(USER, user["t"]))) < 0.2 * h


def test_exception_in_step_is_discard_naming_component_time_and_log(toy):
    """From the C step loop (the FMU's Python step and its log line called from C); the Python loop says the same."""
    fault = toy["fmpy"]["fault"]
    assert fault is not None and fault["component"] == "controller" and fault["status"] == "discard"
    assert abs(fault["time"] - 0.5) < 1e-9
    assert "injected fault" in fault["message"] and "t = 0.5" in fault["message"]
    assert toy["fmpy"]["fault_python"] == fault


def test_c_loop_runs_pythonfmu_fmus_bitwise_as_the_python_loop(toy):
    c, python = toy["fmpy"]["loops"]["c"], toy["fmpy"]["loops"]["python"]
    assert (c["loop"], python["loop"]) == ("C", "Python") and len(c["t"]) == 41
    assert c["t"] == python["t"] and c["values"] == python["values"] and c["values"][-1] != c["values"][0]


def test_nan_input_gives_discard_naming_the_variable(toy):
    nan = toy["fmpy"]["nan"]
    assert nan["status"] == 2  # fmi2Discard, not fmi2Fatal (4)
    assert any("input 'F'" in line and "nan" in line for line in nan["log"]), nan["log"]


def test_fmu_state_rollback_repeats_step_exactly(toy):
    r = toy["fmpy"]["rollback"]
    assert r["first"] == r["again"] == r["deserialized"]
    assert r["first"] != [0.1, 0.0]


def test_many_instances_of_one_fmu_in_one_process(toy):
    assert toy["fmpy"]["instances"] == 3


def test_build_is_cached(toy):
    before = toy["ssp"].stat().st_mtime_ns
    again = ensure_system(toy["vehicle"], SPECS, extra_files=[HERE / "fmi_toy.py"], stop_time=2.0, step_size=0.01,
                          cache_dir=toy["work"] / "cache", build="pythonfmu")
    assert again == toy["ssp"] and again.stat().st_mtime_ns == before
    toy["vehicle"].write_text(fmi_toy.TOY_VEHICLE.replace("kp = 30.0", "kp = 31.0"))
    try:
        changed = ensure_system(toy["vehicle"], SPECS, extra_files=[HERE / "fmi_toy.py"], stop_time=2.0,
                                step_size=0.01, cache_dir=toy["work"] / "cache", build="pythonfmu")
        assert changed != toy["ssp"] and read_ssp(changed).parameters["controller.kp"] == 31.0
    finally:
        toy["vehicle"].write_text(fmi_toy.TOY_VEHICLE)
