"""The RayBot FMI component set: which FMUs a vehicle gets, and the signals they exchange.

Four components, in the Gauss-Seidel order of our master (and the element order of the SSD), the
order `system.system_step` uses, so that a command reaches the bodies in the step it is computed:

  controller (TailbeatController)  measurements, references      -> servo command, depth-loop commands
  actuator   (TendonServoActuator) servo command, tail joints     -> joint torques, servo, tensions
  hydro      (HydrodynamicLoads)   body states                   -> fluid wrenches (no -M_A a term)
  dynamics   (RigidBodyDynamics)   wrenches, joint efforts       -> body states, joint coordinates

A vehicle without [actuator] / [controller] gets only hydro + dynamics. Signals connect by name
(`fmi.ssp.derive_connections`): every port that crosses a component boundary is declared here,
once, and each component builds its ports from these functions, so producer and consumer agree on
name, unit and frame by construction. Joint ports use the engine's coordinate names: `<joint>` for
a hinge or slider, `<joint>[1]`, `<joint>[2]` for the two coordinates of a universal joint (so
`<joint>[2].angle`); a slider's "angle" is a displacement [m], its "tau" a force [N].
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from .fmi.component import ComponentSpec
from .fmi.ports import Port, parameter_port, vector
from .hydro.parameters import added_mass_matrix, added_mass_parameters
from .spec import VehicleSpec

CONTROLLER = ComponentSpec("controller", "TailbeatController", "raybot_fmu.controller.fmu:make_component")
ACTUATOR = ComponentSpec("actuator", "TendonServoActuator", "raybot_fmu.actuator.fmu:make_component")
HYDRO = ComponentSpec("hydro", "HydrodynamicLoads", "raybot_fmu.hydro.fmu:make_component")
DYNAMICS = ComponentSpec("dynamics", "RigidBodyDynamics", "raybot_fmu.multibody.fmu:make_component")
CASADI_CONTROLLER = ComponentSpec("controller", "CasadiController", "raybot_fmu.control.fmu:make_component")
GAUSS_SEIDEL_ORDER = ("controller", "actuator", "hydro", "dynamics")


def components_for(spec: VehicleSpec, controller: ComponentSpec = CONTROLLER) -> list[ComponentSpec]:
    """The FMUs of a vehicle, in Gauss-Seidel order: controller (default: the TailbeatController; or
    CASADI_CONTROLLER, same ports) and actuator only if it has them."""
    return ([controller] if spec.controller is not None else []) + \
        ([ACTUATOR] if spec.actuator is not None else []) + [HYDRO, DYNAMICS]


def vehicle_file(name_or_path: str | os.PathLike) -> tuple[Path, VehicleSpec]:
    """The vehicle file of a shipped vehicle's name or a path, and its loaded spec (errors: VehicleFileError)."""
    from .vehicle import load_vehicle
    spec = load_vehicle(name_or_path)
    return Path(spec.source).resolve(), spec


# --- the exchanged signals (declared once) ---------------------------------------------------------

def body_state_ports(body: str, causality: str, r, q, v, w) -> tuple[Port, ...]:
    """<body>.r[1..3], q[1..4], v[1..3], w[1..3]: the pose and velocity the dynamics outputs."""
    frame = f"body:{body}"
    return (vector(f"{body}.r", causality, "m", "inertial", "position of the body origin", r)
            + vector(f"{body}.q", causality, "1", f"{frame}->inertial",
                     "unit quaternion (w, x, y, z), body to inertial", q)
            + vector(f"{body}.v", causality, "m/s", frame, "velocity of the body origin", v)
            + vector(f"{body}.w", causality, "rad/s", frame, "angular velocity", w))


def wrench_ports(body: str, causality: str, start=(0.0,) * 6) -> tuple[Port, ...]:
    """<body>.F[1..3], <body>.M[1..3]: the fluid wrench, body frame, about the body origin."""
    frame = f"body:{body}"
    return (vector(f"{body}.F", causality, "N", frame, "fluid force (no added-mass acceleration term)", start[:3])
            + vector(f"{body}.M", causality, "N.m", frame, "fluid moment about the body origin", start[3:]))


def _coordinate_units(slider: bool) -> tuple[str, str, str]:
    return ("m", "m/s", "N") if slider else ("rad", "rad/s", "N.m")


def joint_angle_port(coord: str, causality: str, start: float, slider: bool = False) -> Port:
    """<coord>.angle: the joint coordinate eta (a slider's displacement)."""
    return Port(f"{coord}.angle", causality, _coordinate_units(slider)[0], f"joint:{coord}",
                "joint coordinate eta (zero in the design pose)", float(start))


def joint_rate_port(coord: str, causality: str, start: float, slider: bool = False) -> Port:
    """<coord>.rate: d eta / dt."""
    return Port(f"{coord}.rate", causality, _coordinate_units(slider)[1], f"joint:{coord}",
                "joint coordinate rate d eta/dt", float(start))


def joint_effort_port(coord: str, causality: str, slider: bool = False) -> Port:
    """<coord>.tau: the joint effort u on the child about (along) the joint axis; the parent gets the reaction."""
    return Port(f"{coord}.tau", causality, _coordinate_units(slider)[2], f"joint:{coord}",
                "joint effort u on the child (reaction on the parent), added to -D1 eta - D2 eta_dot")


def rest_angle_port(coord: str, causality: str) -> Port:
    """<coord>.rest_angle: the commanded rest angle of the joint's spring (depth loop, output = "angle")."""
    return Port(f"{coord}.rest_angle", causality, "rad", f"joint:{coord}",
                "rest angle eta_c of the joint spring: it adds the effort D1 eta_c")


def servo_command_port(causality: str, start: float = 0.0) -> Port:
    """servo_command: the commanded servo shaft angle."""
    return Port("servo_command", causality, "rad", "servo", "commanded servo shaft angle", float(start))


def added_mass_ports(body: str, added_mass) -> tuple[Port, ...]:
    """<body>.M_A11[1..3,1..3], M_A12, M_A21, M_A22: the 3x3 blocks of the 6x6 added mass about
    the body origin, body axes -- one parameter set for the dynamics (inertia) and hydro (C_A, current);
    declared by `hydro.parameters.added_mass_parameters`."""
    return tuple(parameter_port(q) for q in added_mass_parameters(body, added_mass))


def ssp_documents(name_or_path: str | os.PathLike, stop_time: float = 10.0) -> dict[str, bytes]:
    """SystemStructure.ssd and <vehicle>.ssv of a vehicle's SSP, as committed under ssp/<vehicle>/."""
    from .fmi.build import ssp_files
    path, spec = vehicle_file(name_or_path)
    return ssp_files(path, components_for(spec), stop_time)


def port_docs(vehicles: Sequence[str]) -> str:
    """docs/fmu-ports.md: the port tables of every FMU of each vehicle, generated from the declarations."""
    from .fmi.build import port_docs as tables
    parts = [_DOCS_HEADER]
    for name in vehicles:
        path, spec = vehicle_file(name)
        parts.append(f"## {spec.name}\n\n{spec.description}\n\n" + tables(path, components_for(spec)))
    return "\n".join(parts)


_DOCS_HEADER = """\
# FMU ports

GENERATED by `raybot-fmu docs ports --out docs` from the port declarations
(`raybot_fmu.components` and the `fmu.py` module of each component); do not edit. A test fails when
this file is out of date.

Conventions: SI units; inertial frame Z up, water surface z = 0; body frames X forward, Y port, Z up;
quaternions (w, x, y, z) body -> inertial; `body:<b>` = the body frame of body b, `joint:<j>` = about
(along) the joint's axis; vectors are listed as `name[1..n]` with their start values. Names that
appear as an output of one component and an input of another are connected in the SSD. A universal
joint `u` has the coordinates `u[1]`, `u[2]` (ports `u[1].angle`, ...); a slider's `angle`, `rate`,
`tau` are in m, m/s, N. Matrices have FMI 2.0 structured names `name[row,column]`, listed as
`name[1..3,1..3]` with their start values row by row: `I[1..3,1..3]` is the 3x3 inertia about the CG in body
axes; the 6x6 added mass about the body origin (order surge, sway, heave, roll, pitch, yaw) is given
as its four 3x3 blocks `M_A11` (kg), `M_A12`, `M_A21` (kg m), `M_A22` (kg m^2). "start" is the
FMU's default: for parameters the vehicle file's value, for inputs the value used until the first
exchange (the vehicle's initial state), for outputs the initial output.
"""
