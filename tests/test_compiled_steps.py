"""The compiled whole steps of the controller, actuator and hydro components: equal to the Python steps they
replaced on recorded trajectories (tests/data/record_steps.py), tunable through their parameter vector
exactly as a rebuild from an edited vehicle spec, and refusing unusable parameter values by name."""

import math
import re
import sys
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from raybot_fmu import actuator as act
from raybot_fmu import controller as ctl
from raybot_fmu.components import vehicle_file
from raybot_fmu.control.contract import ContractError, codegen_problem, controller_contract, step_functions
from raybot_fmu.fmi.compiled_component import CompiledComponent, ParameterValueError
from raybot_fmu.hydro import FilterState, compile_hydro, fluid_wrenches
from raybot_fmu.hydro.loads import loads
from raybot_fmu.vehicle import load_vehicle

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
from record_steps import variants  # noqa: E402  (the variants the recording was made of)

RECORDED = np.load(DATA / "component_steps.npz")
VARIANTS = variants()
DT = 1e-3


def recorded(name, part):
    return zip(*(RECORDED[f"{name}/{part}/{key}"] for key in ("x", "u", "x_next", "y")))


def ulps(got, want):
    """|got - want| in units in the last place of want (0 where bitwise equal)."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    return np.where(got == want, 0.0, np.abs(got - want) / np.spacing(np.abs(want)))


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_compiled_controller_step_equals_the_recorded_python_step(name):
    model = ctl.compile_controller(VARIANTS[name][0].controller)
    n = len(model.measurement_names)
    worst = 0.0
    for x, u, x_next, y in recorded(name, "controller"):
        state, commands = ctl.controller_step(model, ctl.ControllerState(*x), u[:n], u[n:], DT, 0.0)
        worst = max(worst, np.max(ulps(np.concatenate([list(vars(state).values()), commands]),
                                       np.concatenate([x_next, y]))))
    # bitwise, except the depth loop's pitch: numpy's arcsin/cos (old) and libm's (compiled) differ in the last bits
    assert worst == 0.0 if name != "raybot_dive" else worst <= 4.0


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_compiled_actuator_step_equals_the_recorded_python_step_bitwise(name):
    model = act.compile_actuator(VARIANTS[name][0].actuator)
    k = len(model.spec.joints)
    for x, u, x_next, y in recorded(name, "actuator"):
        state, out = act.actuator_step(model, act.ActuatorState(*x), u[0], u[1:1 + k], u[1 + k:], DT, 0.0)
        np.testing.assert_array_equal([state.servo_angle, state.servo_rate], x_next)
        np.testing.assert_array_equal(out.vector(), y)


@pytest.mark.parametrize("name", ["raybot_tail", "raybot_full"])
def test_compiled_hydro_step_equals_plain_numpy_loads_on_the_recorded_states(name):
    # the recorded outputs are of the loads before the reactive thrust and the post-stall normal force (issue
    # 13) changed the physics; the recorded states still serve as inputs: the compiled whole step must equal
    # `loads` evaluated with plain numpy floats, to the last bits CasADi's reassociation may change
    model = compile_hydro(VARIANTS[name][0])
    n = len(model.names)
    for x, u, _, _ in recorded(name, "hydro"):
        u = u.reshape(n, 13)
        wrench, filters = fluid_wrenches(model, 0.0, u[:, :3], u[:, 3:7], u[:, 7:10], u[:, 10:],
                                         FilterState(x.reshape(n, 2)), DT)
        y, lag, _ = loads(model, np.zeros(1), u[:, :3], u[:, 3:7], u[:, 7:10], u[:, 10:], x.reshape(n, 2),
                       np.array([DT]))
        scale = np.max(np.abs(y))
        assert np.max(np.abs(wrench - y)) <= 1e-12 * scale
        np.testing.assert_allclose(filters.lag, lag, rtol=1e-12, atol=1e-15)


def component(name, vehicle):
    from raybot_fmu.components import ACTUATOR, CONTROLLER, HYDRO
    spec = {"actuator": ACTUATOR, "controller": CONTROLLER, "hydro": HYDRO}[name]
    return spec.create(vehicle_file(vehicle)[0])


def configured(c, **changes):
    p = {q.name: q.start for q in c.ports if q.causality == "parameter"}
    assert set(changes) <= set(p)
    c.configure({**p, **changes})
    return c


def inputs_of(c):
    return np.array([q.start for q in c.ports if q.causality == "input"])


def servo_run(c, model=None, steps=200):
    """Outputs of the actuator component (and of actuator_step on `model`, if given) under a beating command."""
    u, state, rows = inputs_of(c), None if model is None else act.initial_state(model), []
    for k in range(steps):
        u[0] = 0.8 * math.sin(2 * math.pi * 1.5 * k * DT)  # servo command
        rows.append(c.step(k * DT, DT, u))
        if model is not None:
            state, out = act.actuator_step(model, state, u[0], u[1:2], u[2:3], DT, k * DT)
            np.testing.assert_array_equal(rows[-1], out.vector())
    return np.array(rows)


def test_servo_stall_torque_set_at_configure_equals_a_rebuild_from_the_edited_spec():
    spec = load_vehicle("raybot_tail").actuator
    model = act.compile_actuator(replace(spec, servo=replace(spec.servo, stall_torque=0.6)))
    weaker = servo_run(configured(component("actuator", "raybot_tail"), **{"servo.stall_torque": 0.6}), model)
    assert not np.array_equal(weaker, servo_run(configured(component("actuator", "raybot_tail"))))


def test_drag_coefficient_set_at_configure_equals_a_rebuild_from_the_edited_spec():
    c = configured(component("hydro", "raybot_tail"), **{"tail1.drag_coefficient[2]": 1.7})
    spec = load_vehicle("raybot_tail")
    bodies = tuple(replace(b, hydro=replace(b.hydro, drag_coefficient=np.array([*b.hydro.drag_coefficient[:1], 1.7,
                                                                               *b.hydro.drag_coefficient[2:]])))
                   if b.name == "tail1" else b for b in spec.bodies)
    model = compile_hydro(replace(spec, bodies=bodies))
    u = inputs_of(c).reshape(-1, 13)
    u[:, 8] = 0.3  # sway: the changed coefficient matters
    y = c.step(0.0, DT, u.ravel())
    wrench, _ = fluid_wrenches(model, 0.0, u[:, :3], u[:, 3:7], u[:, 7:10], u[:, 10:], FilterState.zeros(model), DT)
    np.testing.assert_array_equal(y[:wrench.size], wrench.ravel())  # the wrenches, then the force parts
    default = configured(component("hydro", "raybot_tail"))
    assert not np.array_equal(default.step(0.0, DT, u.ravel()), y)


def test_depth_gain_set_at_configure_equals_a_rebuild_from_the_edited_spec():
    c = configured(component("controller", "raybot_dive"), **{"depth.kp": 1.3})
    spec = load_vehicle("raybot_dive").controller
    model = ctl.compile_controller(replace(spec, depth=replace(spec.depth, kp=1.3)))
    state, u = ctl.initial_state(model), inputs_of(c)
    n = len(model.measurement_names)
    u[n + 5] = -u[4] + 0.02  # depth_ref 2 cm below the start: the depth loop acts, unsaturated
    for k in range(50):
        y = c.step(k * DT, DT, u)
        state, commands = ctl.controller_step(model, state, u[:n], u[n:], DT, k * DT)
        np.testing.assert_array_equal(y, commands)
    default = configured(component("controller", "raybot_dive"))
    for k in range(50):
        default.step(k * DT, DT, u)
    assert default.outputs()[1] != y[1]  # the gain changed the bend command


@pytest.mark.parametrize("name, vehicle, changes, refused, rule", [
    ("actuator", "raybot_tail", {"servo.inertia": -1e-3}, "servo.inertia", "> 0"),
    ("actuator", "raybot_tail", {"servo.stall_torque": 50.0}, "servo.inertia", "sub-step stable"),
    ("actuator", "raybot_tail", {"tendon.stiffness": math.nan}, "tendon.stiffness", "finite"),
    ("actuator", "raybot_tail", {"servo.travel": 4.0}, "servo.travel", "pi"),
    ("hydro", "raybot_tail", {"water_density": 0.0}, "water_density", "> 0"),
    ("hydro", "raybot_full", {"current[1]": 0.1}, "current[1]", "no current"),
    ("hydro", "raybot_full", {"disc.drag_linear[3]": -2.0}, "disc.drag_linear[3]", ">= 0"),
    ("hydro", "raybot_full", {"disc.stall_angle": 2.0}, "disc.stall_angle", "pi/2"),
    ("controller", "raybot_tail", {"frequency_time_constant": 0.0}, "frequency_time_constant", "stay positive"),
    ("controller", "raybot_dive", {"depth.pitch_limit": math.inf}, "depth.pitch_limit", "finite"),
])
def test_configure_refuses_an_unusable_parameter_naming_it_and_its_rule(name, vehicle, changes, refused, rule):
    c = component(name, vehicle)
    with pytest.raises(ParameterValueError, match=rf"parameter '{re.escape(refused)}' = .* refused: .*{re.escape(rule)}") as error:
        configured(c, **changes)
    assert error.value.name == refused


def test_casadi_controller_step_functions_evaluate_the_design_and_refuse_ipopt():
    from raybot_fmu.control import design
    path, _ = vehicle_file("raybot_tail")
    contract = controller_contract(path)
    function = design("lqr", "raybot_tail")
    functions = step_functions(function, contract, DT)
    c = CompiledComponent("CasadiController", contract.ports, functions)
    u, state = np.array([p.start for p in contract.ports if p.causality == "input"]), np.zeros(function.size1_in(2))
    n = len(contract.measurements)
    u[5] = 0.1
    for k in range(30):
        y = c.step(k * DT, DT, u)
        commands, state = (np.array(v).ravel() for v in function(u[:n], u[n:], state, DT))
        np.testing.assert_allclose(y, commands, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(c.get_state()[0], state, rtol=1e-13, atol=1e-15)

    x = ca.MX.sym("x")
    solver = ca.nlpsol("solver", "ipopt", {"x": x, "f": (x - 1) ** 2}, {"print_time": False, "ipopt.print_level": 0})
    ipopt = ca.Function("ipopt_law", [x], [solver(x0=x)["x"]])
    assert "IpStdCInterface.h" in codegen_problem(ipopt)
    assert codegen_problem(function) is None
    n_r, n_c = len(contract.references), len(contract.commands)
    m, r, s, h = ca.MX.sym("m", n), ca.MX.sym("r", n_r), ca.MX.sym("s", 1), ca.MX.sym("dt")
    wrapped = ca.Function("ipopt_controller", [m, r, s, h], [ca.repmat(ipopt(m[0]), n_c, 1), s],
                          ["measurements", "references", "state", "dt"], ["commands", "next_state"])
    with pytest.raises(ContractError, match="IpStdCInterface.h"):
        step_functions(wrapped, contract, DT)
