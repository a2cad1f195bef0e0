"""The engine's compiled kernels and the iteration around them: each kernel equals the numpy evaluation of
its function, the traced helpers keep their branches, Newton runs to its tolerance, limits hold their bound."""

import dataclasses
import pickle

import casadi
import numpy as np
import pytest

from raybot_fmu.multibody import compile_model, initial_state, joint_state, kernels, step
from raybot_fmu.spatial import quat_exp, quat_log, quat_normalize, quat_to_R
from raybot_fmu.vehicle import BodySpec, InitialSpec, JointSpec, VehicleSpec, load_vehicle, validate_vehicle


def every_joint_kind():
    """Five bodies joined by a hinge (limited, spring), universal, slider, ball and fixed joint, with a
    CG off the origin, added mass and a tumbling root: every constraint group and coordinate kind."""
    bodies = tuple(BodySpec(name=f"b{i}", mass=1.0 + 0.2 * i, inertia=np.diag([0.01, 0.02, 0.025]) * (1 + i),
                            position=np.array([0.4 * i, 0, 0]), center_of_gravity=np.array([0.02, 0.01 * i, 0]),
                            added_mass=np.diag([0.3, 0.5, 0.7, 0.001, 0.002, 0.003]) if i == 1 else None)
                   for i in range(5))
    anchors = dict(parent_anchor=np.array([0.2, 0, 0]), child_anchor=np.array([-0.2, 0, 0]))
    joints = (
        JointSpec(name="hinge", kind="hinge", parent="b0", child="b1", axis=np.array([0, 0, 1.0]),
                  stiffness=(2.0,), damping=(0.1,), initial=(0.2,), initial_rate=(1.5,), limits=((-0.4, 0.3),),
                  **anchors),
        JointSpec(name="cardan", kind="universal", parent="b1", child="b2", axis=np.array([0, 0, 1.0]),
                  second_axis=np.array([0, 1.0, 0]), initial=(0.1, -0.2), initial_rate=(0.5, 0.3), **anchors),
        JointSpec(name="rail", kind="slider", parent="b2", child="b3", axis=np.array([1.0, 0, 0]),
                  initial=(0.01,), initial_rate=(0.2,), **anchors),
        JointSpec(name="ball", kind="ball", parent="b3", child="b4", **anchors),
    )
    return validate_vehicle(VehicleSpec(
        name="kinds", bodies=bodies, joints=joints, gravity=9.81,
        initial=InitialSpec(velocity=np.array([0.1, 0, 0]), angular_velocity=np.array([0.3, -0.2, 0.8]))))


@pytest.fixture(scope="module")
def moving():
    """The every-kind model and a state after 30 steps (bodies rotated, joints moving)."""
    spec = every_joint_kind()
    model = compile_model(spec)
    state = initial_state(model, spec)
    u = np.array([0.05, -0.02, 0.01, 0.3])
    for _ in range(30):
        state = step(model, state, np.zeros((model.n_bodies, 6)), u, 1e-3)
    return model, state, u


def test_compiled_phases_equal_their_numpy_evaluation(moving):
    # each phase function run on float arrays (numpy) and through its traced Function agree to round-off
    model, s, u = moving
    N, h = model.n_bodies, 1e-3
    wrenches = np.random.default_rng(1).normal(size=(N, 6))
    F, mu, nu_added = (x.copy() for x in model.kernels.start(s.r, s.q, s.nu, wrenches, u, h))
    F_np, mu_np, nu_added_np = kernels.start(model, s.r, s.q, s.nu, wrenches, u, np.array([h]))
    assert np.abs(F - F_np).max() < 1e-12 * np.abs(F_np).max()
    assert np.abs(mu - mu_np).max() < 1e-12 * np.abs(mu_np).max()
    assert np.abs(nu_added - nu_added_np).max() < 1e-12 * np.abs(nu_added_np).max()
    assert np.abs(nu_added).max() > 0  # the added mass term is exercised

    dR = quat_to_R(quat_exp(0.5 * h * s.nu[:, 3:]))
    args = (np.array([h]), mu + 0.01, s.nu[:, 3:], mu, dR, nu_added, s.r, s.q)
    compiled = [x.copy() for x in model.kernels.predict(*args)]
    direct = kernels.predict(model, *args)
    assert len(compiled) == len(direct) == 9  # with the joint coordinates: the hinge has a limit
    for c, d in zip(compiled, direct):
        assert np.abs(c - d).max() <= 1e-12 * max(np.abs(d).max(), 1.0)

    err, J = (x.copy() for x in model.kernels.system(s.r, s.q))
    err_np, J_np = kernels.system_rows(model, s.r, s.q)
    assert np.abs(err - err_np).max() < 1e-14 and np.abs(J - J_np).max() < 1e-12
    assert J.shape == (model.constraints.n_rows + model.coords.size, 6 * N)

    eta, rate = (x.copy() for x in model.kernels.coordinates(s.r, s.q, s.nu))
    eta_np, rate_np = kernels.joint_coordinates(model, s.r, s.q, s.nu)
    assert np.abs(eta - eta_np).max() < 1e-13 and np.abs(rate - rate_np).max() < 1e-12
    assert np.abs(eta).max() > 1e-3  # the joints of the moving model are away from their design pose


def traced(fn, n):
    """fn traced with an object array of n SX symbols, as a CasADi Function of one vector."""
    x = casadi.SX.sym("x", n)
    out = fn(np.array([x[k] for k in range(n)], dtype=object)[None])
    return casadi.Function("f", [x], [casadi.vertcat(*(casadi.SX(e) for e in np.ravel(out)))])


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0, 0.0], [-0.6, 0.0, 0.8, 0.0], [1.0, 1e-13, -2e-13, 0.0],
                               [-1.0, 0.0, 0.0, 3e-14], [0.0, 1.0, 0.0, 0.0]])
def test_value_dependent_helpers_trace_to_the_same_values(q):
    # the branches of quat_normalize (zero -> identity), quat_log (w < 0 flips, the small-angle series, 180 deg)
    # and quat_exp (zero angle) evaluate through a traced Function exactly as with numpy
    q = np.array(q)
    for fn, x in ((quat_normalize, q), (quat_log, quat_normalize(q)), (quat_exp, q[1:])):
        expected = fn(x[None])[0]
        got = np.array(traced(fn, len(x))(x)).ravel()
        assert np.all(np.isfinite(got))
        assert np.abs(got - expected).max() <= 1e-15 * max(1.0, np.abs(expected).max())


def test_a_limit_holds_the_bound_it_reached():
    # a pendulum swings into its upper stop and falls back in gravity; no step may carry it across to the
    # lower bound (a limit keeps the bound it crossed for the rest of the step): |d eta| <= |rate| dt per step
    spec = load_vehicle("pendulum")
    joint = dataclasses.replace(spec.joints[0], initial=(0.0,), initial_rate=(2.0,), limits=((-0.3, 0.3),))
    spec = validate_vehicle(dataclasses.replace(spec, joints=(joint,)))
    model = compile_model(spec)
    state = initial_state(model, spec)
    eta = [joint_state(model, state)[0][0]]
    for _ in range(400):
        state = step(model, state, np.zeros((1, 6)), np.zeros(1), 1e-3)
        eta.append(joint_state(model, state)[0][0])
    eta = np.array(eta)
    assert eta.max() == pytest.approx(0.3, abs=1e-8)  # reached the stop
    assert np.abs(np.diff(eta)).max() < 2.5e-3  # rate <= 2 rad/s: never a jump between the stops
    assert eta[-1] < 0.29  # and fell back


def test_model_pickles_without_kernels_and_steps_the_same(moving):
    model, s, u = moving
    again = pickle.loads(pickle.dumps(model))
    assert "_compiled_kernels" not in again.__dict__
    a = step(model, s, np.zeros((model.n_bodies, 6)), u, 1e-3)
    b = step(again, s, np.zeros((model.n_bodies, 6)), u, 1e-3)
    assert np.array_equal(a.r, b.r) and np.array_equal(a.q, b.q) and np.array_equal(a.nu, b.nu)


def test_a_fast_spin_returns_to_its_start_forward_and_back_with_the_midpoint_newton_converged():
    # at 40 rad/s and dt = 10 ms one pass (two Newton updates) does not meet the midpoint tolerance: the
    # step's Newton loop passes again until it does. The implicit midpoint rule is then time-symmetric: 50 steps
    # forward and 50 back return to the start (an unconverged rate breaks that: 5e-2 rad/s with one pass)
    body = BodySpec(name="body", mass=2.0, inertia=np.diag([0.1, 0.2, 0.3]),
                    center_of_gravity=np.array([0.05, 0, 0.02]))
    spec = validate_vehicle(VehicleSpec(name="spin", bodies=(body,), gravity=0.0,
                                        initial=InitialSpec(angular_velocity=np.array([0.5, 40.0, 0.3]))))
    model = compile_model(spec)
    start = initial_state(model, spec)
    state = start
    for dt in (1e-2,) * 50 + (-1e-2,) * 50:
        state = step(model, state, np.zeros((1, 6)), np.zeros(0), dt)
    assert np.abs(state.nu - start.nu).max() < 1e-9  # of 40 rad/s
    assert np.abs(state.q - start.q).max() < 1e-10 and np.abs(state.r - start.r).max() < 1e-11


def test_a_step_whose_midpoint_newton_stops_above_its_tolerance_is_reported_not_converged():
    # 200 rad/s at dt = 10 ms turns the body 2 rad in a step: the simplified Newton of the midpoint rate does not
    # meet its tolerance in its 20 updates, and the step says so (a free body has no position or velocity stage
    # whose flag could carry it); at 40 rad/s the same body converges
    body = BodySpec(name="body", mass=2.0, inertia=np.diag([0.1, 0.2, 0.3]),
                    center_of_gravity=np.array([0.05, 0, 0.02]))
    flags = []
    for rate in (40.0, 200.0):
        spec = validate_vehicle(VehicleSpec(name="spin", bodies=(body,), gravity=0.0,
                                            initial=InitialSpec(angular_velocity=np.array([0.5, rate, 0.3]))))
        model = compile_model(spec)
        state = step(model, initial_state(model, spec), np.zeros((1, 6)), np.zeros(0), 1e-2)
        assert np.all(np.isfinite(state.nu))
        flags.append(state.converged)
    assert flags == [True, False]


def _system_at(model, state, limits_on):
    """The solver rows J at a state (numbers) and a mask with the limit rows on or off."""
    _, J_all = kernels.system_rows(model, state.r, state.q)
    J = J_all[kernels.solver_rows(model)].astype(object)
    mask = np.ones(len(J))
    mask[model.constraints.n_rows:] = 1.0 if limits_on else 0.0
    return J, mask


@pytest.mark.parametrize("limits_on", [False, True])
@pytest.mark.parametrize("case", ["every kind", "raybot_full"])
def test_kkt_solve_equals_the_dense_solve_of_the_regularized_system(moving, case, limits_on):
    """kernels.solve of kernels.factor (LGS: the block LDL^T of [[M, Jm^T], [Jm, -E]] in the tree's order) gives the
    dlambda of numpy's dense solve of A = Jm M^-1 Jm^T + diag(E), and M^-1 Jm^T dlambda, to round-off."""
    if case == "raybot_full":
        from raybot_fmu.components import vehicle_file
        spec = vehicle_file("raybot_full")[1]
        model = compile_model(spec)
        state = initial_state(model, spec)
    else:
        model, state, _ = moving
    J, mask = _system_at(model, state, limits_on)
    A, MinvJt = (x.astype(float) for x in kernels.effective_mass(model, J, mask))
    rhs = np.random.default_rng(1).standard_normal(len(J)) * mask
    dlam, dnu = (x.astype(float) for x in kernels.solve(model, kernels.factor(model, J, mask), rhs.astype(object)))
    expected = np.linalg.solve(A, rhs)
    assert np.abs(dlam - expected).max() <= 1e-12 * np.abs(expected).max()
    assert np.abs(dnu - MinvJt @ expected).max() <= 1e-12 * np.abs(MinvJt @ expected).max()
    assert np.all(dlam[mask == 0] == 0.0)


@pytest.mark.parametrize("vehicle", ["raybot_full", "double_pendulum", "chain3"])
def test_kkt_order_eliminates_a_tree_without_fill(vehicle):
    """In kkt_nodes' order the elimination of a tree of joints couples every node only to what it was coupled to
    before (Baraff's linear-time ordering): elimination_pattern adds no block."""
    from raybot_fmu.components import vehicle_file
    from raybot_fmu.linalg import elimination_pattern
    model = compile_model(vehicle_file(vehicle)[1] if vehicle.startswith("raybot") else load_vehicle(vehicle))
    nodes, _, links, pattern = kernels._kkt_structure(model)
    keys = {(k, kb) if k > kb else (kb, k) for k, pairs in links.items() for _, kb in pairs}
    assert {(i, k) for k, later in enumerate(pattern) for i in later} == keys
    assert elimination_pattern(len(nodes), keys) == pattern
