"""The monolithic system step as one graph of the four compiled component steps (system._step_graph): bitwise the
components' own entry points chained in the module docstring's order; simulate_system's chunks of many steps
bitwise the step-by-step run; unusable inputs and a diverging run named."""

import math

import numpy as np
import pytest

from raybot_fmu import actuator as act
from raybot_fmu import controller as ctl
from raybot_fmu.errors import DivergedError, InputValueError
from raybot_fmu.hydro import fluid_wrenches
from raybot_fmu.multibody import joint_state, step
from raybot_fmu.system import (compile_system, default_references, initial_system_state, measurements,
                               simulate_system, system_step)
from raybot_fmu.vehicle import load_vehicle

MODEL = compile_system(load_vehicle("raybot_tail"))
DT = 2e-3


def chained(model, state, references, dt, joint_commands=None):
    """One system step from the physics packages' own entry points: controller, actuator, hydro, dynamics."""
    eta, rate = joint_state(model.body, state.body)
    efforts = np.zeros(model.body.coords.size)
    controller, commands = ctl.controller_step(model.controller, state.controller,
                                               measurements(model, state.body, eta, rate), references, dt, state.t)
    if joint_commands is not None:
        commands = np.concatenate([commands[:1], np.broadcast_to(joint_commands, commands[1:].shape)])
    efforts[model.commanded] += model.command_gain * commands[1:]
    actuator, out = act.actuator_step(model.actuator, state.actuator, commands[0], eta[model.actuated],
                                      rate[model.actuated], dt, state.t)
    efforts[model.actuated] += out.hinge_torques
    b = state.body
    wrenches, filters = fluid_wrenches(model.hydro, state.t, b.r, b.q, b.v, b.w, state.filters, dt)
    return step(model.body, b, wrenches, efforts, dt), filters, actuator, controller, efforts, wrenches, out.servo_angle


def test_the_system_step_equals_the_components_own_steps_chained_bitwise():
    state, chain, refs = initial_system_state(MODEL), initial_system_state(MODEL), default_references(MODEL)
    for k in range(60):
        references = refs * (1.0 + 0.01 * k)  # changing references reach the controller in their step
        state = system_step(MODEL, state, references, DT)
        body, filters, actuator, controller, efforts, wrenches, servo = chained(MODEL, chain, references, DT)
        chain = type(state)(chain.t + DT, body, filters, actuator, controller, efforts, wrenches, servo)
        for ours, theirs in ((state.body.r, body.r), (state.body.q, body.q), (state.body.nu, body.nu),
                             (state.filters.lag, filters.lag), (state.efforts, efforts), (state.wrenches, wrenches)):
            assert np.array_equal(ours, theirs)
        assert (state.actuator, state.controller, state.servo_angle, state.t) == (actuator, controller, servo, chain.t)
        assert (state.body.iterations, state.body.converged) == (body.iterations, body.converged)
    assert np.abs(state.body.nu).max() > 1e-3  # it swims: the comparison saw a moving tail


@pytest.mark.parametrize("every", [1, 7, 64, 100])
def test_simulate_system_in_chunks_equals_the_step_by_step_run_bitwise(every):
    refs = lambda t: default_references(MODEL) * (1.0 + 0.5 * math.sin(3.0 * t))
    out = simulate_system(MODEL, 0.25, DT, refs, record_every=every)  # 125 steps: a partial last chunk
    state, rows = initial_system_state(MODEL), [initial_system_state(MODEL)]
    for k in range(125):
        state = system_step(MODEL, state, refs(state.t), DT)
        if (k + 1) % every == 0:
            rows.append(state)
    assert np.array_equal(out["time"], [s.t for s in rows])
    assert np.array_equal(out["r"], [s.body.r for s in rows]) and np.array_equal(out["nu"], [s.body.nu for s in rows])
    assert np.array_equal(out["efforts"], [s.efforts for s in rows])
    assert np.array_equal(out["servo_angle"], [s.servo_angle for s in rows])


def test_joint_commands_replace_the_depth_loop_in_the_graph_as_in_the_chain():
    model = compile_system(load_vehicle("raybot_dive"))  # its depth loop commands a rest angle of one joint
    assert len(model.commanded) == 1
    state = chain = initial_system_state(model)
    for _ in range(5):
        state = system_step(model, state, default_references(model), 1e-3, joint_commands=0.1)
        body, *_ , efforts, _, _ = chained(model, chain, default_references(model), 1e-3, joint_commands=0.1)
        chain = state
        assert np.array_equal(state.efforts, efforts) and np.array_equal(state.body.r, body.r)


def test_a_non_finite_reference_is_named_with_its_time():
    names = MODEL.controller.reference_names
    refs = lambda t: np.where(np.arange(len(names)) == 1, np.nan if t > 0.051 else 0.3, default_references(MODEL))
    with pytest.raises(InputValueError, match=rf"input '{names[1]}' at t = 0.052 s: must be finite, got nan"):
        simulate_system(MODEL, 0.2, DT, refs, record_every=10)


def test_a_diverging_run_names_the_body_and_the_step():
    model = compile_system(load_vehicle("raybot_tail"))
    state = initial_system_state(model)
    body = state.body
    fast = type(body)(body.t, body.r, body.q, body.nu + 1e154, body.acceleration)  # loads overflow at once
    with pytest.raises(DivergedError, match=r"body '.*' at t = 0 s"):
        simulate_system(model, 0.1, DT, state=type(state)(**{**vars(state), "body": fast}), record_every=10)
