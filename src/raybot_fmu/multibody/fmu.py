"""RigidBodyDynamics.fmu: the multibody engine as a `fmi.component.Component` (no physics here).

Inputs, per body, the fluid wrench <body>.F[1..3], <body>.M[1..3] and, per joint coordinate, the
effort <coord>.tau; for each joint the controller's depth loop commands by angle, a spring rest angle
<coord>.rest_angle (converted by `system.spring_setpoint_effort`). Outputs, per body, r, q, v, w
(`components.body_state_ports`) and the body-frame accelerations dv[1..3], dw[1..3] over the last
step; per coordinate angle and rate; the joint solver's report (position and velocity residuals, converged).
Parameters: `parameters.py` (gravity, the solver tolerances and internal step, per body mass, inertia and
added mass, per coordinate stiffness and damping, a free vehicle's initial root velocities). The step is
the compiled `step_functions` pair (the engine's whole step, engine.step_function, with the ports' layout)
behind `fmi.compiled_component.CompiledComponent`: a step that stops at the solver's iteration limit has
status 1 with its position residual.
"""

from __future__ import annotations

from pathlib import Path

import casadi
import numpy as np

from .. import components as sig
from ..compiled import Recipe, StepFunctions, column, content_key, sx_function, symbols
from ..fmi.compiled_component import CompiledComponent
from ..fmi.ports import Port, parameter_port, vector
from ..spec import VehicleSpec
from ..system import spring_setpoint_effort
from ..vehicle import load_vehicle
from .engine import REPORT, joint_state, step_function
from .joints import SLIDER
from .kernels import joint_coordinates
from .model import MultibodyModel, compile_model, constant_pattern, constant_shapes, initial_state
from .parameters import configure, parameters

def setpoint_coordinates(spec: VehicleSpec) -> tuple[str, ...]:
    """The joints the controller's depth loop commands by angle (a rest angle of the joint spring)."""
    c = spec.controller
    return tuple(c.depth.joints) if c is not None and c.depth.enabled and c.depth.output == "angle" else ()


def initial_ports(spec: VehicleSpec) -> tuple[Port, ...]:
    """initial.v[1..3], initial.w[1..3]: the root body's initial body-frame velocities (none if attached to world)."""
    return tuple(Port(q.name, "parameter", q.unit, q.frame, q.description, q.value)
                 for q in parameters(compile_model(spec), spec) if q.name.startswith("initial."))


def step_functions(model: MultibodyModel, spec: VehicleSpec, setpoint: np.ndarray) -> StepFunctions:
    """The dynamics' whole step (compiled.StepFunctions): p = parameters.parameter_names, u = wrenches, efforts
    and rest angles of the `setpoint` coordinates, y = OUTPUTS per body, angle and rate per coordinate, then
    REPORT_OUTPUTS; x = the engine's state (engine.step_function). Step status 1: the joint solver stopped at
    its iteration limit, with the position residual."""
    N, nc = model.n_bodies, model.coords.size
    engine_step = step_function(model)
    n_x, n_c = engine_step.numel_in(0), engine_step.numel_in(2)
    names = [q.name for q in parameters(model, spec)]
    keep = constant_pattern(model)

    def outputs(x, report):
        r, q, nu, acc = (x[a:b] for a, b in ((0, 3 * N), (3 * N, 7 * N), (7 * N, 13 * N), (13 * N, 19 * N)))
        eta, rate = joint_coordinates(model, r.reshape(N, 3), q.reshape(N, 4), nu.reshape(N, 6))
        per_body = np.hstack([r.reshape(N, 3), q.reshape(N, 4), nu.reshape(N, 6), acc.reshape(N, 6)])
        return [casadi.vertcat(column(per_body), column(np.column_stack([eta, rate])), report[1], report[2],
                               report[3])]
    y_of = sx_function(f"dynamics_outputs_{content_key(model)[:12]}", outputs, [n_x, len(REPORT)])

    P_x, P = symbols("p", (len(names),))
    x0, c, h_max, status = configure(model, spec, P)
    x0 = np.concatenate([x0, np.zeros(n_x - len(x0))])  # the constraint-system cache starts invalid
    y0 = y_of(column(x0), casadi.DM([0.0, 0.0, 0.0, 1.0]))
    configure_f = casadi.Function(f"dynamics_configure_{content_key(model)[:12]}", [P_x],
                                  [column(x0), y0, column(c), h_max, casadi.vertcat(*status)], {"cse": True})

    X, U, C, H = (casadi.MX.sym(k, n) for k, n in (("x", n_x), ("u", 6 * N + nc + len(setpoint)), ("c", n_c),
                                                     ("h", 1)))
    efforts = U[6 * N:6 * N + nc]
    if len(setpoint):  # a rest angle eta_c adds D1 eta_c (system.spring_setpoint_effort)
        shapes = constant_shapes(model)
        first = int(keep[:sum(int(np.prod(shapes[k])) for k in list(shapes)[:list(shapes).index("stiffness")])].sum())
        rest = U[6 * N + nc:]
        D1 = casadi.vertcat(*[C[first + int(k)] for k in setpoint])
        added = casadi.MX.zeros(nc)
        for j, k in enumerate(setpoint):
            added[int(k)] = spring_setpoint_effort(D1[j], rest[j])
        efforts = efforts + added
    x_new, report = engine_step(X, casadi.vertcat(U[:6 * N], efforts), C, H)
    step_f = casadi.Function(f"dynamics_step_{content_key(model)[:12]}", [X, U, C, H],
                             [x_new, y_of(x_new, report), casadi.vertcat(1.0 - report[3], report[1])])
    return StepFunctions(configure_f, step_f, tuple(q.rule for q in parameters(model, spec)), feedthrough=False)


def make_component(vehicle: Path) -> CompiledComponent:
    """RigidBodyDynamics of a vehicle file: its ports and its compiled whole step."""
    spec = load_vehicle(vehicle)
    model = compile_model(spec)
    state = initial_state(model, spec)
    eta, rate = joint_state(model, state)
    slider = model.coords.kind == SLIDER
    setpoint = np.array([model.coordinate_names.index(n) for n in setpoint_coordinates(spec)], dtype=int)
    ports = [parameter_port(q) for q in parameters(model, spec)]
    ports += [p for b in model.body_names for p in sig.wrench_ports(b, "input")]
    ports += [sig.joint_effort_port(n, "input", slider[k]) for k, n in enumerate(model.coordinate_names)]
    ports += [sig.rest_angle_port(model.coordinate_names[k], "input") for k in setpoint]
    for i, b in enumerate(model.body_names):
        ports += sig.body_state_ports(b, "output", state.r[i], state.q[i], state.v[i], state.w[i])
        ports += vector(f"{b}.dv", "output", "m/s2", f"body:{b}", "acceleration dv/dt over the last step", (0.0,) * 3)
        ports += vector(f"{b}.dw", "output", "rad/s2", f"body:{b}", "angular acceleration dw/dt over the last step",
                        (0.0,) * 3)
    for k, n in enumerate(model.coordinate_names):
        ports += [sig.joint_angle_port(n, "output", eta[k], slider[k]), sig.joint_rate_port(n, "output", rate[k], slider[k])]
    ports += [Port("position_residual", "output", "m", "-", "largest joint position error after the last step (m or rad)"),
              Port("velocity_residual", "output", "m/s", "-",
                   "largest joint velocity error after the last step (m/s or rad/s)"),
              Port("converged", "output", "1", "-",
                   "1 if the joint solver met both tolerances in the last step, 0 if it stopped at max_iterations", 1.0)]
    return CompiledComponent("RigidBodyDynamics", ports, Recipe(step_functions, (model, spec, setpoint)),
                             internal_step=spec.solver.time_step, output_starts=False)
