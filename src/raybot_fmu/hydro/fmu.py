"""HydrodynamicLoads.fmu: the fluid loads of all bodies as a `fmi.component.Component` (no physics here).

Inputs: every body's state r, q, v, w (`components.body_state_ports`; start: the vehicle's initial
state). Outputs: every body's fluid wrench F, M (body frame, about the origin; no -M_A a term: M_A is
an inertia of the dynamics), then the parts of F (`loads.load_parts`, `<body>.F_<part>[1..3]`, body frame:
buoyancy, added mass, drag, lift, reactive thrust; they sum to F). Parameters: `parameters.py` (water density, gravity, constant current, and
per body with a [body.hydro] section its volume, M_A blocks, drag coefficients and (lifting bodies) lift
coefficients). Internal step: the vehicle's time step if a body has unsteady lift (the Jones lag
states), else one evaluation per communication step (the loads are then memoryless). The step is the
compiled `loads.step_functions` pair behind `fmi.compiled_component.CompiledComponent`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import components as sig
from ..compiled import Recipe
from ..fmi.compiled_component import CompiledComponent
from ..fmi.ports import parameter_port, vector
from ..multibody import compile_model, initial_state
from ..vehicle import load_vehicle
from .loads import LOAD_PARTS, compile_hydro, load_parts, step_functions
from .parameters import parameters


def make_component(vehicle: Path) -> CompiledComponent:
    spec = load_vehicle(vehicle)
    body = compile_model(spec)
    state = initial_state(body, spec)
    start = np.hstack([state.r, state.q, state.nu])  # (N, 13): the inputs before the first exchange
    functions = Recipe(step_functions, (spec, spec.solver.time_step, start))
    ports = [parameter_port(q) for q in parameters(spec)]
    for i, b in enumerate(body.body_names):
        r, q, v, w = np.split(start[i], [3, 7, 10])
        ports += sig.body_state_ports(b, "input", r, q, v, w)
    ports += [p for b in body.body_names for p in sig.wrench_ports(b, "output")]  # start: the loads at the start
    ports += [p for i, kind in load_parts(compile_hydro(spec)) for p in vector(
        f"{body.body_names[i]}.F_{kind}", "output", "N", f"body:{body.body_names[i]}",
        f"part of {body.body_names[i]}.F: {dict(LOAD_PARTS)[kind]}", (0.0,) * 3)]
    return CompiledComponent("HydrodynamicLoads", ports, functions)
