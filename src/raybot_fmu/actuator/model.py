"""The compiled actuator, its state, and one step: servo dynamics loaded by the tendon / shear drive.

Ports (names in `model.input_names` / `model.output_names`, in vector order):
inputs  servo_command [rad], <joint>.angle [rad] and <joint>.rate [rad/s] per driven hinge;
outputs <joint>.torque [N m] per driven hinge (about the hinge axis, on the child; the parent gets the
        reaction), servo_angle [rad], servo_rate [rad/s], servo_torque [N m] (motor torque on the shaft),
        <route>.tension [N] per tendon (or rack.force [N]), base_wrench[1..6] = (F, M) [N, N m] on the base
        body in its own frame about its origin.
The tendon/shear forces are internal to the vehicle: applied as hinge couples they are exact (same
generalized forces), and the base wrench (0, -tau_1 a_1) is the reaction of hinge 1 already contained in
applying tau_1 as a joint effort -- use one or the other, not both.

The step (`actuator_update`) is written once with numpy on numbers or traced symbols and evaluated only
compiled: n symplectic-Euler servo sub-steps unrolled into one Function with the parameters
(`parameters.py`) as a vector. `actuator_step` evaluates the Function of n = ceil(dt / max_substep) for
its dt (the arithmetic of a Python loop of n sub-steps); the FMU (`step_functions`) fixes n from the
vehicle's time step, which is its internal step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..compiled import Kernel, KeepsCompiled, Recipe, flat_kernel, loaded, whole_step
from ..errors import InputValueError
from ..spatial import as_array, clip, less, where
from .parameters import parameter_rules, parameter_values, parameters, with_parameters
from .params import ActuatorSpec
from .rack_pinion import ShearDrive, compile_shear_drive, shear_forces
from .servo import mechanical_stop, motor_torque, rate_limit, shaft_acceleration
from .tendon import Chain, TendonGeometry, chain_poses, compile_chain, compile_tendon, hinge_axes, tendon_forces


@dataclass(frozen=True)
class ActuatorModel(KeepsCompiled):
    """Immutable compiled actuator; `max_substep` is the largest stable internal step [s] (a traced
    expression when the spec's values are symbols)."""

    spec: ActuatorSpec
    chain: Chain
    mechanism: TendonGeometry | ShearDrive
    max_substep: float
    base_coordinates: int  # leading coordinates of the joint on the base body (1 hinge, 2 universal)
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]


@dataclass(frozen=True)
class ActuatorState:
    """Servo shaft angle [rad] and rate [rad/s]: the whole changing state."""

    servo_angle: float
    servo_rate: float


@dataclass(frozen=True)
class ActuatorOutputs:
    hinge_torques: np.ndarray  # (n,) N m
    servo_angle: float
    servo_rate: float
    servo_torque: float
    tensions: np.ndarray  # (routes,) N, or (1,) rack force
    base_wrench: np.ndarray  # (6,) base frame, about the base origin

    def vector(self) -> np.ndarray:
        """Outputs in the order of `model.output_names`."""
        return np.concatenate([self.hinge_torques, [self.servo_angle, self.servo_rate, self.servo_torque],
                               self.tensions, self.base_wrench])


def stable_substep(servo, k_mech, c_mech):
    """0.5 min(sqrt(J / k_eff), J / c_eff), k_eff = tau_s / band + k_mech, c_eff = tau_s / omega_0 + b + c_mech:
    a quarter of the explicit (symplectic Euler) limits h < 2 / omega_n and h < 2 J / C [s]."""
    k_eff = servo.stall_torque / servo.proportional_band + k_mech
    c_eff = servo.stall_torque / servo.no_load_speed + servo.friction + c_mech
    a, b = np.sqrt(servo.inertia / k_eff), servo.inertia / c_eff
    return 0.5 * where(less(b, a), b, a)


def compile_actuator(spec: ActuatorSpec) -> ActuatorModel:
    """The model of a spec whose values are numbers or traced symbols (geometry and switches: numbers)."""
    chain = compile_chain(spec.hinges)
    servo = spec.servo
    if spec.kind == "tendon":
        mech = compile_tendon(spec.tendon, chain, servo)
        arm2 = float(np.sum([r.horn @ r.horn for r in spec.tendon.routes]))  # |dL/dtheta| <= |h|
        k_mech, c_mech = mech.stiffness * arm2, mech.damping * arm2
        force_names = tuple(f"{r.name}.tension" for r in spec.tendon.routes)
    else:
        mech = compile_shear_drive(spec.rack_pinion)
        k_mech, c_mech = mech.stiffness @ mech.ratio**2, mech.damping @ mech.ratio**2
        force_names = ("rack.force",)
    joints = spec.joints
    inputs = ("servo_command",) + tuple(f"{j}.angle" for j in joints) + tuple(f"{j}.rate" for j in joints)
    outputs = (tuple(f"{j}.torque" for j in joints) + ("servo_angle", "servo_rate", "servo_torque")
               + force_names + tuple(f"base_wrench[{i}]" for i in range(1, 7)))
    base_coordinates = 2 if spec.hinges[0].massless_child else 1
    return ActuatorModel(spec, chain, mech, stable_substep(servo, k_mech, c_mech), base_coordinates, inputs, outputs)


def initial_state(model: ActuatorModel) -> ActuatorState:
    return ActuatorState(model.spec.servo.initial, 0.0)


def substeps(model: ActuatorModel, dt: float) -> int:
    """The servo sub-steps of a step dt: ceil(dt / max_substep), at least 1 (numeric model)."""
    return max(1, math.ceil(dt / model.max_substep - 1e-9))


def mechanism_forces(model: ActuatorModel, theta, omega, q, qdot):
    """(hinge torques tau_k, servo load tau_L, tensions) of the tendon routes or of the shear drive."""
    if isinstance(model.mechanism, TendonGeometry):
        return tendon_forces(model.mechanism, theta, omega, q, qdot)
    return shear_forces(model.mechanism, theta, omega, q, qdot)


def actuator_update(model: ActuatorModel, n: int, x, u, dt):
    """(x+ = (theta, omega), outputs in `output_names` order) after dt: n symplectic-Euler servo sub-steps
    with the joints extrapolated, q(t + s) = q + qdot s; outputs at t + dt. x, u: numbers or traced symbols."""
    theta, omega = x
    k = len(model.spec.joints)
    command, q, qdot = u[0], as_array(u[1:1 + k]), as_array(u[1 + k:1 + 2 * k])
    servo = model.spec.servo
    n_forces = len(model.output_names) - k - 9
    if not model.spec.enabled:
        return [theta, omega], [0.0] * k + [theta, 0.0, 0.0] + [0.0] * (n_forces + 6)
    target = clip(command, -servo.travel, servo.travel)
    if servo.model == "ideal":
        theta, omega = target, (target - theta) / dt
    else:
        h = dt / n
        for i in range(n):
            load = mechanism_forces(model, theta, omega, q + qdot * as_array(i * h), qdot)[1]
            omega = rate_limit(servo, omega + h * shaft_acceleration(servo, motor_torque(servo, target, theta, omega),
                                                                     omega, load))
            theta, omega = mechanical_stop(servo, theta + h * omega, omega)
    q_end = q + qdot * as_array(dt)
    torques, load, tensions = mechanism_forces(model, theta, omega, q_end, qdot)
    axes = hinge_axes(model.chain, chain_poses(model.chain, q_end)[0])
    drive = motor_torque(servo, target, theta, omega) if servo.model == "dc_motor" else load
    n0 = model.base_coordinates  # reaction of the base joint's couples sum_k tau_k e_k (e_k in the base frame)
    moment = -(torques[:n0] @ axes[:n0])
    return [theta, omega], [*torques, theta, omega, drive, *tensions, 0.0, 0.0, 0.0, *moment]


def step_functions(spec: ActuatorSpec, time_step: float, n: int | None = None):
    """The actuator's StepFunctions: x = (theta, omega), u = servo command, joint angles, joint rates, y = the
    outputs, p = `parameters(spec)`; h_max = the vehicle's time step, over which n (default
    ceil(time_step / max_substep), from the file's values) sub-steps are unrolled. configure refuses
    parameters whose stable sub-step is shorter than time_step / n."""
    model = compile_actuator(spec)
    table = parameters(spec)
    n = substeps(model, time_step) if n is None else n

    def symbolic_model(p):
        return compile_actuator(with_parameters(spec, dict(zip((q.name for q in table), p))))

    def configure(p):
        sub_stepped = spec.enabled and spec.servo.model == "dc_motor"
        stable = 1 - less(symbolic_model(p).max_substep * (1.0 + 1e-9), time_step / n) if sub_stepped else 1.0
        y0 = [0.0] * len(spec.joints) + [spec.servo.initial] + [0.0] * (len(model.output_names) - len(spec.joints) - 1)
        return [spec.servo.initial, 0.0], y0, time_step, parameter_rules(spec, p, stable)

    def step(x, u, p, h):
        return actuator_update(symbolic_model(p), n, x, u, h)

    return whole_step("tendon_servo_actuator", table, 2, len(model.input_names), configure, step)


def compiled_step(model: ActuatorModel, n: int) -> Kernel:
    """The model's whole step with n sub-steps compiled, kept on it (p: parameter_values(model.spec))."""
    return model._kept(f"_compiled_step_{n}",
                       lambda: flat_kernel(loaded(Recipe(step_functions, (model.spec, n * model.max_substep, n))).step))


def step_substeps(model: ActuatorModel, dt: float) -> int:
    """The sub-steps of the compiled step of size dt: substeps(model, dt) for the DC motor, else 1."""
    return substeps(model, dt) if model.spec.servo.model == "dc_motor" else 1


def _check_inputs(model: ActuatorModel, command, q, qdot, dt, t) -> None:
    values = np.concatenate([[command], q, qdot])
    if values.shape != (len(model.input_names),):
        raise ValueError(f"expected {len(model.spec.joints)} joint angles and rates, got {len(q)} and {len(qdot)}")
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputValueError(model.input_names[i], t, f"must be finite, got {values[i]}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputValueError("dt", t, f"step size must be positive and finite, got {dt}")


def actuator_step(model: ActuatorModel, state: ActuatorState, command: float, joint_angles, joint_rates,
                  dt: float, t: float) -> tuple[ActuatorState, ActuatorOutputs]:
    """Advance the servo over [t, t+dt] (the compiled `actuator_update` with ceil(dt / max_substep) sub-steps,
    parameters from the model's spec); outputs at t+dt."""
    q = np.asarray(joint_angles, dtype=float).reshape(-1)
    qdot = np.asarray(joint_rates, dtype=float).reshape(-1)
    _check_inputs(model, float(command), q, qdot, dt, t)
    step = compiled_step(model, step_substeps(model, dt))
    x, y, _ = step([state.servo_angle, state.servo_rate], np.concatenate([[command], q, qdot]),
                   model._kept("_compiled_parameters", lambda: parameter_values(model.spec)), dt)
    k, m = len(q), len(model.output_names) - len(q) - 9
    return ActuatorState(float(x[0]), float(x[1])), ActuatorOutputs(
        y[:k].copy(), float(y[k]), float(y[k + 1]), float(y[k + 2]), y[k + 3:k + 3 + m].copy(), y[k + 3 + m:].copy())
