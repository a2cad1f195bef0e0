"""The native FMU runtime and builder (fmi/native/) on the toy step-Function components of native_toy.py.

Each FMU is driven through fmpy's low-level FMU2Slave calls with the log captured, so every test sees the
exact FMI status and the log line of a refused call. Oscillator value references: mass 0, stiffness 1,
damping 2, position 3, time_step 4, F 5, x 6, v 7.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import struct
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import casadi
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2FMUstate, fmi2Real, fmi2ValueReference)
from fmpy import calloc, free
from fmpy.validation import validate_fmu

import native_toy
from raybot_fmu.compiled import CompilerError, StepFunctions
from raybot_fmu.fmi.ports import Port
from raybot_fmu.fmi.native import build_native_fmu
from raybot_fmu.fmi.native.builder import fmi_headers

HERE = Path(__file__).parent
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
MASS, POSITION, F, X, V = 0, 3, 5, 6, 7
H = 0.01


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The toy FMUs, built once into a fresh cache: name -> (component, path, unzipped folder)."""
    root = tmp_path_factory.mktemp("native")
    lines = []
    out = {}
    for name, component, text in (("Oscillator", native_toy.oscillator(), "A damped oscillator m x'' = -k x - d x' + F"),
                                  ("CubeRoot", native_toy.cube_root(), "y = u^(1/3) by four Newton steps"),
                                  ("Oscillator2", native_toy.oscillator(position=0.2), "The oscillator from x = 0.2")):
        path = build_native_fmu(component, name, root / "fmus", text, cache_dir=root / "cache", echo=lines.append)
        out[name] = (component, path, extract(str(path), str(root / name)))
    out["lines"] = lines
    out["root"] = root
    return out


class Host:
    """One instance of a native FMU through fmpy's FMU2Slave; `messages` holds (status, category, text)."""

    def __init__(self, built, name="Oscillator", logging_on=False):
        _, path, unzipped = built[name]
        self.md = read_model_description(str(path))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped, modelIdentifier=name, instanceName="toy")
        self.messages = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.logging_on = logging_on

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def instantiate(self):
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=self.logging_on)
        return self

    def call(self, function, *args) -> int:
        """The status of fmi2<function>(component, *args)."""
        try:
            return getattr(self.slave, f"fmi2{function}")(self.slave.component, *args)
        except FMICallException as error:
            return error.status

    def set_real(self, vrs, values) -> int:
        return self.call("SetReal", (fmi2ValueReference * len(vrs))(*vrs), len(vrs), (fmi2Real * len(vrs))(*values))

    def get_real(self, vrs) -> list[float]:
        return self.slave.getReal(vrs)

    def step(self, t, h=H) -> int:
        return self.call("DoStep", t, h, 1)

    def start(self, force=3.0, **parameters):
        """Instantiate and initialize with F = force (and parameters by value reference name)."""
        self.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        names = [v.name for v in self.md.modelVariables]
        for key, value in parameters.items():
            self.slave.setReal([names.index(key)], [value])
        self.slave.setReal([F], [force])
        self.slave.exitInitializationMode()
        return self

    def last(self) -> str:
        return self.messages[-1][2] if self.messages else ""

    def free(self):
        self.slave.freeInstance()


def run_steps(host, n, t=0.0, h=H):
    for _ in range(n):
        assert host.step(t, h) == OK, host.last()
        t += h
    return t


# --- the build ---------------------------------------------------------------------------------------

def test_build_names_the_compiler_and_contents(built):
    assert all("compiled with" in line and line.split()[-2].replace(".", "").isdigit() for line in built["lines"])
    names = set(zipfile.ZipFile(built["Oscillator"][1]).namelist())
    assert names == {"modelDescription.xml", "binaries/linux64/Oscillator.so", "sources/Oscillator.c",
                     "sources/fmi2_runtime.c", "sources/native_model.h", "documentation/index.html", "model.png"}


def test_build_is_cached_by_content(built, tmp_path):
    lines = []
    again = build_native_fmu(native_toy.oscillator(), "Oscillator", tmp_path, "A damped oscillator m x'' = -k x - d x' + F",
                             cache_dir=built["root"] / "cache", echo=lines.append)
    assert lines[0].startswith("Oscillator.fmu: from the cache (compiled with")
    assert again.read_bytes() == built["Oscillator"][1].read_bytes()
    other = build_native_fmu(native_toy.oscillator(mass=3.0), "Oscillator", tmp_path / "b", "A damped oscillator",
                             cache_dir=built["root"] / "cache", echo=lines.append)
    assert "compiled with" in lines[1] and "cache" not in lines[1]
    assert read_model_description(str(other)).guid != read_model_description(str(again)).guid


def test_build_without_compiler_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-anywhere")
    with pytest.raises(CompilerError, match="Oscillator: no C compiler found"):
        build_native_fmu(native_toy.oscillator(), "Oscillator", tmp_path, "x", cache_dir=tmp_path / "cache")


def test_functions_that_do_not_fit_the_ports_are_refused(tmp_path):
    toy = native_toy.oscillator()
    short = native_toy.ToyComponent(toy.ports[1:], toy.functions)
    with pytest.raises(ValueError, match="4 parameter ports but the step functions take 5 p values"):
        build_native_fmu(short, "Oscillator", tmp_path, "x", cache_dir=tmp_path / "cache")


def test_sparse_and_matrix_shaped_functions_are_passed_as_dense_columns(tmp_path):
    """x' = u as a 1x2 row state; status a structural zero (sparse): the FMU still integrates exactly."""
    p, x, u, c, h = (casadi.SX.sym(n, *s) for n, s in (("p", (1,)), ("x", (1, 2)), ("u", (1,)), ("c", (1,)), ("h", (1,))))
    configure = casadi.Function("ramp_configure", [p], [casadi.horzcat(p, 0), casadi.vertcat(p, 0), p, 0.25,
                                                        casadi.SX(2, 1)])
    step = casadi.Function("ramp_step", [x, u, c, h], [x + casadi.horzcat(u, 1) * h, x.T + casadi.vertcat(u, 1) * h,
                                                       casadi.SX(2, 1)])
    ports = (Port("x0", "parameter", "m", "-", "start", 1.0),
             Port("u", "input", "m/s", "-", "rate"),
             Port("y[1]", "output", "m", "-", "ramp", 1.0), Port("y[2]", "output", "m", "-", "time"))
    fmu = build_native_fmu(native_toy.ToyComponent(ports, StepFunctions(configure, step)), "Ramp", tmp_path,
                           "ramps", cache_dir=tmp_path / "cache", echo=lambda line: None)
    result = simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.5, start_values={"u": 2.0})
    assert result["y[1]"].tolist() == [1.0, 2.0, 3.0] and result["y[2]"].tolist() == [0.0, 0.5, 1.0]


def test_cross_compiled_win64_and_darwin64_binaries_are_in_the_fmu(tmp_path):
    """Built with ziglang's zig cc when it is installed; not run here (no Windows or macOS)."""
    pytest.importorskip("ziglang")
    lines = []
    fmu = build_native_fmu(native_toy.oscillator(), "Oscillator", tmp_path, "x", cross=True, cache_dir=tmp_path / "cache",
                           echo=lines.append)
    assert "; win64, darwin64 cross-compiled with" in lines[0]
    z = zipfile.ZipFile(fmu)
    assert {n for n in z.namelist() if n.startswith("binaries/")} == {
        "binaries/linux64/Oscillator.so", "binaries/win64/Oscillator.dll", "binaries/darwin64/Oscillator.dylib"}
    dll = z.read("binaries/win64/Oscillator.dll")
    pe = struct.unpack_from("<I", dll, 0x3C)[0]
    assert dll[:2] == b"MZ" and dll[pe:pe + 4] == b"PE\0\0" and struct.unpack_from("<H", dll, pe + 4)[0] == 0x8664
    dylib = z.read("binaries/darwin64/Oscillator.dylib")
    assert struct.unpack_from("<II", dylib) == (0xFEEDFACF, 0x01000007)  # 64-bit Mach-O, x86_64
    assert all(name in dll and name in dylib for name in (b"fmi2Instantiate", b"fmi2DoStep", b"fmi2GetFMUstate"))
    assert validate_fmu(str(fmu)) == []


def test_fmpy_validates_the_fmus(built):
    for name in ("Oscillator", "CubeRoot"):
        assert validate_fmu(str(built[name][1])) == []


def test_binary_needs_only_libc_and_libm_and_exports_only_fmi2(built):
    so = Path(built["Oscillator"][2]) / "binaries" / "linux64" / "Oscillator.so"
    needed = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout.split("\n")
    libraries = {line.split()[0] for line in needed if line.strip()}
    assert libraries <= {"linux-vdso.so.1", "libc.so.6", "libm.so.6", "/lib64/ld-linux-x86-64.so.2"}
    assert {"libc.so.6", "libm.so.6"} <= libraries
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in symbols.splitlines()}
    assert exported and all(s.startswith("fmi2") for s in exported), exported
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate"} <= exported


def test_sources_compile_warning_free(built, tmp_path):
    sources = Path(built["Oscillator"][2]) / "sources"
    done = subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fPIC", "-shared",
                           f"-I{sources}", f"-I{fmi_headers()}", "-o", str(tmp_path / "o.so"),
                           str(sources / "Oscillator.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_fmpy_rebuilds_the_binary_from_sources(built, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (fmpy's build_platform_binary needs it)")
    from fmpy.build import build_platform_binary
    unzipped = tmp_path / "fmu"
    shutil.copytree(built["Oscillator"][2], unzipped)
    so = unzipped / "binaries" / "linux64" / "Oscillator.so"
    so.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    assert so.is_file()
    rebuilt = simulate_fmu(str(unzipped), stop_time=0.5, output_interval=H, start_values={"F": 3.0})
    original = simulate_fmu(str(built["Oscillator"][1]), stop_time=0.5, output_interval=H, start_values={"F": 3.0})
    assert np.array_equal(rebuilt["x"], original["x"]) and np.array_equal(rebuilt["v"], original["v"])


def test_c_host_drives_every_entry_point_cleanly_and_returns_from_main(built, tmp_path):
    """tests/native_host.c: refused calls, FMU states, serialization, discard, reset; under valgrind if installed."""
    host = tmp_path / "native_host"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-o", str(host), str(HERE / "native_host.c"),
                    f"-I{fmi_headers()}", "-ldl", "-lm"], check=True)
    so = Path(built["Oscillator"][2]) / "binaries" / "linux64" / "Oscillator.so"
    command = [str(host), str(so), read_model_description(str(built["Oscillator"][1])).guid]
    if shutil.which("valgrind"):
        command = ["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                   "-q", *command]
    done = subprocess.run(command, capture_output=True, text=True)
    assert (done.returncode, done.stdout.strip()) == (0, "all checks passed"), done.stdout + done.stderr


# --- the model description ---------------------------------------------------------------------------

def test_model_description_units_structure_and_capabilities(built):
    root = ET.fromstring(zipfile.ZipFile(built["Oscillator"][1]).read("modelDescription.xml"))
    cs = root.find("CoSimulation").attrib
    assert (cs["needsExecutionTool"], cs["canHandleVariableCommunicationStepSize"], cs["canGetAndSetFMUstate"],
            cs["canSerializeFMUstate"]) == ("false", "true", "true", "true")
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.iter("Unit")}
    assert units["N.s/m"] == {"kg": "1", "s": "-1"} and units["N"] == {"kg": "1", "m": "1", "s": "-2"}
    variables = root.find("ModelVariables")
    rows = [(v.get("name"), v.get("valueReference"), v.get("causality"), v.get("variability"), v.get("initial"),
             v.find("Real").get("unit"), v.find("Real").get("start")) for v in variables]
    assert rows == [("mass", "0", "parameter", "fixed", "exact", "kg", "2.0"),
                    ("stiffness", "1", "parameter", "fixed", "exact", "N/m", "50.0"),
                    ("damping", "2", "parameter", "fixed", "exact", "N.s/m", "0.5"),
                    ("position", "3", "parameter", "fixed", "exact", "m", "0.1"),
                    ("time_step", "4", "parameter", "fixed", "exact", "s", "0.001"),
                    ("F", "5", "input", "continuous", None, "N", "0.0"),
                    ("x", "6", "output", "continuous", "exact", "m", "0.1"),
                    ("v", "7", "output", "continuous", "exact", "m/s", "0.0")]
    outputs = [(u.get("index"), u.get("dependencies")) for u in root.find("ModelStructure/Outputs")]
    assert outputs == [("7", ""), ("8", "")]  # states: no direct dependency on F
    assert root.find("DefaultExperiment").attrib == {"startTime": "0.0", "stopTime": "10.0", "stepSize": "0.001"}


def test_feedthrough_output_lists_its_input(built):
    root = ET.fromstring(zipfile.ZipFile(built["CubeRoot"][1]).read("modelDescription.xml"))
    assert [(u.get("index"), u.get("dependencies")) for u in root.find("ModelStructure/Outputs")] == [("3", "2")]
    assert "stepSize" not in root.find("DefaultExperiment").attrib  # h_max is infinite


def test_documentation_has_the_port_table(built):
    page = zipfile.ZipFile(built["Oscillator"][1]).read("documentation/index.html").decode()
    assert "<h1>Oscillator</h1>" in page and "<td><code>time_step</code></td><td>parameter</td><td>s</td>" in page


# --- results ---------------------------------------------------------------------------------------

def test_simulate_fmu_equals_the_python_step_functions_bitwise_and_the_analytic_solution(built):
    component, path, _ = built["Oscillator"]
    result = simulate_fmu(str(path), stop_time=1.0, output_interval=H, start_values={"F": 3.0})
    steps = np.diff(result["time"])
    reference = native_toy.reference_run(component, [2.0, 50.0, 0.5, 0.1, 0.001], [3.0], steps)
    native = np.c_[result["x"], result["v"]][1:]
    assert np.array_equal(native, reference)
    analytic = np.array([native_toy.oscillator_analytic(t, 3.0) for t in result["time"][1:]])
    assert np.abs(native - analytic).max() < 1e-9  # RK4 at h = 1 ms; at h = H it would be ~1e-6


def test_step_time_within_the_relative_tolerance_is_accepted(built):
    host = Host(built).start()
    t = run_steps(host, 3)
    assert host.step(t * (1 + 1e-12)) == OK and host.step(t + H + 1e-6) == ERROR
    host.free()


def test_libcosim_runs_the_fmu_in_process_and_agrees(built):
    """libcosim (C++, FMI Library) loads the native binary directly: no LD_PRELOAD, no host Python."""
    libcosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    execution = libcosim.CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(built["Oscillator"][1]), instance_name="osc"))
    assert execution.real_initial_value(index, F, 3.0)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    assert execution.simulate_until(int(1e9))
    reference = native_toy.reference_run(built["Oscillator"][0], [2.0, 50.0, 0.5, 0.1, 0.001], [3.0], [H] * 100)[-1]
    # libcosim's step is an integer count of ns: H differs from 0.01 in the last bit, so do the results
    assert np.abs(np.array(observer.last_real_values(index, [X, V])) - reference).max() < 1e-15


def test_communication_step_is_split_into_equal_internal_steps(built):
    """11, 10 and 1 internal steps (odd, even, one: the state and work buffers trade places after each) equal the
    Python evaluation of the same steps, step after step."""
    component = built["Oscillator"][0]
    host = Host(built).start()
    steps = [0.0105, 0.01, 0.001]
    reference = native_toy.reference_run(component, [2.0, 50.0, 0.5, 0.1, 0.001], [3.0], steps)
    t = 0.0
    for step_size, expected in zip(steps, reference):
        assert host.step(t, step_size) == OK
        assert host.get_real([X, V]) == expected.tolist()
        t += step_size
    host.free()


# --- misuse: the status, a log line, and the instance unchanged and usable ---------------------------

def lifecycle(host, phase=None, action=None):
    """The normal life cycle (F = 3, ten steps of H, terminate) with `action(host)` called once in `phase`;
    (the action's status, the outputs at the end)."""
    status = None
    host.instantiate()
    if phase == "instantiated":
        status = action(host)
    host.slave.setupExperiment(startTime=0.0)
    host.slave.enterInitializationMode()
    if phase == "initialization":
        status = action(host)
    host.slave.setReal([F], [3.0])
    host.slave.exitInitializationMode()
    if phase == "stepping":
        status = action(host)
    run_steps(host, 10)
    host.slave.terminate()
    if phase == "terminated":
        status = action(host)
    outputs = host.get_real([X, V])
    host.free()
    return status, outputs


def _integer_refs(host, function):
    return host.call(function, (fmi2ValueReference * 1)(0), 1, (ctypes.c_int * 1)())


def _discarded_step(host):
    host.set_real([F], [1e308])
    status = host.step(0.0)
    host.set_real([F], [3.0])
    return status


def _configure_rejects_mass(host):
    host.set_real([MASS], [0.0])
    status = host.call("ExitInitializationMode")
    host.set_real([MASS], [2.0])
    return status


def _configure_gives_inf(host):
    host.set_real([MASS], [5e-324])  # positive, but 1 / m overflows
    status = host.call("ExitInitializationMode")
    host.set_real([MASS], [2.0])
    return status


MISUSE = [  # (id, phase, action, expected status, a fragment of the log line)
    ("getReal unknown vr", "stepping", lambda h: h.call("GetReal", (fmi2ValueReference * 2)(6, 99), 2,
                                                        (fmi2Real * 2)()), ERROR, "unknown value reference 99"),
    ("setReal unknown vr", "stepping", lambda h: h.set_real([F, 8], [1.0, 1.0]), ERROR, "unknown value reference 8"),
    ("setReal output", "stepping", lambda h: h.set_real([X], [1.0]), ERROR, "'x' is an output"),
    ("setReal output in init", "initialization", lambda h: h.set_real([V], [1.0]), ERROR, "'v' is an output"),
    ("setReal parameter after init", "stepping", lambda h: h.set_real([MASS], [3.0]), ERROR,
     "parameter 'mass' is fixed"),
    ("setReal nan input", "stepping", lambda h: h.set_real([F], [math.nan]), ERROR, "'F' = nan refused"),
    ("setReal inf input in init", "initialization", lambda h: h.set_real([F], [math.inf]), ERROR, "'F' = inf"),
    ("setReal nan parameter", "instantiated", lambda h: h.set_real([POSITION], [math.nan]), ERROR, "'position' = nan"),
    ("setReal good then bad", "stepping", lambda h: h.set_real([F, MASS], [5.0, 1.0]), ERROR, "'mass' is fixed"),
    ("setReal after terminate", "terminated", lambda h: h.set_real([F], [1.0]), ERROR, "not allowed in state terminated"),
    ("doStep zero", "stepping", lambda h: h.step(0.0, 0.0), ERROR, "must be positive and finite"),
    ("doStep negative", "stepping", lambda h: h.step(0.0, -H), ERROR, "must be positive and finite"),
    ("doStep nan", "stepping", lambda h: h.step(0.0, math.nan), ERROR, "must be positive and finite"),
    ("doStep inf", "stepping", lambda h: h.step(0.0, math.inf), ERROR, "must be positive and finite"),
    ("doStep wrong time", "stepping", lambda h: h.step(0.5), ERROR, "the FMU is at t = 0"),
    ("doStep too many substeps", "stepping", lambda h: h.step(0.0, 1000.0), ERROR, "h_max = 0.001 s"),
    ("doStep before init", "instantiated", lambda h: h.step(0.0), ERROR, "not allowed in state instantiated"),
    ("doStep in init", "initialization", lambda h: h.step(0.0), ERROR, "not allowed in state initialization mode"),
    ("doStep after terminate", "terminated", lambda h: h.step(0.1), ERROR, "not allowed in state terminated"),
    ("doStep non-finite result", "stepping", _discarded_step, DISCARD, "is not finite; step discarded"),
    ("configure rejects a parameter", "initialization", _configure_rejects_mass, ERROR,
     "parameter 'mass' = 0 is unusable"),
    ("configure gives a non-finite constant", "initialization", _configure_gives_inf, ERROR,
     "non-finite initial state or constant"),
    ("getReal before init", "instantiated", lambda h: h.call("GetReal", (fmi2ValueReference * 1)(6), 1,
                                                             (fmi2Real * 1)()), ERROR, "not allowed in state instantiated"),
    ("enterInit twice", "initialization", lambda h: h.call("EnterInitializationMode"), ERROR, "fmi2EnterInitialization"),
    ("exitInit when stepping", "stepping", lambda h: h.call("ExitInitializationMode"), ERROR, "state stepping"),
    ("setupExperiment when stepping", "stepping", lambda h: h.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0), ERROR,
     "fmi2SetupExperiment: not allowed in state stepping"),
    ("terminate before init", "instantiated", lambda h: h.call("Terminate"), ERROR, "fmi2Terminate"),
    ("getInteger", "stepping", lambda h: _integer_refs(h, "GetInteger"), ERROR, "'mass'; Oscillator has no Integer"),
    ("setBoolean", "stepping", lambda h: _integer_refs(h, "SetBoolean"), ERROR, "has no Boolean variables"),
    ("getString no refs", "stepping", lambda h: h.call("GetString", None, 0, None), OK, ""),
    ("unknown log category", "stepping", lambda h: h.call("SetDebugLogging", 1, 1, (ctypes.c_char_p * 1)(
        b"logEverything")), ERROR, "unknown log category 'logEverything'"),
    ("input derivatives", "stepping", lambda h: h.call("SetRealInputDerivatives", (fmi2ValueReference * 1)(F), 1,
                                                       (ctypes.c_int * 1)(1), (fmi2Real * 1)(1.0)),
     ERROR, "canInterpolateInputs is false"),
    ("cancelStep", "stepping", lambda h: h.call("CancelStep"), ERROR, "no step is in progress"),
    ("directional derivative", "stepping", lambda h: h.call("GetDirectionalDerivative", None, 0, None, 0, None, None),
     ERROR, "providesDirectionalDerivative is false"),
]


@pytest.mark.parametrize("phase, action, expected, fragment", [m[1:] for m in MISUSE], ids=[m[0] for m in MISUSE])
def test_misuse_gets_its_status_and_changes_nothing(built, phase, action, expected, fragment):
    _, clean = lifecycle(Host(built))
    host = Host(built)
    status, outputs = lifecycle(host, phase, action)
    assert status == expected
    assert fragment in host.last() if fragment else host.messages == []
    assert outputs == clean  # nothing changed, and the instance went on as if the call had not been made


def test_non_finite_step_reports_the_variable_and_time_and_keeps_the_state(built):
    host = Host(built).start()
    t = run_steps(host, 3)
    before = host.get_real([X, V])
    host.set_real([F], [1e308])
    assert host.step(t) == DISCARD
    assert host.last() == ("fmi2DoStep: output 'v' = inf at t = 0.031 s is not finite; step discarded, state kept at "
                           "t = 0.03 s")  # v overflows in the first internal step
    assert host.get_real([X, V]) == before
    assert host.slave.getRealStatus(2) == pytest.approx(t, abs=0.0)  # fmi2LastSuccessfulTime
    host.free()


def test_iteration_limit_is_a_warning_with_the_residual_and_the_step_is_kept(built):
    host = Host(built, "CubeRoot", logging_on=True).instantiate()
    host.slave.enterInitializationMode()
    host.slave.setReal([1], [8.0])
    host.slave.exitInitializationMode()
    assert host.step(0.0, 1.0) == WARNING  # four Newton steps from 1 do not reach 2 to 1e-9
    status, category, text = host.messages[-1]
    assert (status, category) == (WARNING, "logStatusWarning") and "largest residual 0.0" in text
    first = host.get_real([2])[0]
    assert abs(first - 2.0) > 1e-6 and abs(first - 2.0) < 0.01
    assert host.step(1.0, 1.0) == OK  # from the kept root the next four steps converge
    assert host.get_real([2]) == [2.0]
    host.free()


def test_warnings_are_logged_only_when_logging_is_on_and_errors_always(built):
    quiet = Host(built, "CubeRoot").instantiate()
    quiet.slave.enterInitializationMode()
    quiet.slave.setReal([1], [8.0])
    quiet.slave.exitInitializationMode()
    assert quiet.step(0.0, 1.0) == WARNING and quiet.messages == []
    assert quiet.step(0.5, 1.0) == ERROR and quiet.messages[-1][:2] == (ERROR, "logStatusError")
    assert quiet.call("SetDebugLogging", 1, 1, (ctypes.c_char_p * 1)(b"logStatusDiscard")) == OK
    quiet.slave.setReal([1], [1e6])
    assert quiet.step(1.0, 1.0) == WARNING and len(quiet.messages) == 1  # warnings' category is off
    quiet.free()


def test_instantiate_refuses_wrong_guid_model_exchange_and_missing_callbacks(built):
    host = Host(built)
    slave = host.slave
    name, guid = b"toy", host.md.guid.encode()
    assert slave.fmi2Instantiate(name, 1, b"{not-the-guid}", b"", ctypes.byref(host.callbacks), 0, 0) is None
    assert "GUID differs" in host.last()
    assert slave.fmi2Instantiate(name, 0, guid, b"", ctypes.byref(host.callbacks), 0, 0) is None
    assert "only co-simulation is supported" in host.last()
    assert slave.fmi2Instantiate(name, 1, guid, b"", None, 0, 0) is None
    component = slave.fmi2Instantiate(name, 1, guid, b"", ctypes.byref(host.callbacks), 0, 0)
    assert component is not None
    slave.fmi2FreeInstance(component)


def test_reset_returns_to_the_start_values(built):
    host = Host(built).start(force=1.0, position=0.3)
    run_steps(host, 5)
    assert host.call("Reset") == OK
    assert host.step(0.05) == ERROR and "not allowed in state instantiated" in host.last()
    host.slave.enterInitializationMode()
    assert host.get_real([POSITION, F, X, V]) == [0.1, 0.0, 0.1, 0.0]
    host.free()


# --- FMU state -------------------------------------------------------------------------------------

def test_fmu_state_round_trip_reproduces_the_steps_bit_for_bit(built):
    host = Host(built).start()
    t = run_steps(host, 5)
    state = host.slave.getFMUstate()
    serialized = host.slave.serializeFMUstate(state)
    run_steps(host, 5, t)
    after = host.get_real([X, V])
    host.slave.setFMUstate(state)
    assert host.get_real([X, V]) != after
    run_steps(host, 5, t)
    assert host.get_real([X, V]) == after
    host.slave.freeFMUstate(state)
    other = Host(built).instantiate()  # a fresh instance takes the serialized state and goes on from it
    restored = other.slave.deSerializeFMUstate(serialized)
    other.slave.setFMUstate(restored)
    run_steps(other, 5, t)
    assert other.get_real([X, V]) == after
    other.slave.freeFMUstate(restored)
    host.free()
    other.free()


def _state_bytes(built, name="Oscillator"):
    host = Host(built, name).start() if name != "CubeRoot" else Host(built, name).instantiate()
    state = host.slave.getFMUstate()
    data = host.slave.serializeFMUstate(state)
    host.slave.freeFMUstate(state)
    host.free()
    return data


def _patched(data: bytes, offset: int, value: bytes) -> bytes:
    return data[:offset] + value + data[offset + len(value):]


HEADER = 12 * 4  # 32-bit header words before the doubles time, h_max, x, u, y, p, c

CORRUPT = [  # (id, corruption of a good Oscillator state buffer, the reason logged)
    ("magic", lambda d, b: _patched(d, 0, b"XXXX"), "wrong magic number"),
    ("version", lambda d, b: _patched(d, 4, struct.pack("<I", 2)), "format version differs"),
    ("truncated", lambda d, b: d[:-8], "size differs"),
    ("extended", lambda d, b: d + bytes(8), "size differs"),
    ("another FMU of equal sizes", lambda d, b: _state_bytes(b, "Oscillator2"), "belongs to another FMU"),
    ("another FMU", lambda d, b: _state_bytes(b, "CubeRoot"), "size differs"),
    ("phase", lambda d, b: _patched(d, 9 * 4, struct.pack("<I", 7)), "phase is not one"),
    ("nan state", lambda d, b: _patched(d, HEADER + 2 * 8, struct.pack("<d", math.nan)), "non-finite value"),
    ("zero h_max", lambda d, b: _patched(d, HEADER + 8, struct.pack("<d", 0.0)), "non-finite value"),
]


@pytest.mark.parametrize("corrupt, reason", [c[1:] for c in CORRUPT], ids=[c[0] for c in CORRUPT])
def test_corrupted_or_foreign_state_is_refused_and_changes_nothing(built, corrupt, reason):
    good = _state_bytes(built)
    host = Host(built).start()
    t = run_steps(host, 2)
    before = host.get_real([X, V])
    with pytest.raises(FMICallException) as refused:
        host.slave.deSerializeFMUstate(corrupt(good, built))
    assert refused.value.status == ERROR and reason in host.last()
    assert host.get_real([X, V]) == before
    run_steps(host, 1, t)  # still usable
    host.free()


def test_set_state_refuses_a_null_state(built):
    host = Host(built).start()
    assert host.call("SetFMUstate", fmi2FMUstate()) == ERROR and "it is NULL" in host.last()
    host.free()


# --- runs anywhere ---------------------------------------------------------------------------------

def test_fmpy_alone_simulates_the_fmu_in_a_fresh_venv(built, fmpy_venv, tmp_path):
    """A venv holding only fmpy and its own dependencies (no raybot_fmu, no casadi) runs the FMU."""
    out = tmp_path / "result.csv"
    done = subprocess.run([str(fmpy_venv / "fmpy"), "simulate", str(built["Oscillator"][1]), "--stop-time", "1",
                           "--output-interval", "0.01", "--start-values", "F", "3", "--output-file", str(out)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    last = out.read_text().strip().splitlines()[-1].split(",")
    assert float(last[0]) == pytest.approx(1.0)
    assert [float(v) for v in last[1:]] == pytest.approx(native_toy.oscillator_analytic(1.0, 3.0), abs=1e-7)
