"""The depth law of the averaged model (raybot_dive): its output-error fit, the depth block of the LQR design
(Riccati solution, stability, a depth step driven on the averaged model within the bend limit) and the contract's
depth ports."""

from __future__ import annotations

import numpy as np
import pytest

from raybot_fmu.components import vehicle_file
from raybot_fmu.control import controller_contract, design, designs, identify, reduced
from raybot_fmu.control.contract import function_problems
from raybot_fmu.spatial import quat_from_euler

VEHICLE = "raybot_dive"


@pytest.fixture(scope="module")
def model():
    return reduced.load_model(VEHICLE)


def test_contract_has_the_depth_ports_and_the_designs_fit_it():
    contract = controller_contract(vehicle_file(VEHICLE)[0])
    assert [p.name for p in contract.measurements][-2:] == ["tail_root[1].angle", "tail_root[1].rate"]
    assert [p.name for p in contract.commands] == ["servo_command", "tail_root[1].rest_angle"]
    for kind in ("lqr", "mpc"):
        assert function_problems(design(kind, VEHICLE), contract) == []


def test_depth_fit_recovers_the_coefficients_of_depth_law_data(model):
    """Bend steps simulated by the depth law itself at three speeds: the output-error fit returns its coefficients."""
    dt, n = 0.05, 200
    G = reduced.depth_dynamics(model)
    coef = [getattr(model, k) for k in identify.DEPTH_KEYS]
    runs = []
    for u, step in ((0.15, 0.05), (0.25, -0.05), (0.3, 0.08)):
        theta, trim = model.depth_trim(u)  # from the level trim (q = 0, q_dot = 0: the fit's start q is the slope)
        beta = trim + np.where(np.arange(n) * dt >= 1.0, step, 0.0)
        inputs = np.column_stack([np.full(n, u), beta])
        x = reduced.simulate(model, [0.0, theta, 1.0], inputs, dt, F=G)[:-1]
        runs.append({"t": np.arange(n) * dt, "u": inputs[:, 0], "beta": beta, "theta": x[:, 1], "depth": x[:, 2]})
        # the fit's own integrator reproduces the law it fits
        assert np.allclose(identify.depth_trajectory(dict(zip(identify.DEPTH_KEYS, coef)), runs[-1])[2], x[:, 2],
                           atol=2e-3)
    fitted, stats = identify.fit_depth(runs)
    for key in identify.DEPTH_KEYS:
        assert fitted[key] == pytest.approx(getattr(model, key), rel=2e-3, abs=1e-4), key
    assert stats["theta_r2"] > 0.9999 and stats["depth_r2"] > 0.9999


def test_depth_gain_solves_the_riccati_equation_and_stabilizes_every_schedule_point(model):
    t = designs.Tuning()
    Q = np.diag(1.0 / np.array([t.pitch_rate, t.pitch, t.depth_error, t.depth_integral]) ** 2)
    R = np.array([[1.0 / t.bend ** 2]])
    for speed, K in zip(t.schedule, designs.depth_gains(model)):
        A, B = designs.depth_augmented(model, speed)
        assert np.max(np.linalg.eigvals(A - B @ K).real) < 0
        P = designs.solve_continuous_are(A, B, Q, R)
        assert np.allclose(K, np.linalg.solve(R, B.T @ P), rtol=1e-10)
        assert np.allclose(A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q, 0.0, atol=1e-6 * Q.max())


def test_lqr_drives_the_averaged_depth_to_a_step_within_the_bend_limit(model):
    spec = vehicle_file(VEHICLE)[1]
    limit, sign = spec.controller.depth.fin_limit, spec.controller.depth.signs[0]
    function = design("lqr", VEHICLE)
    G = reduced.depth_dynamics(model)
    dt, speed = 0.02, 0.2
    s = np.zeros(function.size1_in(2))
    x, xd = np.array([speed, 0.0, 0.0]), np.array([0.0, 0.0, 0.3])  # (u, r, psi), (q, theta, depth)
    depths, bends = [], []
    for k in range(int(40.0 / dt)):
        q = quat_from_euler(0.0, xd[1], x[2])
        m = np.array([*q, -xd[2], x[0], 0.0, xd[0], x[1] * np.cos(xd[1]), 0.0, 0.0])
        refs = [2.0, 0.5, 0.0, speed, 0.0, 0.5 if k * dt >= 5.0 else 0.3]
        c, s = function(m, refs, s, dt)
        s, beta = np.array(s).ravel(), sign * float(c[1])  # the commanded rest angle: the stiff bend follows
        x = reduced.simulate(model, x, [[s[1], s[2]]], dt)[-1]
        xd = reduced.simulate(model, xd, [[x[0], beta]], dt, F=G)[-1]
        depths.append(xd[2]), bends.append(beta)
    depths, bends = np.array(depths), np.array(bends)
    assert abs(depths[200:250].mean() - 0.3) < 0.01  # held before the step at 5 s
    assert abs(depths[-250:].mean() - 0.5) < 0.01 and np.ptp(depths[-250:]) < 0.01
    assert np.max(np.abs(bends)) <= limit + 1e-12 and np.max(depths) < 0.5 + 0.3 * 0.2


def test_joint_commands_override_the_depth_loop_in_the_monolithic_run():
    """The open-loop bend of the identification: the depth joint's effort is D1 times the commanded rest angle."""
    from raybot_fmu.system import compile_system, simulate_system
    from raybot_fmu.vehicle import load_vehicle
    model = compile_system(load_vehicle(VEHICLE))
    j = model.commanded[0]
    free = simulate_system(model, 0.02, 0.005)
    held = simulate_system(model, 0.02, 0.005, joint_commands=lambda t: np.array([0.25]))
    assert np.allclose(held["efforts"][1:, j], model.body.coords.stiffness[j] * 0.25, rtol=1e-12)
    assert not np.allclose(free["efforts"][1:, j], held["efforts"][1:, j])
    run = identify.open_loop_run(VEHICLE, 2.0, 0.5, 0.0, 0.02, 0.005, bend=-0.2)
    assert np.allclose(run["beta"][0], -0.2) and run["theta"].shape == run["depth"].shape == run["time"].shape
