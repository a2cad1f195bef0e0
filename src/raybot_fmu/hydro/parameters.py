"""The HydrodynamicLoads' tunable parameters: the table (name, unit, frame, where in the VehicleSpec),
the spec with given values, and the rules configure checks.

Parameters, in port order: water density, gravity, constant current, and per body with a [body.hydro]
section its volume, the 6x6 added mass M_A (four 3x3 blocks, shared with the dynamics), drag
coefficients and (lifting bodies) lift coefficients. Values may be traced CasADi symbols: `with_parameters`
only places them in the spec. Structure is fixed by the vehicle file: which bodies lift, and whether the
water moves (a current set in the file: without one the current terms are not built and the current
must stay 0); a body without a shape has no projected areas, so its drag_coefficient must stay 0.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping

import numpy as np

from ..compiled import Parameter, finite, matrix_names
from ..spatial import array_of, less
from .params import EnvironmentSpec

DRAG = (("drag_linear", ("N.s/m",) * 3 + ("N.m.s/rad",) * 3, "linear damping D_l (surge .. yaw)"),
        ("drag_quadratic", ("N.s2/m2",) * 3 + ("N.m.s2/rad2",) * 3, "quadratic damping D_q (surge .. yaw)"),
        ("drag_coefficient", ("1",) * 3, "drag coefficient C_d on the projected area, per body axis"))
LIFT = (("lift_area", "m2", "lifting-surface area A_cs"), ("normal_coefficient", "1", "normal-force coefficient C_N0"),
        ("tangential_coefficient", "1", "tangential-force coefficient C_T0"),
        ("stall_angle", "rad", "stall angle delta_stall"))
ADDED_MASS_BLOCKS = (("11", "kg", "translation-translation"), ("12", "kg.m", "translation-rotation"),
                     ("21", "kg.m", "rotation-translation"), ("22", "kg.m2", "rotation-rotation"))
NONNEGATIVE = {"volume", "drag_linear", "drag_quadratic", "drag_coefficient", "lift_area"}
STILL_WATER = "must stay 0 (the vehicle file sets no current, so the current terms were not built)"
SHAPELESS = "must stay 0 (the body has no [body.shape] for the projected areas)"
NET_OF_MUNK = "must be finite and > 0 (cp_net_of_munk: the Munk lever divides by A_cs C_N0)"


def added_mass_parameters(body: str, added_mass) -> tuple[Parameter, ...]:
    """<body>.M_A11[1,1] .. M_A11[3,3], M_A12, M_A21, M_A22: the 3x3 blocks of the 6x6 added mass about the
    body origin, body axes -- one parameter set for the dynamics (inertia) and hydro (C_A, current)."""
    m = np.zeros((6, 6)) if added_mass is None else np.asarray(added_mass, dtype=float)
    table = []
    for (tag, unit, text), (i, j) in zip(ADDED_MASS_BLOCKS, ((0, 0), (0, 3), (3, 0), (3, 3))):
        table += [Parameter(n, unit, f"body:{body}", f"added mass M_A, {text} block", float(v), "must be finite")
                  for n, v in zip(matrix_names(f"{body}.M_A{tag}"), m[i:i + 3, j:j + 3].ravel())]
    return tuple(table)


def added_mass_matrix(body: str, p: Mapping) -> np.ndarray:
    """The 6x6 M_A of `body` from the values (numbers or traced symbols) of `added_mass_parameters`."""
    blocks = [array_of(p[n] for n in matrix_names(f"{body}.M_A{tag}")).reshape(3, 3) for tag, _, _ in ADDED_MASS_BLOCKS]
    return np.block([[blocks[0], blocks[1]], [blocks[2], blocks[3]]])


def moving_water(env: EnvironmentSpec) -> bool:
    """A current (constant or varying) is set, kept as a parameter (`current_terms`) or traced (structure of the loads)."""
    return env.current.dtype == object or env.current_terms or bool(np.any(env.current != 0)
                                                                      or np.any(env.current_amplitude != 0))


def _rule(key: str, shapeless: bool = False, net_of_munk: bool = False) -> str:
    if key == "drag_coefficient" and shapeless:
        return SHAPELESS
    if key in ("normal_coefficient", "lift_area") and net_of_munk:
        return NET_OF_MUNK
    if key == "stall_angle":
        return "must be finite, > 0 and <= pi/2 (< pi/2 with leading-edge suction)"
    if key in ("water_density",):
        return "must be finite and > 0"
    return "must be finite and >= 0" if key in NONNEGATIVE else "must be finite"


def parameters(spec) -> tuple[Parameter, ...]:
    """The parameter table of a VehicleSpec, in port order, with its values."""
    env = spec.environment or EnvironmentSpec()
    current_rule = "must be finite" if moving_water(env) else STILL_WATER
    table = [Parameter("water_density", "kg/m3", "-", "water density rho", env.water_density, _rule("water_density")),
             Parameter("gravity", "m/s2", "inertial", "gravitational acceleration (buoyancy)", spec.gravity,
                       "must be finite")]
    table += [Parameter(f"current[{k + 1}]", "m/s", "inertial", "constant current U", float(v), current_rule)
              for k, v in enumerate(env.current)]
    for b in spec.bodies:
        if b.hydro is None:
            continue
        table.append(Parameter(f"{b.name}.volume", "m3", "-", "displaced volume, fully submerged", b.volume,
                               _rule("volume")))
        table += added_mass_parameters(b.name, b.added_mass)
        for key, units, text in DRAG:
            table += [Parameter(f"{b.name}.{key}[{k + 1}]", u, f"body:{b.name}", text, float(v),
                                _rule(key, b.shape is None)) for k, (u, v) in enumerate(zip(units, getattr(b.hydro, key)))]
        if b.hydro.lift_area > 0:
            table += [Parameter(f"{b.name}.{key}", unit, "-", text, getattr(b.hydro, key),
                                _rule(key, net_of_munk=b.hydro.cp_net_of_munk)) for key, unit, text in LIFT]
    return tuple(table)


def parameter_values(spec) -> np.ndarray:
    """The spec's parameter vector (port order)."""
    return np.array([p.value for p in parameters(spec)], dtype=float)


def with_parameters(spec, p: Mapping):
    """The spec with the hydro parameter values p (by name; numbers or traced symbols): fluid, volumes, M_A,
    drag and lift coefficients (a shapeless body keeps its drag_coefficient; still water keeps no current)."""
    bodies = []
    for b in spec.bodies:
        if b.hydro is None:
            bodies.append(b)
            continue
        keys = [key for key, _, _ in DRAG if key != "drag_coefficient" or b.shape is not None]
        h = replace(b.hydro, **{key: array_of(p[f"{b.name}.{key}[{k + 1}]"] for k in range(len(getattr(b.hydro, key))))
                                for key in keys})
        if b.hydro.lift_area > 0:
            h = replace(h, **{key: p[f"{b.name}.{key}"] for key, _, _ in LIFT})
        bodies.append(replace(b, volume=p[f"{b.name}.volume"], added_mass=added_mass_matrix(b.name, p), hydro=h))
    env = spec.environment or EnvironmentSpec()
    if moving_water(env):
        env = replace(env, current=array_of(p[f"current[{k}]"] for k in (1, 2, 3)))
    return replace(spec, gravity=p["gravity"], bodies=tuple(bodies), environment=replace(env, water_density=p["water_density"]))


def parameter_rules(spec, p) -> list:
    """One condition per parameter value of p (port order): true where it keeps its rule."""
    suction = {f"{b.name}.stall_angle" for b in spec.bodies if b.hydro is not None and b.hydro.leading_edge_suction}
    ok = []
    for q, value in zip(parameters(spec), p):
        good = finite(value)
        key = q.name.split(".")[-1].split("[")[0]
        if q.rule in (STILL_WATER, SHAPELESS):
            good = value == 0.0
        elif key == "water_density" or q.rule == NET_OF_MUNK:
            good = good * less(0.0, value)
        elif key in NONNEGATIVE:
            good = good * (1 - less(value, 0.0))
        elif key == "stall_angle":
            good = good * less(0.0, value) * (less(value, np.pi / 2) if q.name in suction else 1 - less(np.pi / 2, value))
        ok.append(good)
    return ok
