"""The dynamics' parameters, checked and turned into the engine's constants by one traced function.

Parameters (`parameters`, in this order; the FMU's parameter ports): gravity, the solver's position and velocity
tolerances and time step, per body its mass, inertia I (3x3 about the CG, body axes, ports I[row,column]) and
added mass M_A (6x6 about the origin, four 3x3 blocks M_A11, M_A12, M_A21, M_A22), per joint
coordinate its stiffness D1 and damping D2, and for a free vehicle the root body's initial body-frame
velocity v and angular velocity w.

`configure(model, spec, p)` (numbers or traced symbols) gives the initial state x0 (engine layout), the
constants c = constants[constant_pattern] of the engine's step, the internal step h_max, and the index+1
of the first unusable parameter with its value (the rules: RULES) — the rules of the vehicle file
(vehicle/validate.py) for the values a parameter can take after the file was read:
positive mass, tolerances and time step; a symmetric inertia with positive principal moments that
satisfy the triangle inequality (tr(I)/2 - I positive semi-definite: a mass distribution exists);
a symmetric M_A with M_RB + M_A positive definite; non-negative stiffness and damping; finite values.
The zeros of the inertia terms are structure of the traced step (model.constant_pattern): a value that
would make one of them nonzero (an off-diagonal inertia where the file has none, say) is refused.
The initial state is affine in the root's initial velocities (forward kinematics with fixed joint
coordinates and rates), so x0 = x0(0) + G (v, w) with G evaluated at build.
"""

from __future__ import annotations

from dataclasses import replace

import casadi
import numpy as np

from ..compiled import Parameter, matrix_names
from ..linalg import inverse
from ..spec import MIN_TIME_STEP, VehicleSpec
from .joints import SLIDER
from .model import (MultibodyModel, attached_to_world, constant_pattern, constant_shapes, initial_state,
                    inertia_terms)

SOLVER = (("position_tolerance", "m", "joint position tolerance of the impulse iteration (m or rad)"),
          ("velocity_tolerance", "m/s", "joint velocity tolerance of the impulse iteration (m/s or rad/s)"),
          ("time_step", "s", "internal step: a communication step is split into steps no longer than this"))
BLOCKS = ("11", "12", "21", "22")
RULES = {  # the rule configure checks, per kind of parameter (its refusal's message)
    "gravity": "must be finite",
    "tolerance": "must be positive and finite",
    "time_step": f"must be finite and at least {MIN_TIME_STEP:g} s",
    "mass": "must be positive and finite, with M_RB + M_A positive definite",
    "inertia": "must give a symmetric inertia with positive principal moments that satisfy the triangle inequality "
               "(tr(I)/2 - I positive semi-definite: a mass distribution has them), M_RB + M_A positive definite, "
               "and zeros where the vehicle file has them (the compiled step fixes the inertia terms' sparsity: "
               "change it in the vehicle file and rebuild)",
    "added_mass": "must give a symmetric M_A with M_RB + M_A positive definite, and zeros where the vehicle file "
                  "has them (the compiled step fixes the inertia terms' sparsity: change it in the vehicle file "
                  "and rebuild)",
    "joint": "must be non-negative and finite",
    "initial": "must be finite",
}
_BLOCK_UNITS = {"11": ("kg", "translation-translation"), "12": ("kg.m", "translation-rotation"),
                "21": ("kg.m", "rotation-translation"), "22": ("kg.m2", "rotation-rotation")}


def parameters(model: MultibodyModel, spec: VehicleSpec) -> tuple[Parameter, ...]:
    """The dynamics' parameter table (name, unit, frame, description, the vehicle file's value, rule), in
    configure's order (the FMU's parameter ports)."""
    s = spec.solver
    table = [Parameter("gravity", "m/s2", "inertial", "gravitational acceleration along -Z", spec.gravity,
                       RULES["gravity"])]
    table += [Parameter(key, unit, "-", text, getattr(s, key), RULES["time_step" if key == "time_step" else "tolerance"])
              for key, unit, text in SOLVER]
    for i, b in enumerate(spec.bodies):
        frame = f"body:{b.name}"
        table.append(Parameter(f"{b.name}.mass", "kg", "-", "mass", b.mass, RULES["mass"]))
        table += [Parameter(n, "kg.m2", frame, "inertia about the CG", float(v), RULES["inertia"])
                  for n, v in zip(matrix_names(f"{b.name}.I"), np.ravel(b.inertia))]
        M_a = model.M_a[i]
        for tag, (r0, c0) in zip(BLOCKS, ((0, 0), (0, 3), (3, 0), (3, 3))):
            unit, text = _BLOCK_UNITS[tag]
            table += [Parameter(n, unit, frame, f"added mass M_A, {text} block", float(v), RULES["added_mass"])
                      for n, v in zip(matrix_names(f"{b.name}.M_A{tag}"), M_a[r0:r0 + 3, c0:c0 + 3].ravel())]
    slider = model.coords.kind == SLIDER
    for k, n in enumerate(model.coordinate_names):
        units = ("N/m", "N.s/m") if slider[k] else ("N.m/rad", "N.m.s/rad")
        table += [Parameter(f"{n}.stiffness", units[0], f"joint:{n}", "joint stiffness D1", model.coords.stiffness[k],
                            RULES["joint"]),
                  Parameter(f"{n}.damping", units[1], f"joint:{n}", "joint damping D2", model.coords.damping[k],
                            RULES["joint"])]
    if not attached_to_world(spec):
        frame = f"body:{spec.root or spec.bodies[0].name}"
        table += [Parameter(f"initial.v[{k + 1}]", "m/s", frame, "initial velocity of the root body origin", float(v),
                            RULES["initial"]) for k, v in enumerate(spec.initial.velocity)]
        table += [Parameter(f"initial.w[{k + 1}]", "rad/s", frame, "initial angular velocity of the root body",
                            float(v), RULES["initial"]) for k, v in enumerate(spec.initial.angular_velocity)]
    return tuple(table)


def initial_map(model: MultibodyModel, spec: VehicleSpec) -> tuple[np.ndarray, np.ndarray]:
    """(x0 at zero root velocity (N*19: r, q, nu, acceleration = 0), G (N*19, 6) its change per (v, w))."""
    def x_of(v, w):
        s = initial_state(model, replace(spec, initial=replace(spec.initial, velocity=v, angular_velocity=w)))
        return np.concatenate([s.r.ravel(), s.q.ravel(), s.nu.ravel(), s.acceleration.ravel()])
    base = x_of(np.zeros(3), np.zeros(3))
    if attached_to_world(spec):
        return base, np.zeros((base.size, 0))
    unit = np.eye(6)
    return base, np.column_stack([x_of(e[:3], e[3:]) - base for e in unit])


def _status(p, checks):
    """(code, value) of configure: index+1 of the first parameter some check blames and its value, else (0, 0);
    checks: [(ok, parameter index), ...]."""
    ok = [casadi.SX(1.0)] * len(p)
    for condition, index in checks:
        ok[index] = casadi.logic_and(ok[index], condition)
    code, value = casadi.SX(0.0), casadi.SX(0.0)
    for k in reversed(range(len(p))):
        code = casadi.if_else(ok[k], code, float(k + 1))
        value = casadi.if_else(ok[k], value, p[k])
    return code, value


def configure(model: MultibodyModel, spec: VehicleSpec, p):
    """(x0 (N*19), c (constant_pattern entries), h_max, status (code, value)) of the parameter values p (an
    object array of traced symbols, configure's order). See the module docstring and RULES for the rules."""
    table = parameters(model, spec)
    names = [q.name for q in table]
    at = {n: i for i, n in enumerate(names)}
    defaults = np.array([q.value for q in table])
    N, nc = model.n_bodies, model.coords.size
    checks = [(casadi.logic_and(p[i] == p[i], casadi.fabs(p[i]) < np.inf), i) for i in range(len(names))]
    for key in ("position_tolerance", "velocity_tolerance"):
        checks.append((p[at[key]] > 0, at[key]))
    checks.append((p[at["time_step"]] >= MIN_TIME_STEP, at["time_step"]))
    mass = np.array([p[at[f"{b}.mass"]] for b in model.body_names], dtype=object)
    inertia = np.array([[p[at[n]] for n in matrix_names(f"{b}.I")] for b in model.body_names],
                       dtype=object).reshape(N, 3, 3)
    added = np.zeros((N, 6, 6), dtype=object)
    for i, b in enumerate(model.body_names):
        for tag, (r0, c0) in zip(BLOCKS, ((0, 0), (0, 3), (3, 0), (3, 3))):
            added[i, r0:r0 + 3, c0:c0 + 3] = np.array([p[at[n]] for n in matrix_names(f"{b}.M_A{tag}")],
                                                      dtype=object).reshape(3, 3)
    M_rb, M_inv, B, pivots = inertia_terms(mass, inertia, model.r_g, added)
    for i, b in enumerate(model.body_names):
        first_I = at[f"{b}.I[1,1]"]
        checks.append((mass[i] > 0, at[f"{b}.mass"]))
        scale = sum(casadi.fabs(inertia[i, k, k]) for k in range(3))
        for j, k in ((0, 1), (0, 2), (1, 2)):  # blame the entry changed from the file (the upper one if both)
            symmetric = casadi.fabs(inertia[i, j, k] - inertia[i, k, j]) <= 1e-12 * scale
            upper, lower = first_I + 3 * j + k, first_I + 3 * k + j
            checks.append((casadi.logic_or(symmetric, p[upper] == defaults[upper]), upper))
            checks.append((symmetric, lower))
        _, I_pivots = inverse(inertia[i])
        for k in range(3):
            checks.append((I_pivots[k] > 0, first_I + 4 * k))
        half_trace = 0.5 * sum(inertia[i, k, k] for k in range(3))
        second_moment = np.array([[(half_trace + 1e-12 * scale if j == k else 0.0) - inertia[i, j, k]
                                   for k in range(3)] for j in range(3)], dtype=object)
        _, S_pivots = inverse(second_moment)
        for k in range(3):
            checks.append((S_pivots[k] > 0, first_I + 4 * k))
        first_A = at[f"{b}.M_A11[1,1]"]
        scale_A = sum(casadi.fabs(added[i, k, k]) for k in range(6)) + 1e-300
        for j in range(6):
            for k in range(j + 1, 6):
                checks.append((casadi.fabs(added[i, j, k] - added[i, k, j]) <= 1e-12 * scale_A, first_A))
        for k in range(6):
            checks.append((pivots[i, k] > 0, at[f"{b}.mass"] if k < 3 else first_I))
    for n in model.coordinate_names:
        for key in ("stiffness", "damping"):
            checks.append((p[at[f"{n}.{key}"]] >= 0, at[f"{n}.{key}"]))
    fields = {"mass": mass, "M_rb": M_rb, "M_a": added, "M_inv": M_inv[:N], "B": B, "gravity": p[at["gravity"]],
              "stiffness": np.array([p[at[f"{n}.stiffness"]] for n in model.coordinate_names], dtype=object),
              "damping": np.array([p[at[f"{n}.damping"]] for n in model.coordinate_names], dtype=object),
              "position_tolerance": p[at["position_tolerance"]], "velocity_tolerance": p[at["velocity_tolerance"]]}
    c_full = np.concatenate([np.ravel(np.asarray(fields[k], dtype=object)) for k in constant_shapes(model)])
    keep = constant_pattern(model)
    offsets = np.cumsum([0] + [int(np.prod(s)) for s in constant_shapes(model).values()])
    field_of = {k: (offsets[i], offsets[i + 1]) for i, k in enumerate(constant_shapes(model))}
    for i, b in enumerate(model.body_names):  # a folded zero of body i's inertia terms became nonzero
        broken = casadi.SX(0.0)
        for key in ("mass", "M_rb", "M_a", "M_inv", "B"):
            lo, hi = field_of[key]
            per_body = (hi - lo) // N
            for j in range(lo + i * per_body, lo + (i + 1) * per_body):
                if not keep[j]:
                    broken = casadi.logic_or(broken, c_full[j] != 0)
        own = [at[n] for n in (f"{b}.mass", *matrix_names(f"{b}.I"),
                               *(n for tag in BLOCKS for n in matrix_names(f"{b}.M_A{tag}")))]
        for j in own:  # blame the first of the body's inertia parameters that differs from the file
            checks.append((casadi.logic_not(casadi.logic_and(broken, p[j] != defaults[j])), j))
    base, G = initial_map(model, spec)
    x0 = base.astype(object)
    if G.shape[1]:
        vw = np.array([p[at[n]] for n in names[-6:]], dtype=object)
        x0 = x0 + G @ vw
    return x0, c_full[keep], p[at["time_step"]], _status(p, checks)
