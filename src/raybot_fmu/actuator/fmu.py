"""TendonServoActuator.fmu: the tendon-servo (or rack-and-pinion) actuator as a `fmi.component.Component`.

Ports follow the core's `input_names` / `output_names`, with one rename so that the torques connect
to the dynamics by name: the core's `<joint>.torque` is the port `<joint>.tau`. Inputs:
servo_command, <joint>.angle, <joint>.rate (start: the vehicle's initial joint state; servo_command:
the servo's initial angle, so an actuator without a controller holds still). Outputs: <joint>.tau,
servo_angle, servo_rate, servo_torque, <route>.tension (rack: rack.force), base_wrench[1..6].
Parameters: `parameters.py` (the servo's data and the tendon (or rack) stiffness, damping, pretension).
Internal step: the vehicle's time step, over which the compiled step (`model.step_functions`) takes a
fixed number of servo sub-steps and extrapolates the joint angles linearly, which beats holding them
constant. Before its first step the actuator reports its initial servo angle and zero loads.
"""

from __future__ import annotations

from pathlib import Path

from .. import components as sig
from ..compiled import Recipe
from ..fmi.compiled_component import CompiledComponent
from ..fmi.ports import Port, parameter_port
from ..multibody import compile_model, initial_state, joint_state
from ..vehicle import load_vehicle
from .model import compile_actuator, step_functions
from .parameters import parameters

OUTPUT_UNITS = {"servo_angle": ("rad", "servo", "servo shaft angle"),
                "servo_rate": ("rad/s", "servo", "servo shaft rate"),
                "servo_torque": ("N.m", "servo", "motor torque on the shaft (ideal servo: the load torque)")}


def _output_port(name: str, base: str, servo_initial: float) -> Port:
    if name in OUTPUT_UNITS:
        unit, frame, text = OUTPUT_UNITS[name]
        return Port(name, "output", unit, frame, text, servo_initial if name == "servo_angle" else 0.0)
    if name.startswith("base_wrench["):
        k = int(name[len("base_wrench["):-1])
        return Port(name, "output", "N" if k <= 3 else "N.m", f"body:{base}",
                    "reaction wrench (F, M) on the base body about its origin (contained in the joint torques: "
                    "information only)")
    if name.endswith(".tension"):
        return Port(name, "output", "N", "-", "tendon tension")
    return Port(name, "output", "N", "-", "rack force")


def make_component(vehicle: Path) -> CompiledComponent:
    spec = load_vehicle(vehicle)
    actuator = spec.actuator
    core = compile_actuator(actuator)
    body = compile_model(spec)
    eta, rate = joint_state(body, initial_state(body, spec))
    start = dict(zip([f"{n}.angle" for n in body.coordinate_names], eta))
    start.update(zip([f"{n}.rate" for n in body.coordinate_names], rate))
    ports = [parameter_port(q) for q in parameters(actuator)]
    ports.append(sig.servo_command_port("input", actuator.servo.initial))
    for name in core.input_names[1:]:
        coord, kind = name.rsplit(".", 1)
        port = sig.joint_angle_port if kind == "angle" else sig.joint_rate_port
        ports.append(port(coord, "input", start[name]))
    ports += [sig.joint_effort_port(n.removesuffix(".torque"), "output") if n.endswith(".torque")
              else _output_port(n, actuator.base, actuator.servo.initial) for n in core.output_names]
    return CompiledComponent("TendonServoActuator", ports, Recipe(step_functions, (actuator, spec.solver.time_step)))
