"""The generic pythonfmu slave under misuse, driven in-process through its Python entry points (the calls
pythonfmu's C layer makes): value references, the FMI state machine, configuration, bad steps, the
sub-step bound and FMU state buffers (issue 11). What the C layer makes of each return: docs/errors.md."""

import pickle
import random
import shutil

import numpy as np
import pytest

from raybot_fmu.components import DYNAMICS, HYDRO, vehicle_file
from raybot_fmu.fmi.adapter import MAX_SUBSTEPS, ComponentSlave, ConfigurationError
from raybot_fmu.fmi.ports import fingerprint
from raybot_fmu.fmi.state import MAGIC, Snapshot, Unreadable


def make_slave(tmp_path, component=DYNAMICS, vehicle="pendulum", name="x"):
    """An instance of the FMU class the build would generate, with the vehicle file in resources/."""
    path, _ = vehicle_file(vehicle)
    resources = tmp_path / f"{component.name}_{name}"
    resources.mkdir()
    shutil.copy(path, resources / path.name)
    attributes = {"factory": component.factory, "vehicle_file": path.name, "__module__": __name__,
                  "layout": fingerprint(component.create(path).ports)}
    return type(component.model, (ComponentSlave,), attributes)(instance_name=name, resources=str(resources))


def initialized(slave, parameters=None):
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    for name, value in (parameters or {}).items():
        slave.set_real([vr(slave, name)], [value])
    slave.exit_initialization_mode()
    return slave


def vr(slave, name):
    return int(np.flatnonzero(slave._names == name)[0])


def last_log(slave) -> str:
    return slave.log_queue[-1].msg


def snapshot_arrays(slave):
    return {k: v.copy() for k, v in slave._get_fmu_state().arrays.items()}


def assert_unchanged(slave, before):
    after = snapshot_arrays(slave)
    assert list(after) == list(before)
    for key in before:
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)


@pytest.fixture
def dynamics(tmp_path):
    return initialized(make_slave(tmp_path))


@pytest.mark.parametrize("reference", [99999, -2, -1])  # -2: 4294967294 as pythonfmu passes it (a C int)
def test_unknown_value_reference_changes_nothing_and_leaves_the_instance_usable(dynamics, reference):
    before = snapshot_arrays(dynamics)
    dynamics.set_real([reference, vr(dynamics, "bob.F[1]")], [5.0, 5.0])
    assert "setReal refused: unknown value reference" in last_log(dynamics)
    assert str(reference & 0xFFFFFFFF) in last_log(dynamics)
    assert_unchanged(dynamics, before)
    assert all(np.isnan(dynamics.get_real([vr(dynamics, "bob.r[1]"), reference])))
    assert "getReal refused: unknown value reference" in last_log(dynamics)
    assert dynamics.do_step(0.0, 1e-3) is True  # still usable


def test_do_step_before_initialization_and_after_terminate_is_refused(tmp_path):
    slave = make_slave(tmp_path)
    assert slave.do_step(0.0, 1e-3) is False
    assert "doStep refused" in last_log(slave) and "the FMU is instantiated" in last_log(slave)
    initialized(slave)
    assert slave.do_step(0.0, 1e-3) is True
    slave.terminate()
    assert slave.do_step(1e-3, 1e-3) is False and "the FMU is terminated" in last_log(slave)
    slave.terminate()
    assert last_log(slave).startswith("terminate refused: the FMU is terminated")
    slave.enter_initialization_mode()
    assert last_log(slave).startswith("enterInitializationMode refused")


@pytest.mark.parametrize("name, value, fragment", [
    ("bob.mass", -1.0, "parameter 'bob.mass' = -1.0 refused: must be positive and finite"),
    ("bob.mass", float("nan"), "parameter 'bob.mass' = nan is not finite"),
    ("time_step", 0.0, "parameter 'time_step' = 0.0 refused: must be finite and at least 1e-06 s"),
    ("time_step", 1e-9, "parameter 'time_step' = 1e-09 refused: must be finite and at least 1e-06 s"),
])
def test_failed_configuration_is_refused_in_exit_initialization_naming_the_parameter(tmp_path, name, value, fragment):
    slave = make_slave(tmp_path)
    with pytest.raises(ConfigurationError) as info:
        initialized(slave, {name: value})
    assert fragment in str(info.value)
    assert str(tmp_path) not in str(info.value)  # the FMU's resources folder is no name the user gave
    assert slave.do_step(0.0, 1e-3) is False  # never configured: still refused


@pytest.mark.parametrize("t, h, fragment", [
    (0.0, -0.1, "must be positive and finite"), (0.0, 0.0, "must be positive and finite"),
    (0.0, float("nan"), "must be positive and finite"), (0.0, float("inf"), "must be positive and finite"),
    (-1e-3, 1e-3, "must be the end of the last step, t = 0.001 s"),
    (0.5, 1e-3, "must be the end of the last step, t = 0.001 s"),
    (1e-3, 20.0, f"2e+04 internal steps of 0.001 s exceed the bound of {MAX_SUBSTEPS} per doStep (H <= 10 s)"),
])
def test_bad_step_is_refused_and_the_state_untouched(dynamics, t, h, fragment):
    assert dynamics.do_step(0.0, 1e-3) is True
    before = snapshot_arrays(dynamics)
    assert dynamics.do_step(t, h) is False
    assert fragment in last_log(dynamics) and "state unchanged" in last_log(dynamics)
    assert_unchanged(dynamics, before)
    assert dynamics.do_step(1e-3, 1e-3) is True


def test_nan_input_is_refused_naming_the_variable(dynamics):
    dynamics.set_real([vr(dynamics, "bob.F[3]")], [float("nan")])
    assert dynamics.do_step(0.0, 1e-3) is False
    assert "input 'bob.F[3]' at t = 0 s: value nan refused" in last_log(dynamics)


def test_serialized_state_round_trip_repeats_steps_bit_for_bit(dynamics):
    for k in range(3):
        dynamics.do_step(k * 1e-3, 1e-3)
    blob = ComponentSlave._fmu_state_to_bytes(dynamics._get_fmu_state())
    assert blob.startswith(MAGIC) and b"pickle" not in blob
    outputs = list(dynamics._outputs)
    runs = []
    for restore in (False, True):
        if restore:
            dynamics._set_fmu_state(ComponentSlave._fmu_state_from_bytes(blob))
        for k in range(3, 6):
            assert dynamics.do_step(k * 1e-3, 1e-3)
        runs.append(dynamics.get_real(outputs))
    assert runs[0] == runs[1]


class _WritesAFile:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def _blob(dynamics):
    return ComponentSlave._fmu_state_to_bytes(dynamics._get_fmu_state())


@pytest.mark.parametrize("make, fragment", [
    (lambda d, tmp: pickle.dumps(_WritesAFile(tmp / "pwned")), "wrong magic bytes"),
    (lambda d, tmp: b"\x00" * 64, "wrong magic bytes"),
    (lambda d, tmp: _blob(d)[:-8], "runs past the end of the data"),
    (lambda d, tmp: _blob(d) + b"\x00" * 8, "bytes of data beyond the arrays"),
    (lambda d, tmp: _blob(d).replace(b'"format": 1', b'"format": 9'), "format version 9"),
    (lambda d, tmp: _blob(d).replace(b"RigidBodyDynamics", b"HydrodynamicLoads"), "a state of HydrodynamicLoads"),
    (lambda d, tmp: MAGIC + (10 ** 9).to_bytes(4, "little"), "exceeds the buffer"),
])
def test_crafted_or_foreign_state_buffer_is_refused_and_never_executed(dynamics, tmp_path, make, fragment):
    dynamics.do_step(0.0, 1e-3)
    before = snapshot_arrays(dynamics)
    state = ComponentSlave._fmu_state_from_bytes(make(dynamics, tmp_path))
    dynamics._set_fmu_state(state)
    assert not (tmp_path / "pwned").exists()
    assert "setFMUstate refused" in last_log(dynamics) and fragment in last_log(dynamics)
    assert_unchanged(dynamics, before)  # variables and core untouched; only steps are refused from now on
    assert dynamics.do_step(1e-3, 1e-3) is False and "was refused" in last_log(dynamics)
    dynamics._set_fmu_state(ComponentSlave._fmu_state_from_bytes(_blob_of_valid(dynamics, before)))
    assert dynamics.do_step(1e-3, 1e-3) is True  # a valid state makes it usable again


def _blob_of_valid(slave, arrays):
    return Snapshot(slave.modelName, slave.layout, "stepping", None, arrays).to_bytes()


def test_another_components_state_and_a_pre_initialization_state_are_refused(tmp_path):
    hydro = initialized(make_slave(tmp_path, HYDRO))
    fresh = make_slave(tmp_path, DYNAMICS, name="y")
    early = fresh._get_fmu_state()
    dynamics = initialized(fresh)
    dynamics._set_fmu_state(hydro._get_fmu_state())
    assert "a state of HydrodynamicLoads" in last_log(dynamics)
    dynamics._set_fmu_state(early)
    assert "a state taken when instantiated cannot be restored when stepping" in last_log(dynamics)
    dynamics._set_fmu_state(object())
    assert "not an FMU state of this FMU: object" in last_log(dynamics)
    assert isinstance(ComponentSlave._fmu_state_from_bytes(b"garbage"), Unreadable)


# ---- random FMI call sequences over every component --------------------------------------------------

def _random_call(slave, rng, saved):
    """One random FMI call as a careless host makes it; returns (what, do_step result or None)."""
    n = len(slave._names)
    h = slave.component.internal_step if np.isfinite(slave.component.internal_step) else 1e-3
    kind = rng.choice(("set", "get", "step", "step", "step", "step", "state", "mode", "fix"))
    if kind == "fix":  # the host repairs its mistakes: finite inputs, a state it saved
        slave.set_real(slave._inputs.tolist(), [0.0] * len(slave._inputs))
        if saved:
            slave._set_fmu_state(saved[0])
        return "fix", None
    if kind == "set":
        vrs = [rng.choice((rng.randrange(n), rng.randrange(n), n, -2, 2 ** 31 - 1)) for _ in range(rng.randint(1, 4))]
        values = [rng.choice((0.0, 0.0, 1.0, -1.0, 0.5, 1e300, float("nan"), float("inf"))) for _ in vrs]
        slave.set_real(vrs, values)
        return f"setReal {vrs} {values}", None
    if kind == "get":
        vrs = [rng.choice((rng.randrange(n), n + 7, -1)) for _ in range(3)]
        got = slave.get_real(vrs)
        assert len(got) == 3
        if all(0 <= v < n for v in vrs):
            assert got == slave._values[vrs].tolist()
        return f"getReal {vrs}", None
    if kind == "step":
        t = rng.choice((slave._time, slave._time, slave._time - h, slave._time + 5 * h, float("nan")))
        step = rng.choice((h, h, 3 * h, 0.0, -h, float("inf"), float("nan"), 1e6 * h))
        return f"doStep({t}, {step})", slave.do_step(t, step)
    if kind == "state":
        choice = rng.choice(("get", "get", "set", "bytes", "garbage"))
        if choice == "get":
            saved.append(slave._get_fmu_state())
        elif choice == "set" and saved:
            slave._set_fmu_state(rng.choice(saved))
        elif choice == "bytes" and saved:
            slave._set_fmu_state(ComponentSlave._fmu_state_from_bytes(rng.choice(saved).to_bytes()))
        else:
            slave._set_fmu_state(ComponentSlave._fmu_state_from_bytes(bytes(rng.randrange(256) for _ in range(40))))
        return f"state {choice}", None
    call = rng.choice(("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "terminate"))
    getattr(slave, call)(*((0.0,) if call == "setup_experiment" else ()))
    return call, None


@pytest.mark.parametrize("component", ["controller", "actuator", "hydro", "dynamics"])
def test_random_call_sequences_never_raise_and_never_give_a_wrong_value(tmp_path, component):
    """Every FMU of raybot_tail under random FMI call sequences (bad references, NaN/huge values, bad
    steps, modes out of order, valid/garbage/foreign states): no exception but a refused configuration,
    every accepted step has finite outputs, and every refused step leaves the state untouched."""
    from raybot_fmu.components import components_for
    rng = random.Random(f"20261216:{component}")
    _, spec = vehicle_file("raybot_tail")
    spec_of = {c.name: c for c in components_for(spec)}[component]
    accepted = 0
    for sequence in range(5):  # (3 were too few for hydro once its outputs grew: the same seed then terminated
        slave = make_slave(tmp_path, spec_of, "raybot_tail", name=f"s{sequence}")  # early in all of them)
        saved = []
        if sequence < 4:  # four well-initialized hosts, one that calls everything in any order
            saved.append(initialized(slave)._get_fmu_state())
        for _ in range(80):
            before = snapshot_arrays(slave)
            try:
                what, stepped = _random_call(slave, rng, saved)
            except ConfigurationError:
                break  # exitInitializationMode refused the parameters set (fmi2Fatal): the host must stop
            if stepped is True:
                accepted += 1
                assert np.all(np.isfinite(slave._values[slave._outputs])), what
            elif stepped is False:
                assert_unchanged(slave, before)
    assert accepted >= 4, accepted


def test_misuse_of_a_real_fmu_binary_gets_the_documented_statuses(tmp_path):
    """Through pythonfmu's C layer and fmpy (in a child process): what docs/errors.md promises."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from raybot_fmu.components import components_for
    from raybot_fmu.fmi.build import ensure_system

    path, spec = vehicle_file("pendulum")
    ssp = ensure_system(path, components_for(spec), cache_dir=tmp_path / "cache", build="pythonfmu")
    child = Path(__file__).with_name("fmi_misuse_child.py")
    done = subprocess.run([sys.executable, str(child), str(ssp.parent / "RigidBodyDynamics.fmu"),
                           str(tmp_path / "pwned")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    discard, ok = 2, 0
    assert out["doStep before initialization"]["status"] == discard
    assert out["setReal 4294967294"]["status"] == ok and "unknown value reference(s) 4294967294" in \
        out["setReal 4294967294"]["log"][0]
    assert out["getReal after"]["value"] == [0.0]  # the refused setReal aliased nothing
    assert out["getReal 99999"]["status"] == ok and np.isnan(out["getReal 99999"]["value"][0])
    for call in ("doStep negative", "doStep zero", "doStep backwards"):
        assert out[call]["status"] == discard and "refused" in out[call]["log"][0], call
    assert out["doStep"]["status"] == ok
    assert out["deSerialize crafted"]["status"] == ok and not out["payload ran"]
    assert out["doStep after a refused state"]["status"] == discard
    assert out["terminate again"]["status"] == ok and "terminate refused" in out["terminate again"]["log"][0]
    assert out["doStep after terminate"]["status"] == discard
