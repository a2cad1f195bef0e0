"""CasADi controllers: the contract check, the averaged model, identification, LQR and MPC in closed loop
with the averaged model (no FMI), and the CasadiController component's state rollback."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from raybot_fmu.components import vehicle_file
from raybot_fmu.control import ContractError, controller_contract, design, load_function
from raybot_fmu.control import designs, identify, reduced
from raybot_fmu.control.contract import function_problems
from raybot_fmu.control.fmu import FUNCTION_FILE, make_component
from raybot_fmu.spatial import quat_from_euler

VEHICLE = "raybot_tail"


@pytest.fixture(scope="module")
def contract():
    return controller_contract(vehicle_file(VEHICLE)[0])


@pytest.fixture(scope="module")
def model():
    return reduced.load_model(VEHICLE)


def test_contract_is_the_tailbeat_controllers_signals(contract):
    assert [p.name for p in contract.measurements] == ["disc.q[1]", "disc.q[2]", "disc.q[3]", "disc.q[4]", "disc.r[3]",
                                                       "disc.v[1]", "disc.w[1]", "disc.w[2]", "disc.w[3]"]
    assert [p.name for p in contract.references][3:5] == ["speed_ref", "heading_ref"]
    assert [p.name for p in contract.commands] == ["servo_command"]


def test_misfit_function_refused_naming_inputs_and_sizes(contract, tmp_path):
    m, r, s, dt = ca.SX.sym("m", 8), ca.SX.sym("r", 6), ca.SX.sym("s", 3), ca.SX.sym("dt")
    bad = ca.Function("bad", [m, r, s, dt], [m[0], ca.vertcat(s, 0)], ["meas", "references", "state", "dt"],
                      ["commands", "next_state"])
    problems = function_problems(bad, contract)
    assert any("inputs are named" in p and "'meas'" in p for p in problems)
    assert any("input 0" in p and "8x1" in p and "9x1" in p for p in problems)
    assert any("output 1 'next_state' is 4x1" in p and "3x1" in p for p in problems)
    path = tmp_path / "bad.casadi"
    bad.save(str(path))
    with pytest.raises(ContractError, match="8x1"):
        load_function(path, contract)
    (tmp_path / "junk.casadi").write_text("not casadi")
    with pytest.raises(ContractError, match="not a serialized CasADi Function"):
        load_function(tmp_path / "junk.casadi", contract)


def test_linearization_is_the_analytic_jacobian_at_trim(model):
    u0 = 0.15
    f0, b0 = model.trim(u0)
    assert np.allclose(np.array(reduced.dynamics(model)([u0, 0, 0], [f0, b0])).ravel(), 0.0, atol=1e-14)
    A, B = reduced.linearize(model, u0)
    a, d, A_ = model.thrust_gain, model.drag_coefficient, model.amplitude
    tau = model.yaw_time_constant
    expected_A = [[-2 * d * u0, 0, 0], [0, -1 / tau, -model.heading_stiffness * u0 / tau], [0, 1, 0]]
    expected_B = [[2 * a * f0 * A_ ** 2, 0], [0, model.yaw_gain * u0 / tau], [0, 0]]
    assert np.allclose(A, expected_A, rtol=1e-12, atol=1e-15) and np.allclose(B, expected_B, rtol=1e-12, atol=1e-15)


def test_least_squares_recovers_the_coefficients_of_averaged_model_data(model):
    """Data made by the averaged model itself: the fits must return its coefficients."""
    dt = 0.01
    surge, yaw = [], []
    for f, A in ((1.0, 0.3), (1.5, 0.3), (1.0, 0.45)):
        m = reduced.AveragedModel(**{**model.__dict__, "amplitude": A})
        x = reduced.simulate(m, [0.01, 0.0, 0.0], np.tile([f, 0.0], (2000, 1)), dt)
        t = np.arange(x.shape[0]) * dt
        surge.append((f, A, {"u": x[:, 0], "u_dot": np.gradient(x[:, 0], t)}))
    for b, u0 in ((-0.3, 0.1), (0.2, 0.2)):  # bias steps at cruise, as the identification runs them
        f0 = model.trim(u0)[0]
        bias = np.where(np.arange(1000) * dt >= 1.0, b, 0.0)
        x = reduced.simulate(model, [u0, 0.0, 0.0], np.column_stack([np.full(1000, f0), bias]), dt)[:-1]
        t = np.arange(x.shape[0]) * dt
        yaw.append({"t": t, "u": x[:, 0], "r": x[:, 1], "psi": x[:, 2], "b": bias, "r_dot": np.gradient(x[:, 1], t)})
    fitted, stats = identify.fit_surge(surge)
    assert fitted["thrust_gain"] == pytest.approx(model.thrust_gain, rel=1e-3)
    assert fitted["drag_coefficient"] == pytest.approx(model.drag_coefficient, rel=1e-3)
    fitted, stats = identify.fit_yaw(yaw, tau_min=0.05)
    for key in identify.YAW_KEYS:
        assert fitted[key] == pytest.approx(getattr(model, key), rel=2e-3, abs=1e-5), key
    assert stats["psi_r2"] > 0.999999


def test_lqr_solves_the_riccati_equation_and_stabilizes_every_schedule_point(model):
    gains = designs.lqr_gains(model)
    Q, R = designs.weights(designs.Tuning())
    for speed, K in zip(designs.Tuning().schedule, gains):
        A, B = designs.augmented(model, speed)
        assert np.max(np.linalg.eigvals(A - B @ K).real) < 0
        P = designs.solve_continuous_are(A, B, Q, R)
        assert np.allclose(K, np.linalg.solve(R, B.T @ P), rtol=1e-10)
        assert np.allclose(A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q, 0.0, atol=1e-6 * np.abs(Q).max())


def _closed_loop(function, model, references, duration=40.0, dt=0.02):
    """The contract Function driving the averaged model (its f, b = state[1], state[2]): u, psi, commands."""
    s = np.zeros(function.size1_in(2))
    x = np.zeros(3)
    us, psis, cmds = [], [], []
    for k in range(int(duration / dt)):
        q = quat_from_euler(0.0, 0.0, x[2])
        m = np.array([*q, -0.03, x[0], 0.0, 0.0, x[1]])
        c, s = function(m, references(k * dt), s, dt)
        s = np.array(s).ravel()
        x = reduced.simulate(model, x, [[s[1], s[2]]], dt)[-1]
        us.append(x[0]), psis.append(x[2]), cmds.append(float(c))
    return np.array(us), np.array(psis), np.array(cmds)


@pytest.mark.parametrize("kind", ["lqr", "mpc"])
def test_design_tracks_speed_and_heading_of_the_averaged_model(kind, model):
    spec = vehicle_file(VEHICLE)[1]
    function = design(kind, VEHICLE)
    refs = lambda t: np.array([1.5, 0.3, 0.0, 0.12, 0.3 if t >= 20.0 else 0.0, 0.5])
    u, psi, c = _closed_loop(function, model, refs, duration=70.0)
    assert abs(u[-100:].mean() - 0.12) < 0.005
    assert abs(psi[-100:].mean() - 0.3) < 0.03 and abs(psi[950:1000].mean()) < 0.03  # before the step at 20 s
    assert np.max(np.abs(c)) <= spec.actuator.servo.travel + 1e-12
    assert np.max(np.abs(np.diff(c))) / 0.02 <= spec.actuator.servo.no_load_speed


def test_casadi_component_state_rollback(tmp_path):
    path, _ = vehicle_file(VEHICLE)
    shutil.copy(path, tmp_path / path.name)
    design("lqr", VEHICLE).save(str(tmp_path / FUNCTION_FILE))
    c = make_component(tmp_path / path.name)
    c.configure({})
    inputs = np.array([p.start for p in c.ports if p.causality == "input"])
    inputs[5] = 0.1  # forward speed
    for k in range(20):
        c.step(k * 1e-3, 1e-3, inputs)
    saved = c.get_state()
    first = [c.step((20 + k) * 1e-3, 1e-3, inputs) for k in range(20)]
    c.set_state(saved)
    again = [c.step((20 + k) * 1e-3, 1e-3, inputs) for k in range(20)]
    assert np.array_equal(first, again) and np.ptp(np.array(first)) > 0


@pytest.mark.parametrize("kind", ["lqr", "mpc"])
def test_filters_start_at_the_first_measurement_and_integrators_freeze_at_the_bound(kind):
    """A cruising vehicle is not read as standing still on the first step; a speed beyond reach (the plan or law
    at the frequency bound) does not wind up the speed integrator (state: phase, f_s, b_s, u_f, r_f, I_u, ...)."""
    function = design(kind, VEHICLE)
    q = quat_from_euler(0.0, 0.0, 0.0)
    cruising = np.array([*q, -0.03, 0.12, 0.0, 0.0, 0.0])
    s0 = np.zeros(function.size1_in(2))
    _, s1 = function(cruising, [1.5, 0.3, 0.0, 0.12, 0.0, 0.5], s0, 0.01)
    assert float(s1[3]) == pytest.approx(0.12, abs=1e-12)
    s = s1
    for _ in range(50):  # speed_ref 0.4 m/s is beyond the frequency limit: f stays at its bound
        _, s = function(cruising, [1.5, 0.3, 0.0, 0.4, 0.0, 0.5], s, 0.01)
    assert float(s[5]) == 0.0
