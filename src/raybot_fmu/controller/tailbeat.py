"""Tailbeat controller: a phase oscillator for the servo command, with heading, speed and depth loops.

Command  c = clip(b + A sin(phi), +-command_limit),  phi_dot = 2 pi f.
f, A and b follow their targets through critically damped second-order filters
x_ddot = (r - x)/tau^2 - 2 x_dot/tau, so c and c_dot stay continuous when a reference steps.
Targets: f from frequency_ref (or the speed loop), A from amplitude_ref, b from bias_ref plus the heading
loop. The depth loop maps depth error -> pitch reference -> fin angle -> joint-coordinate angle or effort commands.

Vectors (the FMU layer builds its ports from these names, in this order):
measurements: qw, qx, qy, qz (central body, body -> inertial), z [m] (inertial, depth = -z),
              forward_speed [m/s] (body x), wx, wy, wz [rad/s] (body angular velocity, body frame),
              then <joint>.angle [rad], <joint>.rate [rad/s] for each depth-loop joint;
references:   frequency_ref [Hz], amplitude_ref [rad], bias_ref [rad], speed_ref [m/s],
              heading_ref [rad], depth_ref [m];
commands:     servo_command [rad], then <joint>.command per depth-loop joint ([rad] for output = "angle",
              [N m] for output = "effort").

The step is written once with numpy on scalars that may be traced CasADi symbols (`tailbeat_update`:
branches on values are `where`, wrap and phase use fmod) and evaluated only compiled: the parameters
(`parameters.py`) enter it as a vector, so the TailbeatController FMU and `controller_step` run the same
Function (`step_functions`). Structure is fixed when it is built: which loops are on, the depth output
and joints, and which of the three filters smooth (time constant > 0 in the vehicle file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import casadi
import numpy as np

from ..compiled import Kernel, KeepsCompiled, Recipe, flat_kernel, loaded, whole_step
from ..errors import InputValueError
from ..spatial import clip, less, quat_normalize, quat_to_euler, sign, where
from .parameters import FILTERS, parameter_rules, parameter_values, parameters, with_parameters
from .params import ControllerSpec

BODY_MEASUREMENTS = ("qw", "qx", "qy", "qz", "z", "forward_speed", "wx", "wy", "wz")
REFERENCE_NAMES = ("frequency_ref", "amplitude_ref", "bias_ref", "speed_ref", "heading_ref", "depth_ref")
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ControllerModel(KeepsCompiled):
    spec: ControllerSpec
    measurement_names: tuple[str, ...]
    reference_names: tuple[str, ...]
    command_names: tuple[str, ...]


@dataclass(frozen=True)
class ControllerState:
    """Oscillator phase [rad]; smoothed f [Hz], A, b [rad] with their rates; loop integrators."""

    phase: float = 0.0
    frequency: float = 0.0
    frequency_rate: float = 0.0
    amplitude: float = 0.0
    amplitude_rate: float = 0.0
    bias: float = 0.0
    bias_rate: float = 0.0
    heading_integral: float = 0.0  # rad s
    speed_integral: float = 0.0  # m
    depth_integral: float = 0.0  # m s


N_STATE = len(fields(ControllerState))


def compile_controller(spec: ControllerSpec) -> ControllerModel:
    joints = spec.depth.joints if spec.depth.enabled else ()
    measurements = BODY_MEASUREMENTS + tuple(f"{j}.angle" for j in joints) + tuple(f"{j}.rate" for j in joints)
    return ControllerModel(spec, measurements, REFERENCE_NAMES, ("servo_command",) + tuple(f"{j}.command" for j in joints))


def initial_state(model: ControllerModel) -> ControllerState:
    """At rest at the vehicle file's default references: no transient at start-up."""
    s = model.spec
    return ControllerState(frequency=s.frequency, amplitude=s.amplitude, bias=s.bias)


def default_references(model: ControllerModel) -> np.ndarray:
    """The vehicle file's reference values, in `reference_names` order (FMU start values)."""
    s = model.spec
    return np.array([s.frequency, s.amplitude, s.bias, s.speed.speed, s.heading.heading, s.depth.depth])


def wrap_angle(x):
    """x mapped to [-pi, pi): Python's (x + pi) % 2 pi - pi, as fmod plus 2 pi where negative (traceable)."""
    return modulo(x + math.pi, TWO_PI) - math.pi


def modulo(x, period: float):
    """x mod period in [0, period) with Python's float % arithmetic (fmod, + period where negative)."""
    r = casadi.fmod(x, period) if isinstance(x, casadi.SX) else math.fmod(x, period)
    return where(less(r, 0.0), r + period, r)


def smooth(x, v, r, tau, h, smoothed: bool):
    """Exact step of x_ddot = (r - x)/tau^2 - 2 x_dot/tau over h: e = x - r, a = v + e/tau,
    e(h) = (e + a h) E, v(h) = (v - a h/tau) E, E = exp(-h/tau); also int_0^h e dt. Unsmoothed (tau = 0): x = r."""
    if not smoothed:
        return r, 0.0, 0.0
    e, E = x - r, np.exp(-h / tau)
    a = v + e / tau
    integral = e * tau * (1.0 - E) + a * (tau * tau * (1.0 - E) - tau * h * E)
    return r + (e + a * h) * E, (v - a * h / tau) * E, integral


def _integrate(integral, error, dt, saturated_side):
    """Conditional integration (anti-windup): I += e dt unless the output is saturated in e's direction."""
    return where(less(0.0, saturated_side * error), integral, integral + error * dt)


def tailbeat_update(spec: ControllerSpec, smoothed, x, m, r, dt):
    """(state x+ (N_STATE,), commands) after dt from state x, measurements m and references r (arrays of
    numbers or traced symbols): phi += 2 pi int f dt, filters exact, integrators explicit; commands at t+dt.
    spec's values may be traced symbols (with_parameters); its switches and `smoothed` fix the structure."""
    phase, f0, fd0, a0, ad0, b0, bd0, i_heading, i_speed, i_depth = x
    f_ref, a_ref, b_ref, speed_ref, heading_ref, depth_ref = r
    roll, pitch, yaw = quat_to_euler(quat_normalize(m[None, 0:4])[0])
    depth, speed, (_, wy, wz) = -m[4], m[5], m[6:9]
    cos_pitch = np.cos(pitch)
    yaw_rate = (wy * np.sin(roll) + wz * np.cos(roll)) / where(less(cos_pitch, 1e-6), 1e-6, cos_pitch)  # Fossen zyx
    pitch_rate = wy * np.cos(roll) - wz * np.sin(roll)

    f_target = clip(f_ref, 0.0, spec.max_frequency)
    if spec.speed.enabled:
        e = speed_ref - speed
        raw = speed_ref / spec.speed.stride + spec.speed.kp * e + spec.speed.ki * i_speed
        f_target = clip(raw, 0.0, spec.max_frequency)
        i_speed = _integrate(i_speed, e, dt, sign(raw - f_target))

    b_target = b_ref
    if spec.heading.enabled:
        h = spec.heading
        e = wrap_angle(heading_ref - yaw)
        raw = b_ref + h.kp * e + h.ki * i_heading - h.kd * yaw_rate
        b_target = clip(raw, -h.bias_limit, h.bias_limit)
        i_heading = _integrate(i_heading, e, dt, sign(h.ki) * sign(raw - b_target))
    b_target = clip(b_target, -spec.command_limit, spec.command_limit)
    a_target = clip(a_ref, 0.0, spec.amplitude_limit)

    depth_commands = []
    if spec.depth.enabled:
        d = spec.depth
        e = depth_ref - depth
        raw = d.kp * e + d.ki * i_depth
        pitch_ref = clip(raw, -d.pitch_limit, d.pitch_limit)
        i_depth = _integrate(i_depth, e, dt, sign(d.ki) * sign(raw - pitch_ref))
        fin = clip(d.pitch_kp * (pitch_ref - pitch) - d.pitch_kd * pitch_rate, -d.fin_limit, d.fin_limit)
        n = len(d.joints)
        angles = [s * fin for s in d.signs]
        q, qdot = m[9:9 + n], m[9 + n:9 + 2 * n]
        depth_commands = angles if d.output == "angle" else \
            [d.joint_kp * (a - qj) - d.joint_kd * vj for a, qj, vj in zip(angles, q, qdot)]

    f, fd, f_int = smooth(f0, fd0, f_target, spec.frequency_time_constant, dt, smoothed[0])
    A, Ad, _ = smooth(a0, ad0, a_target, spec.amplitude_time_constant, dt, smoothed[1])
    b, bd, _ = smooth(b0, bd0, b_target, spec.bias_time_constant, dt, smoothed[2])
    phase = modulo(phase + TWO_PI * (f_target * dt + f_int), TWO_PI)
    command = clip(b + A * np.sin(phase), -spec.command_limit, spec.command_limit)
    return [phase, f, fd, A, Ad, b, bd, i_heading, i_speed, i_depth], [command, *depth_commands]


def step_functions(spec: ControllerSpec, time_step: float):
    """The controller's StepFunctions: x = the ControllerState fields, u = measurements then references,
    y = commands, p = `parameters(spec)`; h_max = the vehicle's time step (the sample period)."""
    model = compile_controller(spec)
    table = parameters(spec)
    smoothed = tuple(getattr(spec, k) > 0.0 for k in FILTERS)
    n_m = len(model.measurement_names)

    def configure(p):
        s = with_parameters(spec, dict(zip((q.name for q in table), p)))
        x0 = list(vars(ControllerState(frequency=s.frequency, amplitude=s.amplitude, bias=s.bias)).values())
        return x0, np.zeros(len(model.command_names)), time_step, parameter_rules(spec, smoothed, p)

    def step(x, u, p, h):
        s = with_parameters(spec, dict(zip((q.name for q in table), p)))
        return tailbeat_update(s, smoothed, x, u[:n_m], u[n_m:], h)

    return whole_step("tailbeat_controller", table, N_STATE, n_m + len(REFERENCE_NAMES), configure, step)


def compiled_step(model: ControllerModel) -> Kernel:
    """The model's whole step compiled, kept on it (p: parameter_values(model.spec))."""
    return model._kept("_compiled_step", lambda: flat_kernel(loaded(Recipe(step_functions, (model.spec, math.inf))).step))


def _check(model: ControllerModel, measurements, references, dt, t):
    m = np.asarray(measurements, dtype=float).reshape(-1)
    r = np.asarray(references, dtype=float).reshape(-1)
    for values, names in ((m, model.measurement_names), (r, model.reference_names)):
        if values.shape != (len(names),):
            raise ValueError(f"expected {len(names)} values ({', '.join(names)}), got {values.size}")
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputValueError(names[i], t, f"must be finite, got {values[i]}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputValueError("dt", t, f"step size must be positive and finite, got {dt}")
    return m, r


def controller_step(model: ControllerModel, state: ControllerState, measurements, references,
                    dt: float, t: float) -> tuple[ControllerState, np.ndarray]:
    """Advance over [t, t+dt] (the compiled `tailbeat_update`, parameters from the model's spec); commands at t+dt."""
    m, r = _check(model, measurements, references, dt, t)
    p = model._kept("_compiled_parameters", lambda: parameter_values(model.spec))
    x, commands, _ = compiled_step(model)(list(vars(state).values()), np.concatenate([m, r]), p, dt)
    return ControllerState(*x.tolist()), commands.copy()
