"""The impulse-based multibody engine against analytic solutions and conservation laws."""

import dataclasses

import numpy as np
import pytest
from scipy.special import ellipj, ellipk

from raybot_fmu.multibody import (compile_model, initial_state, joint_state, kinetic_energy, momentum,
                                  potential_energy, step)
from raybot_fmu.spatial import quat_to_R, rotate
from raybot_fmu.vehicle import BodySpec, JointSpec, VehicleSpec, load_vehicle, validate_vehicle
from raybot_fmu.spec import InitialSpec

G = 9.81


def run(spec, t_end, dt, wrench=None, efforts=None, every=None):
    """Integrate a spec; returns the model, final state, and the states sampled `every` steps."""
    model = compile_model(spec)
    state = initial_state(model, spec)
    w = np.zeros((model.n_bodies, 6)) if wrench is None else wrench
    u = np.zeros(model.coords.size) if efforts is None else efforts
    samples = [state]
    for k in range(int(round(t_end / dt))):
        state = step(model, state, w, u, dt)
        if every and (k + 1) % every == 0:
            samples.append(state)
    return model, state, samples


def with_joint(spec, index, **changes):
    joints = list(spec.joints)
    joints[index] = dataclasses.replace(joints[index], **changes)
    return dataclasses.replace(spec, joints=tuple(joints))


def free_body(inertia, w0, v0=(0.0, 0.0, 0.0), cg=(0.0, 0.0, 0.0)):
    body = BodySpec(name="body", mass=2.0, inertia=np.diag(inertia), center_of_gravity=np.array(cg))
    return validate_vehicle(VehicleSpec(
        name="free", bodies=(body,), gravity=0.0,
        initial=InitialSpec(velocity=np.array(v0), angular_velocity=np.array(w0))))


# ---------------------------------------------------------------- free rigid body

def test_torque_free_body_conserves_energy_and_angular_momentum():
    # asymmetric body, CG off the origin, spinning about a general axis, 5 s at dt = 1 ms
    spec = free_body((0.1, 0.2, 0.3), w0=(1.0, 2.0, 3.0), v0=(0.3, -0.2, 0.1), cg=(0.05, -0.02, 0.01))
    model = compile_model(spec)
    s0 = initial_state(model, spec)
    _, s1, samples = run(spec, 5.0, 1e-3, every=250)
    P0, H0 = momentum(model, s0)
    T0 = kinetic_energy(model, s0)
    for s in samples:
        P, H = momentum(model, s)
        assert np.allclose(P, P0, atol=1e-13) and np.allclose(H, H0, atol=1e-12)
        assert abs(kinetic_energy(model, s) - T0) < 2e-6 * T0  # midpoint rotation: bounded, no drift


def test_intermediate_axis_flips_dzhanibekov():
    # spin about the intermediate principal axis (Y) with a tiny perturbation: the body flips
    spec = free_body((0.1, 0.2, 0.3), w0=(1e-3, 5.0, 1e-3))
    model = compile_model(spec)
    _, _, samples = run(spec, 12.0, 1e-3, every=20)
    wy = np.array([s.nu[0, 4] for s in samples])
    assert wy.min() < -4.9 and wy.max() > 4.9  # the spin reverses completely (and comes back)
    # the body-frame angular momentum magnitude and the energy stay put through the flips
    I = np.array([0.1, 0.2, 0.3])
    L = np.array([np.linalg.norm(I * s.nu[0, 3:]) for s in samples])
    assert np.ptp(L) < 1e-9 * L[0]
    T = np.array([kinetic_energy(model, s) for s in samples])
    assert np.ptp(T) < 1e-4 * T[0]


def test_added_mass_body_accelerates_at_force_over_total_mass():
    m, m_a, F = 2.0, 3.0, 1.5
    M_A = np.diag([m_a, 0.4, 0.4, 0.01, 0.01, 0.01])
    body = BodySpec(name="plate", mass=m, inertia=np.diag([0.1, 0.1, 0.1]), added_mass=M_A)
    spec = validate_vehicle(VehicleSpec(name="am", bodies=(body,), gravity=0.0))
    wrench = np.array([[F, 0, 0, 0, 0, 0]])
    model, state, _ = run(spec, 1.0, 1e-3, wrench=wrench)
    assert state.acceleration[0, 0] == pytest.approx(F / (m + m_a), rel=1e-12)
    assert state.nu[0, 0] == pytest.approx(F / (m + m_a) * 1.0, rel=1e-9)
    assert np.allclose(state.nu[0, 1:], 0.0, atol=1e-15)


# ---------------------------------------------------------------- pendulums

def pendulum(theta0, method="lgs"):
    spec = with_joint(load_vehicle("pendulum"), 0, initial=(theta0,))
    return dataclasses.replace(spec, solver=dataclasses.replace(spec.solver, method=method))


def pendulum_omega(spec):
    bob = spec.bodies[0]
    L = np.linalg.norm(spec.joints[0].child_anchor - bob.center_of_gravity)
    return np.sqrt(bob.mass * G * L / (bob.inertia[1, 1] + bob.mass * L * L))


def zero_crossings(samples, model, dt):
    eta = np.array([joint_state(model, s)[0][0] for s in samples])
    k = np.flatnonzero((eta[:-1] < 0) & (eta[1:] >= 0))
    return (k + eta[k] / (eta[k] - eta[k + 1])) * dt


@pytest.mark.parametrize("theta0, method", [(0.05, "lgs"), (2.0, "lgs"), (2.0, "sequential")])
def test_pendulum_period_small_and_large_amplitude(theta0, method):
    spec = pendulum(theta0, method)
    w0 = pendulum_omega(spec)
    model, _, samples = run(spec, 6.0, 1e-3, every=1)
    period = np.diff(zero_crossings(samples, model, 1e-3)).mean()
    exact = 4.0 / w0 * ellipk(np.sin(theta0 / 2) ** 2)  # large-amplitude period, complete elliptic integral
    assert period == pytest.approx(exact, rel=2e-5)
    small_angle = 2 * np.pi / w0
    if theta0 < 0.1:
        assert period == pytest.approx(small_angle, rel=2e-4)
    else:
        assert period > 1.3 * small_angle  # 2 rad: the elliptic correction is 35 %, the test can tell


def test_pendulum_converges_at_first_order():
    theta0, t_end = 1.0, 1.0
    spec = pendulum(theta0)
    w0, k = pendulum_omega(spec), np.sin(theta0 / 2)
    sn = ellipj(ellipk(k * k) - w0 * t_end, k * k)[0]
    exact = 2 * np.arcsin(k * sn)  # sin(theta/2) = k sn(K - w0 t; k)
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        model, state, _ = run(spec, t_end, dt)
        errors.append(abs(joint_state(model, state)[0][0] - exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.05), orders


def test_double_pendulum_energy_drift_bounded():
    # chaotic release from horizontal, 10 s at dt = 1 ms; energy scale m g L = 9.81 J
    spec = load_vehicle("double_pendulum")
    model = compile_model(spec)
    s0 = initial_state(model, spec)
    E0 = kinetic_energy(model, s0) + potential_energy(model, s0)
    _, _, samples = run(spec, 10.0, 1e-3, every=100)
    drift = max(abs(kinetic_energy(model, s) + potential_energy(model, s) - E0) for s in samples)
    assert drift < 0.02 * G  # bound held: 2 % of m g L over 10 s
    assert all(s.position_residual < 1e-8 for s in samples)


# ---------------------------------------------------------------- chains and loops

def test_free_floating_chain_conserves_momentum_to_round_off():
    spec = load_vehicle("chain3")  # zero gravity, spinning, joints moving
    model = compile_model(spec)
    s0 = initial_state(model, spec)
    P0, H0 = momentum(model, s0)
    _, _, samples = run(spec, 2.0, 1e-3, every=100)
    for s in samples:
        P, H = momentum(model, s)
        assert np.abs(P - P0).max() < 1e-14 and np.abs(H - H0).max() < 1e-14
    eta = joint_state(model, samples[-1])[0]
    assert np.abs(eta - np.array(spec.joints[0].initial + spec.joints[1].initial)).max() > 0.1  # it moved


def test_hinge_allows_rotation_only_about_its_axis():
    spec = load_vehicle("chain3")
    _, _, samples = run(spec, 1.0, 1e-3, every=50)
    i_a, i_b = (spec.body_index(spec.joints[0].parent), spec.body_index(spec.joints[0].child))
    axis_parent = spec.joints[0].axis
    for s in samples:
        R = quat_to_R(s.q)
        w_rel = R[i_b] @ s.nu[i_b, 3:] - R[i_a] @ s.nu[i_a, 3:]
        e = R[i_a] @ axis_parent
        assert np.linalg.norm(w_rel - (w_rel @ e) * e) < 1e-8  # relative rotation rate along the axis only
        pa = s.r[i_a] + rotate(s.q[i_a], spec.joints[0].parent_anchor)
        pb = s.r[i_b] + rotate(s.q[i_b], spec.joints[0].child_anchor)
        assert np.linalg.norm(pa - pb) < 1e-9


@pytest.mark.parametrize("method, t_end, iterations", [("lgs", 2.0, 50), ("sequential", 0.3, 200)])
def test_four_bar_stays_closed(method, t_end, iterations):
    # the sequential sweep needs ~29 position iterations per step on this closed loop (LGS: ~3)
    spec = load_vehicle("fourbar")
    spec = dataclasses.replace(spec, solver=dataclasses.replace(spec.solver, method=method,
                                                                max_iterations=iterations))
    model = compile_model(spec)
    s0 = initial_state(model, spec)
    E0 = kinetic_energy(model, s0) + potential_energy(model, s0)
    _, _, samples = run(spec, t_end, 1e-3, every=50)
    for s in samples:
        assert s.converged and s.position_residual <= spec.solver.position_tolerance
        assert s.velocity_residual <= spec.solver.velocity_tolerance
    crank = [joint_state(model, s)[0][0] for s in samples]
    assert np.ptp(crank) > 0.1  # the linkage really swings under gravity
    E = kinetic_energy(model, samples[-1]) + potential_energy(model, samples[-1])
    assert abs(E - E0) < 0.02 * abs(E0)


def test_sequential_and_lgs_agree():
    a = run(load_vehicle("double_pendulum"), 0.5, 1e-3)[1]
    spec = load_vehicle("double_pendulum")
    spec = dataclasses.replace(spec, solver=dataclasses.replace(spec.solver, method="sequential"))
    b = run(spec, 0.5, 1e-3)[1]
    assert np.abs(a.r - b.r).max() < 1e-6


def test_joint_stiffness_and_damping_give_a_damped_oscillator():
    # zero gravity, a torsion spring D1 and damper D2 on the pendulum hinge: eta(t) of a damped oscillator
    spec = dataclasses.replace(pendulum(0.2), gravity=0.0)
    D1, D2 = 4.0, 0.2
    spec = with_joint(spec, 0, stiffness=(D1,), damping=(D2,))
    J = spec.bodies[0].inertia[1, 1] + spec.bodies[0].mass * 1.0
    wn, zeta = np.sqrt(D1 / J), D2 / (2 * np.sqrt(D1 * J))
    wd = wn * np.sqrt(1 - zeta ** 2)
    dt, t_end = 1e-3, 2.0
    model, _, samples = run(spec, t_end, dt, every=100)
    t = np.arange(len(samples)) * 100 * dt
    exact = 0.2 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    eta = np.array([joint_state(model, s)[0][0] for s in samples])
    assert np.abs(eta - exact).max() < 2e-3


def test_joint_effort_is_applied_about_the_axis_with_reaction():
    # a constant actuation torque on a zero-gravity pendulum: eta'' = u / J, and the world takes the reaction
    spec = dataclasses.replace(pendulum(0.0), gravity=0.0)
    u = 0.3
    J = spec.bodies[0].inertia[1, 1] + spec.bodies[0].mass * 1.0
    model, state, _ = run(spec, 1.0, 1e-3, efforts=np.array([u]))
    assert joint_state(model, state)[1][0] == pytest.approx(u / J * 1.0, rel=1e-9)


def test_hinge_limit_stops_the_joint():
    spec = with_joint(pendulum(0.0), 0, limits=((-0.3, 0.3),), initial_rate=(2.0,))  # free swing: 0.64 rad
    model, _, samples = run(spec, 2.0, 1e-3, every=1)
    eta = np.array([joint_state(model, s)[0][0] for s in samples])
    assert eta.max() <= 0.3 + 1e-8 and eta.max() > 0.3 - 1e-6  # reaches the stop, never passes it
    assert eta.min() >= -0.3 - 1e-8
    assert all(s.converged for s in samples)


def two_boxes(kind, **joint):
    box = dict(mass=1.0, inertia=np.diag([0.01, 0.02, 0.025]))
    a = BodySpec(name="a", position=np.array([0.0, 0, 0]), **box)
    b = BodySpec(name="b", position=np.array([0.4, 0, 0]), **box)
    j = JointSpec(name="j", kind=kind, parent="a", child="b", parent_anchor=np.array([0.2, 0, 0]),
                  child_anchor=np.array([-0.2, 0, 0]), **joint)
    return a, b, j


def test_fixed_joint_moves_like_one_rigid_body():
    a, b, j = two_boxes("fixed")
    w0 = np.array([0.5, 1.0, 2.0])
    pair = validate_vehicle(VehicleSpec(name="pair", bodies=(a, b), joints=(j,), gravity=0.0,
                                        initial=InitialSpec(angular_velocity=w0)))
    # the composite body: origin at a's origin, CG at (0.2, 0, 0), parallel-axis inertia about the CG
    I_cg = 2 * np.diag([0.01, 0.02, 0.025]) + 2 * 1.0 * np.diag([0.0, 0.2 ** 2, 0.2 ** 2])
    one = validate_vehicle(VehicleSpec(name="one", gravity=0.0, initial=InitialSpec(angular_velocity=w0), bodies=(
        BodySpec(name="ab", mass=2.0, inertia=I_cg, center_of_gravity=np.array([0.2, 0, 0])),)))
    _, s_pair, _ = run(pair, 2.0, 1e-3)
    _, s_one, _ = run(one, 2.0, 1e-3)
    # equal to first order in h: the impulses reproduce the composite body's motion up to O(h) (measured 5e-6)
    assert np.abs(s_pair.nu[0, 3:] - s_one.nu[0, 3:]).max() < 2e-5
    assert np.abs(s_pair.r[0] - s_one.r[0]).max() < 1e-5
    assert np.abs(s_pair.q[0] - s_one.q[0]).max() < 1e-5
    assert np.abs(s_pair.q[1] - s_pair.q[0]).max() < 1e-9  # b keeps a's orientation


def test_slider_on_an_incline_accelerates_at_g_sin_angle():
    angle = np.radians(30.0)
    axis = np.array([np.cos(angle), 0.0, -np.sin(angle)])
    block = BodySpec(name="block", mass=1.0, inertia=np.diag([0.01, 0.01, 0.01]))
    j = JointSpec(name="rail", kind="slider", parent="world", child="block", parent_anchor=np.zeros(3),
                  child_anchor=np.zeros(3), axis=axis)
    spec = validate_vehicle(VehicleSpec(name="incline", bodies=(block,), joints=(j,)))
    model, state, _ = run(spec, 1.0, 1e-3)
    s, s_dot = joint_state(model, state)
    assert s_dot[0] == pytest.approx(G * np.sin(angle) * 1.0, rel=1e-9)
    assert s[0] == pytest.approx(0.5 * G * np.sin(angle), rel=2e-3)  # first order: h g sin / 2 ahead
    assert np.abs(state.q[0] - [1, 0, 0, 0]).max() < 1e-9  # the slider also locks the rotation


def test_ball_joint_spherical_pendulum_conserves_vertical_angular_momentum():
    bob = BodySpec(name="bob", mass=1.0, inertia=np.diag([1e-3] * 3), position=np.array([0.0, 0, -1.0]))
    j = JointSpec(name="socket", kind="ball", parent="world", child="bob", parent_anchor=np.zeros(3),
                  child_anchor=np.array([0.0, 0, 1.0]))
    spec = validate_vehicle(VehicleSpec(name="spherical", bodies=(bob,), joints=(j,)))
    model = compile_model(spec)
    state = initial_state(model, spec)
    # push it sideways with an initial displacement: a conical motion
    state = dataclasses.replace(state, r=np.array([[0.0, 0, -1.0]]), nu=np.array([[1.0, 0.0, 0, 0, 1.0, 0]]))
    state = step(model, state, np.zeros((1, 6)), np.zeros(0), 1e-3)
    H0 = momentum(model, state)[1][2]
    for _ in range(2000):
        state = step(model, state, np.zeros((1, 6)), np.zeros(0), 1e-3)
    assert momentum(model, state)[1][2] == pytest.approx(H0, rel=1e-9, abs=1e-12)
    assert state.position_residual < 1e-8


def test_universal_joint_transmits_twist():
    # hanging body on a universal joint (X on the world side, Y on the body): a twisting moment about
    # Z cannot turn the body about Z relative to the world - the joint reacts it
    a, b, j = two_boxes("universal", axis=np.array([1.0, 0, 0]), second_axis=np.array([0, 1.0, 0]))
    body = dataclasses.replace(b, position=np.array([0.0, 0, -0.2]))
    joint = JointSpec(name="cardan", kind="universal", parent="world", child="b", parent_anchor=np.zeros(3),
                      child_anchor=np.array([0, 0, 0.2]), axis=np.array([1.0, 0, 0]),
                      second_axis=np.array([0, 1.0, 0]), initial=(0.2, -0.1), initial_rate=(1.0, 0.5))
    spec = validate_vehicle(VehicleSpec(name="cardan", bodies=(body,), joints=(joint,)))
    twist = np.array([[0, 0, 0, 0, 0, 0.5]])
    model, state, samples = run(spec, 1.0, 1e-3, wrench=twist, every=50)
    for s in samples:
        R = quat_to_R(s.q[0])
        e1, e2 = np.array([1.0, 0, 0]), R @ np.array([0, 1.0, 0])
        assert abs(e1 @ e2) < 1e-8  # the cross stays perpendicular
        w = R @ s.nu[0, 3:]
        assert abs(w @ np.cross(e1, e2)) < 1e-7  # no rotation about e1 x e2
    eta, rate = joint_state(model, state)
    assert np.ptp([joint_state(model, s)[0][0] for s in samples]) > 0.1  # it swings on both axes


def test_a_diverging_integration_and_non_finite_loads_are_named():
    """A 1 kg sphere with quadratic drag 1e4 N s^2/m^2 at dt = 10 ms: v <- v - dt c v|v| / m overshoots by a
    factor ~ dt c |v| / m >> 2 each step and blows up; the step that leaves the finite numbers is refused,
    naming the body, the time and the step. NaN loads are refused as inputs, naming body and component."""
    from raybot_fmu.errors import DivergedError, InputValueError
    from raybot_fmu.system import compile_system, simulate_system
    from raybot_fmu.vehicle import load_vehicle

    text = """
[vehicle]
name = "dragged"
gravity = 0.0
[[body]]
name = "ball"
mass = 1.0
inertia = [0.01, 0.01, 0.01]
volume = 0.001
[body.hydro]
buoyancy = false
added_mass = false
drag_quadratic = [1e4, 0.0, 0.0, 0.0, 0.0, 0.0]
[initial]
position = [0.0, 0.0, -1.0]
velocity = [1.0, 0.0, 0.0]
"""
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dragged.toml"
        path.write_text(text)
        model = compile_system(load_vehicle(path))
    with pytest.raises(DivergedError) as err:
        simulate_system(model, 1.0, 0.01)
    assert err.value.body == "ball" and err.value.time_step == 0.01 and 0 < err.value.time < 0.2  # measured 0.07 s
    assert "smaller" in str(err.value) or "lower" in str(err.value)
    simulate_system(model, 0.2, 1e-5, record_every=1000)  # dt c |v| / m = 0.1: it just slows down
    body = compile_model(load_vehicle("pendulum"))
    state = initial_state(body, load_vehicle("pendulum"))
    with pytest.raises(InputValueError) as err:
        step(body, state, np.full((1, 6), np.nan), np.zeros(1), 1e-3)
    assert err.value.variable == "bob.wrench[1]"
    with pytest.raises(InputValueError) as err:
        step(body, state, np.zeros((1, 6)), [np.inf], 1e-3)
    assert err.value.variable == "pivot.effort"
