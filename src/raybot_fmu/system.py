"""The whole vehicle without FMI: the monolithic reference the co-simulation must converge to.

One step of size h from t, in the order of the co-simulation's Gauss-Seidel sweep
(controller -> actuator -> hydro -> dynamics), each part seeing the newest values of the others:

  1. controller: measurements of the root body and joints at t  -> commands at t + h
  2. actuator:   servo command, tail joint angles/rates at t     -> hinge torques at t + h
  3. hydro:      body poses and velocities at t                  -> fluid wrenches
  4. dynamics:   wrenches and joint efforts                      -> body state at t + h

Joint efforts: the actuator's hinge torques on its joints, plus the controller's depth-loop commands
(an effort, or a rest angle of the joint's own stiffness: u = D1 * angle, so the joint spring pulls
towards the commanded angle, a compliant position servo).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import actuator as act
from . import controller as ctl
from .errors import DivergedError
from .hydro import FilterState, HydroModel, compile_hydro, fluid_wrenches
from .multibody import BodyState, MultibodyModel, compile_model, initial_state, joint_state, step
from .spec import VehicleSpec


@dataclass(frozen=True)
class SystemModel:
    """The four compiled parts and how their signals map onto each other."""

    spec: VehicleSpec
    body: MultibodyModel
    hydro: HydroModel
    actuator: act.ActuatorModel | None
    controller: ctl.ControllerModel | None
    root: int  # index of the body the controller measures
    actuated: np.ndarray  # coordinate index of each actuator joint
    commanded: np.ndarray  # coordinate index of each controller depth-loop joint
    command_gain: np.ndarray  # effort per unit command of each depth-loop joint (1, or D1 for "angle")


@dataclass(frozen=True)
class SystemState:
    t: float
    body: BodyState
    filters: FilterState
    actuator: act.ActuatorState | None
    controller: ctl.ControllerState | None
    efforts: np.ndarray = field(default_factory=lambda: np.zeros(0))  # joint efforts of the last step
    wrenches: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # fluid wrenches of the last step
    servo_angle: float = 0.0
    commands: np.ndarray = field(default_factory=lambda: np.zeros(0))


def compile_system(spec: VehicleSpec) -> SystemModel:
    body = compile_model(spec)
    coord = {n: i for i, n in enumerate(body.coordinate_names)}
    actuator = act.compile_actuator(spec.actuator) if spec.actuator is not None else None
    controller = ctl.compile_controller(spec.controller) if spec.controller is not None else None
    actuated = np.array([coord[j] for j in actuator.spec.joints] if actuator else [], dtype=int)
    depth_joints = controller.command_names[1:] if controller else ()
    commanded = np.array([coord[n.removesuffix(".command")] for n in depth_joints], dtype=int)
    angle_output = controller is not None and controller.spec.depth.output == "angle"
    gain = body.coords.stiffness[commanded] if angle_output else np.ones(len(commanded))
    root = spec.body_index(spec.root) if spec.root else 0
    return SystemModel(spec, body, compile_hydro(spec), actuator, controller, root, actuated, commanded, gain)


def spring_setpoint_effort(stiffness, rest_angle):
    """u = D1 eta_c: with the joint's own spring -D1 eta it gives -D1 (eta - eta_c), joint frame.

    The rule of a depth-loop "angle" command (command_gain = D1 above); RigidBodyDynamics.fmu applies
    it to its <joint>.rest_angle inputs."""
    return stiffness * rest_angle


def initial_system_state(model: SystemModel) -> SystemState:
    body = initial_state(model.body, model.spec)
    return SystemState(
        t=0.0, body=body, filters=FilterState.zeros(model.hydro),
        actuator=act.initial_state(model.actuator) if model.actuator else None,
        controller=ctl.initial_state(model.controller) if model.controller else None,
        efforts=np.zeros(model.body.coords.size), wrenches=np.zeros((model.body.n_bodies, 6)),
        servo_angle=act.initial_state(model.actuator).servo_angle if model.actuator else 0.0)


def measurements(model: SystemModel, body: BodyState, eta, rate) -> np.ndarray:
    """Controller inputs: root quaternion, z, forward speed, body rates, then depth-joint angles and rates."""
    i = model.root
    return np.concatenate([body.q[i], [body.r[i, 2], body.nu[i, 0]], body.nu[i, 3:],
                           eta[model.commanded], rate[model.commanded]])


def system_step(model: SystemModel, state: SystemState, references, dt: float, joint_commands=None) -> SystemState:
    """Advance the whole vehicle by dt (order: controller, actuator, hydro, dynamics). `joint_commands`
    (one per depth-loop joint, the controller's unit) replaces the depth loop's commands: open-loop excitation."""
    t = state.t
    eta, rate = joint_state(model.body, state.body)
    efforts = np.zeros(model.body.coords.size)
    servo_command, controller_state, commands = 0.0, state.controller, np.zeros(0)
    if model.controller:
        controller_state, commands = ctl.controller_step(
            model.controller, state.controller, measurements(model, state.body, eta, rate), references, dt, t)
        servo_command = commands[0]
        if joint_commands is not None:
            commands = np.concatenate([[servo_command], np.broadcast_to(joint_commands, commands[1:].shape)])
        efforts[model.commanded] += model.command_gain * commands[1:]
    actuator_state, servo_angle = state.actuator, state.servo_angle
    if model.actuator:
        actuator_state, out = act.actuator_step(model.actuator, state.actuator, servo_command,
                                                eta[model.actuated], rate[model.actuated], dt, t)
        efforts[model.actuated] += out.hinge_torques
        servo_angle = out.servo_angle
    b = state.body
    wrenches, filters = fluid_wrenches(model.hydro, t, b.r, b.q, b.v, b.w, state.filters, dt)
    finite = np.isfinite(wrenches).all(axis=1)
    if not finite.all():  # a finite state whose loads overflow: the run is blowing up
        raise DivergedError(model.hydro.names[int(np.argmin(finite))], t, dt)
    body = step(model.body, b, wrenches, efforts, dt)
    return SystemState(t + dt, body, filters, actuator_state, controller_state, efforts, wrenches,
                       servo_angle, np.asarray(commands, dtype=float))


def default_references(model: SystemModel) -> np.ndarray:
    """The vehicle file's controller references (empty without a controller)."""
    return ctl.default_references(model.controller) if model.controller else np.zeros(0)


def simulate_system(model: SystemModel, t_end: float, dt: float | None = None, references=None,
                    record_every: int = 1, state: SystemState | None = None,
                    joint_commands=None, observe=None) -> dict[str, np.ndarray]:
    """Run the monolithic system; `references` is an array or a function of t; `joint_commands` (a function
    of t, optional) overrides the depth-loop joints' commands (system_step). Returns sampled signals:
    time, r (k, N, 3), q (k, N, 4), nu (k, N, 6), eta, eta_dot (k, n_coords), efforts, servo_angle, and the joint
    solver's report over every step: unconverged_steps (how many stopped at the iteration limit),
    worst_residual (the largest position residual [m or rad]) and its time worst_time. `observe(t, r, q)`, if
    given, is called after every step (the live viewer)."""
    dt = model.body.time_step if dt is None else dt
    state = initial_system_state(model) if state is None else state
    refs = default_references(model) if references is None else references
    out = {k: [] for k in ("time", "r", "q", "nu", "eta", "eta_dot", "efforts", "servo_angle")}

    def record(s):
        eta, rate = joint_state(model.body, s.body)
        for key, value in (("time", s.t), ("r", s.body.r), ("q", s.body.q), ("nu", s.body.nu), ("eta", eta),
                           ("eta_dot", rate), ("efforts", s.efforts), ("servo_angle", s.servo_angle)):
            out[key].append(np.copy(value))

    record(state)
    unconverged, worst, worst_time = 0, 0.0, state.t
    for k in range(int(round((t_end - state.t) / dt))):
        r_t = refs(state.t) if callable(refs) else refs
        state = system_step(model, state, r_t, dt, None if joint_commands is None else joint_commands(state.t))
        unconverged += not state.body.converged
        if state.body.position_residual > worst:
            worst, worst_time = state.body.position_residual, state.t
        if (k + 1) % record_every == 0:
            record(state)
        if observe is not None:
            observe(state.t, state.body.r, state.body.q)
    result = {k: np.array(v) for k, v in out.items()}
    result.update(unconverged_steps=unconverged, worst_residual=worst, worst_time=worst_time)
    return result


def pose_columns(body_names, coordinate_names, out) -> dict[str, np.ndarray]:
    """simulate_system's samples `out` as named columns: time; per body <body>.x, .y, .z (origin, inertial, m) and
    .qw, .qx, .qy, .qz (body to inertial); per joint coordinate <coordinate>.angle -- the `run` CSV's naming, which
    the viewer reads (viewer/recording.py)."""
    columns = {"time": out["time"]}
    for i, body in enumerate(body_names):
        for key, labels in (("r", ("x", "y", "z")), ("q", ("qw", "qx", "qy", "qz"))):
            columns.update({f"{body}.{label}": out[key][:, i, k] for k, label in enumerate(labels)})
    columns.update({f"{coordinate}.angle": out["eta"][:, k] for k, coordinate in enumerate(coordinate_names)})
    return columns
