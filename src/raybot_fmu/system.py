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

That wiring is written once, as a CasADi graph of the four compiled component steps (the same C the FMUs
carry) and of the joint-coordinate kernel (`_step_graph`): `system_step` evaluates it once, `simulate_system`
evaluates CHUNK_STEPS steps in one call (the graph accumulated by CasADi's mapaccum), so no Python runs between
the steps of a chunk; the results are bitwise those of the components' own entry points chained in this order
(tests/test_system_graph.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi
import numpy as np

from . import actuator as act
from . import controller as ctl
from .actuator.model import compiled_step as actuator_kernel, step_substeps
from .actuator.parameters import parameter_values as actuator_parameters
from .compiled import Kernel, loaded
from .controller.parameters import parameter_values as controller_parameters
from .controller.tailbeat import compiled_step as controller_kernel
from .errors import DivergedError, InputValueError, refuse_non_finite
from .hydro import FilterState, HydroModel, compile_hydro
from .hydro.loads import compiled_step as hydro_kernel
from .hydro.parameters import parameter_values as hydro_parameters
from .multibody import BodyState, MultibodyModel, compile_model, initial_state, joint_state
from .multibody.engine import compiled_step as dynamics_kernel, stepped_state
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


CHUNK_STEPS = 64  # system steps per call of the compiled step graph in simulate_system (a multiple of record_every)


def _state_vector(model: SystemModel, state: SystemState) -> np.ndarray:
    """z of a state: the controller's x, the actuator's (servo angle, rate), the hydro's (t, lags), the dynamics'
    (r, q, nu, acceleration, constraint-system cache: 0 = recompute) - the compiled steps' own state vectors."""
    b = state.body
    parts = [np.array(list(vars(state.controller).values()), dtype=float)] if model.controller else []
    if model.actuator:
        parts.append(np.array([state.actuator.servo_angle, state.actuator.servo_rate]))
    cache = np.zeros(dynamics_kernel(model.body).inputs[0].size - 19 * model.body.n_bodies)
    if b.system is not None:
        cache[...] = b.system
    parts += [[state.t], state.filters.lag.ravel(), b.r.ravel(), b.q.ravel(), b.nu.ravel(), b.acceleration.ravel(), cache]
    return np.concatenate(parts)


def _state_sizes(model: SystemModel) -> tuple[int, int, int, int]:
    """Sizes of the controller, actuator, hydro and dynamics parts of z."""
    n_c = controller_kernel(model.controller).inputs[0].size if model.controller else 0
    return n_c, 2 if model.actuator else 0, 1 + 2 * model.body.n_bodies, dynamics_kernel(model.body).inputs[0].size


def _step_graph(model: SystemModel, dt: float, override: bool) -> casadi.Function:
    """(z, references, joint_commands) -> (z+, y): one system step of size dt as a graph of the four compiled component
    steps - the wiring of the module docstring (controller, actuator, hydro, dynamics, each seeing the newest values).
    y = (the dynamics' solver report (4), joint efforts, fluid wrenches (N*6), servo angle, controller commands);
    `override`: the depth-loop commands are the joint_commands input (else that input is unused)."""
    MX, body = casadi.MX, model.body
    N, n_coords = body.n_bodies, body.coords.size
    n_c, n_a, n_h, n_d = _state_sizes(model)
    z = MX.sym("z", n_c + n_a + n_h + n_d)
    refs = MX.sym("references", len(default_references(model)))
    joint_commands = MX.sym("joint_commands", len(model.commanded))
    x_c, x_a, x_h, x_d = casadi.vertsplit(z, list(np.cumsum([0, n_c, n_a, n_h, n_d])))
    r, q, nu = x_d[:3 * N], x_d[3 * N:7 * N], x_d[7 * N:13 * N]
    eta, rate = loaded(body.kernels.coordinates.function)(r, q, nu)  # compiled: the same bits as the VM
    efforts = [MX(0.0)] * n_coords
    parts, servo_command, servo_angle, commands = [], MX(0.0), MX(0.0), MX(0, 1)
    if model.controller:
        i = model.root
        sensed = casadi.vertcat(q[4 * i:4 * i + 4], r[3 * i + 2], nu[6 * i], nu[6 * i + 3:6 * i + 6],
                                *(eta[k] for k in model.commanded), *(rate[k] for k in model.commanded))
        x_c, commands, _ = controller_kernel(model.controller).function(
            x_c, casadi.vertcat(sensed, refs), controller_parameters(model.controller.spec), dt)
        servo_command = commands[0]
        if override:
            commands = casadi.vertcat(servo_command, joint_commands)
        for k, gain, command in zip(model.commanded, model.command_gain, casadi.vertsplit(commands[1:])):
            efforts[k] = efforts[k] + gain * command
        parts.append(x_c)
    if model.actuator:
        actuator = model.actuator
        x_a, y_a, _ = actuator_kernel(actuator, step_substeps(actuator, dt)).function(
            x_a, casadi.vertcat(servo_command, *(eta[k] for k in model.actuated), *(rate[k] for k in model.actuated)),
            actuator_parameters(actuator.spec), dt)
        for j, k in enumerate(model.actuated):
            efforts[k] = efforts[k] + y_a[j]
        servo_angle = y_a[len(model.actuated)]
        parts.append(x_a)
    hydro_inputs = casadi.vertcat(*(casadi.vertcat(r[3 * i:3 * i + 3], q[4 * i:4 * i + 4], nu[6 * i:6 * i + 6])
                                    for i in range(N)))
    x_h, y_h, _ = hydro_kernel(model.hydro).function(x_h, hydro_inputs, hydro_parameters(model.hydro.spec), dt)
    wrenches, efforts = y_h[:6 * N], casadi.vertcat(MX(0, 1), *efforts)
    dynamics = dynamics_kernel(body)
    x_d, report = dynamics.function(x_d, casadi.vertcat(wrenches, efforts), dynamics.inputs[2].copy(), dt)
    return casadi.Function("system_step", [z, refs, joint_commands],
                           [casadi.vertcat(*parts, x_h, x_d), casadi.vertcat(report, efforts, wrenches, servo_angle, commands)])


def _steps_kernel(model: SystemModel, dt: float, steps: int, override: bool) -> Kernel:
    """`steps` system steps of size dt in one call (the step graph accumulated: CasADi's mapaccum) as a Kernel:
    (z, references (steps, n_r), joint commands (steps, n_j)) -> (z after each step (steps, n_z), y of each step
    (steps, n_y)) - numpy rows are CasADi's columns; kept on the body model."""
    def build():
        function = _step_graph(model, dt, override)
        if steps > 1:
            function = function.mapaccum("system_steps", steps)
        return Kernel(function, [(function.numel_in(0),), (steps, function.size1_in(1)), (steps, function.size1_in(2))],
                      [(steps, function.size1_out(0)), (steps, function.size1_out(1))])
    return model.body._kept(f"_system_steps_{dt!r}_{steps}_{override}", build)


def _checked_inputs(model: SystemModel, state: SystemState, starts, references: np.ndarray, dt: float,
                    joint_commands=None) -> None:
    """InputValueError naming the first unusable input of the steps from the times `starts`: dt, the state at the
    first, each step's references (steps, n_r) and joint commands (steps, n_j)."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputValueError("dt", state.t, f"step size must be positive and finite, got {dt}")
    b = state.body
    refuse_non_finite(model.body.body_names, state.t, {"r": b.r, "q": b.q, "nu": b.nu})
    refuse_non_finite(model.hydro.names, state.t, {"lag": state.filters.lag})
    n_r = len(model.controller.reference_names) if model.controller else 0
    if references.shape[1] != n_r:
        raise ValueError(f"expected {n_r} references, got {references.shape[1]}")
    for values, names in ((references, model.controller.reference_names if model.controller else ()),
                          (joint_commands, model.controller.command_names[1:] if model.controller else ())):
        bad = np.argwhere(~np.isfinite(values)) if values is not None else ()
        if len(bad):
            step, k = bad[0]
            raise InputValueError(names[k], starts[step], f"must be finite, got {values[step, k]}")


def _after(model: SystemModel, t: float, z: np.ndarray, y: np.ndarray, dt: float) -> SystemState:
    """The SystemState after the step from t whose outputs are z+ and y (_step_graph); DivergedError naming the
    body whose loads or state are no longer finite."""
    body, N = model.body, model.body.n_bodies
    n_c, n_a, n_h, _ = _state_sizes(model)
    start, t = t, t + dt
    report, rest = y[:4], y[4:]
    efforts, wrenches = rest[:body.coords.size], rest[body.coords.size:body.coords.size + 6 * N].reshape(N, 6)
    finite = np.isfinite(wrenches).all(axis=1)
    if not finite.all():  # a finite state whose loads overflow: the run is blowing up
        raise DivergedError(model.hydro.names[int(np.argmin(finite))], start, dt)
    new_body = stepped_state(body, z[n_c + n_a + n_h:], report, t, dt)
    tail = rest[body.coords.size + 6 * N:]
    return SystemState(
        t, new_body, FilterState(z[n_c + n_a + 1:n_c + n_a + n_h].reshape(N, 2).copy()),
        act.ActuatorState(float(z[n_c]), float(z[n_c + 1])) if model.actuator else None,
        ctl.ControllerState(*z[:n_c].tolist()) if model.controller else None,
        efforts.copy(), wrenches.copy(), float(tail[0]), tail[1:].copy())


def system_step(model: SystemModel, state: SystemState, references, dt: float, joint_commands=None) -> SystemState:
    """Advance the whole vehicle by dt (order: controller, actuator, hydro, dynamics; one evaluation of the compiled
    step graph). `joint_commands` (one per depth-loop joint, the controller's unit) replaces the depth loop's
    commands: open-loop excitation."""
    references = np.asarray(references, dtype=float).reshape(-1)
    commands = None if joint_commands is None else np.broadcast_to(
        np.asarray(joint_commands, dtype=float), (len(model.commanded),))
    _checked_inputs(model, state, [state.t], references.reshape(1, -1), dt,
                    None if commands is None else commands.reshape(1, -1))
    kernel = _steps_kernel(model, float(dt), 1, commands is not None)
    z, y = kernel(_state_vector(model, state), references, 0.0 if commands is None else commands)
    return _after(model, state.t, z[0], y[0], dt)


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
    n_steps = int(round((t_end - state.t) / dt))
    chunk = 1 if observe is not None else record_every * max(1, CHUNK_STEPS // record_every)
    for first in range(0, n_steps, chunk):
        steps = min(chunk, n_steps - first)
        starts = [state.t]
        for _ in range(steps - 1):
            starts.append(starts[-1] + dt)
        r_t = np.array([refs(t) if callable(refs) else refs for t in starts], dtype=float).reshape(steps, -1)
        j_t = None if joint_commands is None else np.array([np.broadcast_to(joint_commands(t), model.commanded.shape)
                                                           for t in starts], dtype=float)
        _checked_inputs(model, state, starts, r_t, dt, j_t)
        kernel = _steps_kernel(model, float(dt), steps, j_t is not None)
        z, y = kernel(_state_vector(model, state), r_t, 0.0 if j_t is None else j_t)
        if not (np.isfinite(z).all() and np.isfinite(y).all()):  # again step by step: the first non-finite
            for k in range(steps):                               # step raises naming its body and time
                state = system_step(model, state, r_t[k], dt, None if j_t is None else j_t[k])
        converged, residual = y[:, 3] != 0.0, y[:, 1]
        unconverged += int(np.count_nonzero(~converged))
        if residual.max() > worst:
            k = int(np.argmax(residual))
            worst, worst_time = float(residual[k]), starts[k] + dt
        for k in range(steps):
            if (first + k + 1) % record_every == 0 or k == steps - 1:
                state_k = _after(model, starts[k], z[k], y[k], dt)
                if (first + k + 1) % record_every == 0:
                    record(state_k)
        state = state_k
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
