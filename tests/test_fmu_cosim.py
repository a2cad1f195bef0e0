"""Co-simulation of the tail vehicle's four FMUs against the monolithic reference (system.py).

- Our master, Gauss-Seidel in the SSD order controller -> actuator -> hydro -> dynamics at H = h
  (the internal step): the same exchange as `system_step`, so equal to the monolithic run to
  round-off (measured 6e-15; not bit for bit only because re-validating the FMU's M_A parameters
  symmetrizes the added-mass estimate, which is asymmetric at 3e-20).
- H = 2h, 3h, 4h with internal sub-stepping: the error against the monolithic run at h is first order
  in the coupling delay H - h (zero-order hold of the exchanged signals; zero at H = h). Measured
  (max over the run of |r| [m] and |eta| [rad], h = 2 ms, 0.3 s): 1.27e-2, 2.49e-2, 3.72e-2 rad (the
  light tail_mid segment), order 1.00; with h = 1 ms the errors at equal delay H - h agree to 2 %
  (6.5e-3, 1.29e-2, 2.56e-2 at 1, 2, 4 ms); beyond ~8 ms of delay the max error grows sub-linearly.
- fmpy's simulate_ssp (Jacobi, connectors start at 0, no .ssv) runs the shipped SSP and the tail
  beats; it differs from our Jacobi mode only through its zero first-step inputs.
- libcosim runs the same SSP with its .ssv bindings: our Jacobi mode to 1e-12.
- A NaN input is Discard naming the variable; an unusable parameter is Discard naming the
  component, time and the error; FMU state rollback repeats steps bit for bit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fmu_common import TAIL_TEST, build, run_child, tail_vehicle
from raybot_fmu.fmi.ssp import Element, ssv_xml
from raybot_fmu.system import compile_system, simulate_system
from raybot_fmu.vehicle import load_vehicle

STOP = 0.2  # s, the Gauss-Seidel runs and libcosim
SWIM = 0.5  # s, fmpy's simulate_ssp and our Jacobi mode: long enough to see the ray start swimming
MULTIPLES = (1, 2, 3, 4)  # H = k h


@pytest.fixture(scope="module")
def cosim(tmp_path_factory):
    # the pythonfmu build: these tests pin its adapter's statuses (docs/errors.md); the native runtime's are in
    # test_native_runtime.py, and test_fmu_builds.py shows both builds give the same trajectories
    path, ssp, specs = build(tmp_path_factory, tail_vehicle(), build="pythonfmu")
    spec = load_vehicle(path)
    model = compile_system(spec)
    h = model.body.time_step
    root = spec.root
    names = ([f"dynamics.{b}.r[{k}]" for b in model.body.body_names for k in (1, 2, 3)] + [f"dynamics.{root}.v[1]"]
             + [f"dynamics.{c}.angle" for c in model.body.coordinate_names] + ["actuator.servo_angle"])
    work = tmp_path_factory.mktemp("cosim")
    dynamics = next(s for s in specs if s.name == "dynamics")
    ports = dynamics.create(path).ports
    bad = {f"{root}.mass": -1.0}
    (work / "bad.ssv").write_bytes(ssv_xml("bad", [Element("dynamics", "", tuple(
        replace(p, start=bad[p.name], min=None) for p in ports if p.name in bad))]))  # a value out of bounds
    cfg = {"ssp": str(ssp), "names": names, "steps": [k * h for k in MULTIPLES], "stop_time": STOP,
           "swim_time": SWIM,
           "bad_ssv": str(work / "bad.ssv"), "dynamics_fmu": str(ssp.parent / "RigidBodyDynamics.fmu"),
           "nan_input": f"{root}.F[1]"}
    return {"model": model, "h": h, "root": root, "names": names,
            "reference": simulate_system(model, STOP, h),
            "ours": run_child("cosim", cfg, work), "libcosim": run_child("libcosim", cfg, work, libcosim=True)}


def _trajectory(run, model) -> np.ndarray:
    """(k, 3 N + n_coords): body positions and joint angles of a recorded run."""
    r = [run[f"dynamics.{b}.r[{k}]"] for b in model.body.body_names for k in (1, 2, 3)]
    eta = [run[f"dynamics.{c}.angle"] for c in model.body.coordinate_names]
    return np.column_stack(r + eta)


def _reference(c, times) -> np.ndarray:
    ref = c["reference"]
    index = np.round(np.asarray(times) / c["h"]).astype(int)
    return np.column_stack([ref["r"][index].reshape(len(index), -1), ref["eta"][index]])


def test_gauss_seidel_at_the_internal_step_equals_the_monolithic_run(cosim):
    run = cosim["ours"]["gauss_seidel"][str(cosim["h"])]
    assert len(run["t"]) == round(STOP / cosim["h"]) + 1
    diff = np.max(np.abs(_trajectory(run, cosim["model"]) - _reference(cosim, run["t"])))
    print(f"\nGauss-Seidel at H = h vs monolithic: max difference {diff:.3g}")
    assert diff < 1e-12
    assert np.max(np.abs(np.array(run["actuator.servo_angle"]) - cosim["reference"]["servo_angle"])) < 1e-12


def test_depth_loop_angle_commands_reach_the_joint_spring_as_in_the_monolithic_run(tmp_path_factory):
    """tests/data/tail_test.toml: the canard is commanded by angle (controller <joint>.rest_angle ->
    dynamics, u = D1 eta_c): at H = h the co-simulation equals the monolithic run (measured 0.0)."""
    path, ssp, _ = build(tmp_path_factory, str(TAIL_TEST))
    model = compile_system(load_vehicle(path))
    h, stop = model.body.time_step, 0.1
    names = [f"dynamics.{c}.angle" for c in model.body.coordinate_names] + ["controller.canard.rest_angle"]
    run = run_child("series", {"ssp": str(ssp), "stop_time": stop, "step": h, "names": names},
                    tmp_path_factory.mktemp("depth"))
    ref = simulate_system(model, stop, h)
    eta = np.column_stack([run[f"dynamics.{c}.angle"] for c in model.body.coordinate_names])
    assert np.max(np.abs(eta - ref["eta"])) < 1e-12
    assert np.max(np.abs(run["controller.canard.rest_angle"])) > 0.02  # measured 0.036 rad: the loop commands the fin
    canard = model.body.coordinate_names.index("canard")
    assert np.max(np.abs(ref["eta"][:, canard])) > 1e-3


def test_coupling_error_is_first_order_in_the_macro_step(cosim):
    errors, delays = [], []
    for k in MULTIPLES[1:]:
        run = cosim["ours"]["gauss_seidel"][str(k * cosim["h"])]
        errors.append(np.max(np.abs(_trajectory(run, cosim["model"]) - _reference(cosim, run["t"]))))
        delays.append((k - 1) * cosim["h"])
    order = np.polyfit(np.log(delays), np.log(errors), 1)[0]
    print(f"\nGauss-Seidel error vs monolithic (max |r|, |eta|): {dict(zip(MULTIPLES[1:], errors))}, order {order:.2f}")
    assert 0.9 < order < 1.1, (errors, order)  # measured 1.00
    assert errors[0] < 0.02  # rad (tail_mid), at H = 2h: measured 5.8e-3


def test_fmpy_simulate_ssp_runs_the_shipped_ssp_and_the_tail_beats(cosim):
    fm, jac = cosim["ours"]["fmpy_ssp"], cosim["ours"]["jacobi"]
    model = cosim["model"]
    tail = f"dynamics.{model.actuator.spec.joints[0]}.angle"
    assert np.ptp(fm[tail]) > 0.1  # rad: the servo pulls the tail (its references were not zeroed)
    assert np.ptp(fm["actuator.servo_angle"]) > 0.2
    # fmpy labels each row with the step's start time, its values are at t + H; it is our Jacobi
    # mode except that its first step sees all-zero inputs: differences stay at the 1e-2 scale
    ours = _trajectory(jac, model)[1:len(fm["t"]) + 1]
    assert np.max(np.abs(_trajectory(fm, model) - ours)) < 2e-2
    # from rest, the first tail stroke recoils the disc backwards; then it swims forwards
    # (monolithic, raybot_tail: x(0.5 s) = +0.8 mm, surge speed +1.8 mm/s and rising)
    x, u = np.array(fm[f"dynamics.{cosim['root']}.r[1]"]), np.array(fm[f"dynamics.{cosim['root']}.v[1]"])
    assert np.all(np.isfinite(x)) and x[-1] - x[0] > 2e-4 and u[-1] > 0 and u[-1] > u[len(u) // 2]


def test_libcosim_matches_our_jacobi_master(cosim):
    lc, jac = cosim["libcosim"], cosim["ours"]["jacobi"]
    n = min(len(lc["t"]), len(jac["t"]))
    assert n >= round(STOP / cosim["h"])
    np.testing.assert_allclose(lc["t"][:n], jac["t"][:n], atol=1e-9)
    diff = np.max(np.abs(_trajectory(lc, cosim["model"])[:n] - _trajectory(jac, cosim["model"])[:n]))
    assert diff < 1e-12  # measured 6e-15 rad
    gs = cosim["ours"]["gauss_seidel"][str(cosim["h"])]
    assert np.max(np.abs(_trajectory(lc, cosim["model"])[:n] - _trajectory(gs, cosim["model"])[:n])) > 1e-6


def test_unusable_parameter_is_refused_by_exit_initialization_naming_the_parameter(cosim):
    """pythonfmu 0.7.0's only refusal in exitInitializationMode is fmi2Fatal (docs/errors.md)."""
    bad = cosim["ours"]["bad"]
    assert bad is not None and bad["component"] == "dynamics" and bad["status"] == "fatal"
    assert bad["time"] == 0.0 and "fmi2ExitInitializationMode" in bad["message"]
    assert "parameter 'disc.mass' = -1.0 refused: must be positive and finite" in bad["message"]
    assert "(parameters set: disc.mass = -1)" in bad["message"]
    assert "/tmp" not in bad["message"] and "raybot_master_" not in bad["message"]


def test_nan_input_is_discard_naming_the_variable(cosim):
    nan = cosim["ours"]["nan"]
    assert nan["status"] == 2  # fmi2Discard, never fmi2Fatal (4)
    assert any(f"input '{cosim['root']}.F[1]'" in line and "nan" in line for line in nan["log"]), nan["log"]


def test_fmu_state_rollback_repeats_steps_bit_for_bit(cosim):
    r = cosim["ours"]["rollback"]
    first, again, deserialized = r["repeats"]
    assert first == again == deserialized
    assert first != r["before"]
