"""TailbeatController.fmu: the tailbeat controller as a `fmi.component.Component` (no physics here).

Inputs: the measurements, named as the dynamics outputs they come from (qw..qz = <root>.q[1..4],
z = <root>.r[3], forward_speed = <root>.v[1], wx..wz = <root>.w[1..3], <joint>.angle/.rate of the
depth-loop joints), then the references frequency_ref, amplitude_ref, bias_ref, speed_ref,
heading_ref, depth_ref (start: the vehicle file's values; not connected in the SSD, so they keep
them unless a master sets them). Outputs: servo_command, and per depth-loop joint its command:
<joint>.rest_angle (output = "angle") or <joint>.tau (output = "effort"). Parameters: the
oscillator's time constants and limits, and the gains of the loops that are on. Internal step: the
vehicle's time step (the controller's sample period). Before its first update the controller
outputs zeros (a sampled controller's hold starts neutral). The step is the compiled
`tailbeat.step_functions` pair behind `fmi.compiled_component.CompiledComponent`.
"""

from __future__ import annotations

from pathlib import Path

from .. import components as sig
from ..compiled import Recipe
from ..fmi.compiled_component import CompiledComponent
from ..fmi.ports import Port, parameter_port
from ..multibody import compile_model, initial_state, joint_state
from ..vehicle import load_vehicle
from .parameters import parameters
from .tailbeat import compile_controller, default_references, step_functions

MEASURED = {"qw": "q[1]", "qx": "q[2]", "qy": "q[3]", "qz": "q[4]", "z": "r[3]", "forward_speed": "v[1]",
            "wx": "w[1]", "wy": "w[2]", "wz": "w[3]"}
REFERENCES = {"frequency_ref": ("Hz", "-", "tailbeat frequency reference (speed loop off)"),
              "amplitude_ref": ("rad", "servo", "tailbeat amplitude reference"),
              "bias_ref": ("rad", "servo", "servo bias reference (heading loop adds to it)"),
              "speed_ref": ("m/s", "body", "forward speed reference (speed loop)"),
              "heading_ref": ("rad", "inertial", "heading (yaw) reference (heading loop)"),
              "depth_ref": ("m", "inertial", "depth reference, depth = -z (depth loop)")}


def controller_ports(vehicle: Path) -> tuple[Port, ...]:
    """The TailbeatController's ports for a vehicle file: parameters, measurements, references, commands."""
    spec = load_vehicle(vehicle)
    core = compile_controller(spec.controller)
    body = compile_model(spec)
    state = initial_state(body, spec)
    eta, rate = joint_state(body, state)
    root = body.body_names.index(spec.root)
    pose = {p.name: p for p in sig.body_state_ports(spec.root, "input", state.r[root], state.q[root],
                                                    state.v[root], state.w[root])}
    coord = {n: k for k, n in enumerate(body.coordinate_names)}
    ports = [parameter_port(q) for q in parameters(spec.controller)]
    for name in core.measurement_names:
        if name in MEASURED:
            ports.append(pose[f"{spec.root}.{MEASURED[name]}"])
        else:
            j, kind = name.rsplit(".", 1)
            port = sig.joint_angle_port if kind == "angle" else sig.joint_rate_port
            ports.append(port(j, "input", (eta if kind == "angle" else rate)[coord[j]]))
    ports += [Port(n, "input", *REFERENCES[n], start=v) for n, v in zip(core.reference_names, default_references(core))]
    ports.append(sig.servo_command_port("output"))
    depth_port = sig.rest_angle_port if spec.controller.depth.output == "angle" else sig.joint_effort_port
    ports += [depth_port(n.removesuffix(".command"), "output") for n in core.command_names[1:]]
    return tuple(ports)


def make_component(vehicle: Path) -> CompiledComponent:
    spec = load_vehicle(vehicle)
    return CompiledComponent("TailbeatController", controller_ports(vehicle),
                             Recipe(step_functions, (spec.controller, spec.solver.time_step)))
