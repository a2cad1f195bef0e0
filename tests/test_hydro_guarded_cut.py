"""The surface cut of a mesh body evaluated only when its bounding box crosses the surface (compiled.Guards): the
compiled hydro step gives bit for bit the numbers of the step that cuts every body in every step and selects with
`where`, over poses deep, dry, piercing and with a bounding box just touching the surface from either side."""

import math

import numpy as np
import pytest

from raybot_fmu.compiled import Recipe, flat_kernel, loaded
from raybot_fmu.components import vehicle_file
from raybot_fmu.hydro import compile_hydro
from raybot_fmu.hydro.buoyancy import submerged
from raybot_fmu.hydro.loads import step_functions
from raybot_fmu.hydro.parameters import parameter_values
from raybot_fmu.spatial import quat_to_R

DT = 1e-3


def random_states(rng, n_poses, n_bodies, height):
    """(n_poses, N, 13) r, q, v, w: random unit quaternions and velocities, r_z from height(size)."""
    q = rng.normal(size=(n_poses, n_bodies, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    r = np.concatenate([rng.normal(size=(n_poses, n_bodies, 2)), height((n_poses, n_bodies, 1))], axis=-1)
    return np.concatenate([r, q, rng.normal(size=(n_poses, n_bodies, 6))], axis=-1)


def touching(geom, states, side, offset):
    """The states with every mesh body lifted so that its bounding box's lowest (side -1) or highest (+1) point
    lies `offset` above the surface."""
    out = states.copy()
    for k, i in enumerate(geom.mesh_bodies):
        up = quat_to_R(states[:, i, 3:7])[:, 2]
        reach = np.abs(up) @ geom.mesh_half_extents[k]
        out[:, i, 2] = offset - up @ geom.mesh_center[k] - side * reach
    return out


@pytest.fixture(scope="module")
def raybot():
    spec = vehicle_file("raybot_full")[1]
    model = compile_hydro(spec)
    guarded = flat_kernel(loaded(Recipe(step_functions, (spec, math.inf))).step)  # what fluid_wrenches evaluates
    everywhere = step_functions(spec, math.inf, guarded=False).step  # every cut, selected: CasADi's VM
    return model, guarded, everywhere


def poses(model, rng):
    n = len(model.names)
    states = {"deep": random_states(rng, 20, n, lambda s: rng.uniform(-2.0, -0.5, s)),
              "dry": random_states(rng, 20, n, lambda s: rng.uniform(0.5, 2.0, s)),
              "piercing": random_states(rng, 60, n, lambda s: rng.uniform(-0.06, 0.06, s))}
    for side, where in ((-1, "bottom"), (1, "top")):
        for offset in (-1e-9, 0.0, 1e-9):
            states[f"{where} at {offset:g}"] = touching(model.surface, random_states(rng, 10, n, np.zeros), side, offset)
    return states


def test_guarded_step_equals_the_step_cutting_every_body_bitwise(raybot):
    model, guarded, everywhere = raybot
    rng = np.random.default_rng(11)
    n = len(model.names)
    p = parameter_values(model.spec)
    crossing = 0
    for name, states in poses(model, rng).items():
        for state in states:
            x = np.concatenate([[0.3], rng.normal(size=2 * n)])
            u = state.ravel()
            x_new, y, _ = guarded(x, u, p, DT)
            x_ref, y_ref, _ = (np.asarray(a).ravel() for a in everywhere(x, u, p, DT))
            assert np.array_equal(y, y_ref) and np.array_equal(x_new, x_ref), name
        fraction = buoyancy_fractions(model, states)
        crossing += int(((fraction > 0) & (fraction < 1)).sum())
        if name == "deep":
            assert np.all(fraction == 1.0)
        if name == "dry":
            assert np.all(fraction == 0.0)
    assert crossing > 100  # the cut itself was compared, not only the wholly wet and dry bodies


def buoyancy_fractions(model, states):
    """(poses, mesh bodies): the submerged fraction the numpy surface cut gives."""
    i = model.surface.mesh_bodies
    out = []
    for state in states:
        n_b = quat_to_R(state[:, 3:7])[:, 2]
        out.append(submerged(model.surface, state[:, 2], n_b, len(model.names))[0][i])
    return np.array(out)


def test_every_mesh_body_cut_is_behind_its_own_conditional(raybot):
    model, _, _ = raybot
    step = step_functions(model.spec, math.inf).step
    switches = [f for f in step.find_functions() if f.class_name() == "Switch"]
    assert len(model.surface.mesh_bodies) == 8 and len(switches) == 8
