"""Compile a VehicleSpec into the immutable multibody model (arrays), and its initial state.

Bodies are numbered in file order, the inertial frame ("world") is index N. The initial
configuration is the root body's [initial] pose (or the world) followed by forward kinematics
through a spanning tree of the joint graph with every joint's initial coordinates; joints that
close a loop must then already be satisfied (else the file is refused, naming the joint).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from ..errors import VehicleFileError
from ..linalg import inverse
from ..spatial import cross, quat_conj, quat_from_axis_angle, quat_mul, quat_normalize, quat_to_R
from ..spec import JOINT_DOFS, WORLD, VehicleSpec
from . import constraints as cons
from .joints import HINGE, SLIDER, UNIVERSAL_1, UNIVERSAL_2, CoordinateSet
from ..compiled import KeepsCompiled
from .kernels import Kernels
from .rigid_body import cg_shift, generalized_inertia

LOOP_CLOSURE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class MultibodyModel(KeepsCompiled):
    """Everything constant of a multibody system; see compile_model."""

    body_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    coordinate_names: tuple[str, ...]  # "<joint>" or "<joint>[1]", "<joint>[2]" for universal joints
    mass: np.ndarray  # (N,)
    r_g: np.ndarray  # (N, 3) CG in the body frame
    M_rb: np.ndarray  # (N, 6, 6) eq. (2)
    M_a: np.ndarray  # (N, 6, 6) added mass
    M_inv: np.ndarray  # (N+1, 6, 6) inverse of M_rb + M_a; zero for the world
    gravity: float
    design_r: np.ndarray  # (N+1, 3)
    design_q: np.ndarray  # (N+1, 4)
    constraints: cons.ConstraintSet
    coords: CoordinateSet
    method: str
    position_tolerance: float
    velocity_tolerance: float
    max_iterations: int
    time_step: float
    source: str = field(metadata={"origin": True})  # the vehicle file, for messages (not content: compiled.digest)
    to_cg: np.ndarray  # (N, 6, 6) (p, h_G) = to_cg mu: body momentum about O -> about the CG (rigid_body.cg_shift)
    B: np.ndarray  # (N, 6, 6) nu = B (p, h_G) = M^-1 mu from the momentum about the CG
    limited: np.ndarray  # (n_coords,) bool: the coordinate has a finite lower or upper limit

    @property
    def n_bodies(self) -> int:
        return len(self.body_names)

    @property
    def kernels(self) -> Kernels:
        """The traced step phases (kernels.py), each traced on its first use and kept."""
        return self._kept("_compiled_kernels", lambda: Kernels(self))


@dataclass(frozen=True)
class BodyState:
    """State of all bodies (seed eq. 1: 13 states per body) and the last step's solver report."""

    t: float
    r: np.ndarray  # (N, 3) inertial position of each body origin
    q: np.ndarray  # (N, 4) unit quaternion body -> inertial
    nu: np.ndarray  # (N, 6) body-frame (v, w)
    acceleration: np.ndarray  # (N, 6) (nu+ - nu) / dt over the last step, body frame
    iterations: int = 0  # impulse iterations of the position stage in the last step
    position_residual: float = 0.0  # max |C| after the step [m or rad]
    velocity_residual: float = 0.0  # max |dC/dt| after the step [m/s or rad/s]
    converged: bool = True
    system: np.ndarray | None = field(default=None, compare=False, repr=False)  # engine cache: the packed
    # constraint system at (r, q) (engine.step_function); None: recomputed

    @property
    def v(self):
        return self.nu[:, :3]

    @property
    def w(self):
        return self.nu[:, 3:]


def inertia_terms(mass, inertia_cg, r_g, added_mass):
    """Eq. (2) M_RB, M^-1 = (M_RB + M_A)^-1 with a zero block for the world (N+1, 6, 6), B = M^-1 T(r_g) (N, 6, 6)
    and the elimination pivots of M (N, 6; all > 0 iff M is positive definite); floats or traced symbols."""
    M_rb = generalized_inertia(mass, inertia_cg, r_g)
    inv, pivots = inverse(M_rb + added_mass)
    M_inv = np.concatenate([inv, np.zeros((1, 6, 6), dtype=inv.dtype)])
    return M_rb, M_inv, inv @ cg_shift(r_g), pivots


# the model's fields that depend on parameters (the dynamics FMU's), in the order of the constants vector c
CONSTANT_FIELDS = ("mass", "M_rb", "M_a", "M_inv", "B", "gravity", "stiffness", "damping", "position_tolerance",
                   "velocity_tolerance")
_COORDINATE_FIELDS = ("stiffness", "damping")


def constant_shapes(model: "MultibodyModel") -> dict[str, tuple[int, ...]]:
    """Shape of each CONSTANT_FIELDS entry (M_inv without the world's zero block)."""
    N, n = model.n_bodies, model.coords.size
    return {"mass": (N,), "M_rb": (N, 6, 6), "M_a": (N, 6, 6), "M_inv": (N, 6, 6), "B": (N, 6, 6), "gravity": (),
            "stiffness": (n,), "damping": (n,), "position_tolerance": (), "velocity_tolerance": ()}


def constants(model: "MultibodyModel") -> np.ndarray:
    """The model's parameter-dependent fields as one vector c (CONSTANT_FIELDS order)."""
    def value(name):
        if name in _COORDINATE_FIELDS:
            return getattr(model.coords, name)
        return model.M_inv[:-1] if name == "M_inv" else getattr(model, name)
    return np.concatenate([np.ravel(value(k)) for k in CONSTANT_FIELDS]).astype(float)


_FOLDED_FIELDS = ("mass", "M_rb", "M_a", "M_inv", "B")  # their zeros are structure (fixed when traced)


def constant_pattern(model: "MultibodyModel") -> np.ndarray:
    """The entries of the constants vector that the traced step takes as inputs: all, except the zeros of the
    inertia terms (a body's M_RB, M_A, M^-1, B), which are folded into the traced code as structure."""
    keep, at = [], 0
    value = constants(model)
    for name, shape in constant_shapes(model).items():
        size = int(np.prod(shape))
        keep.append(value[at:at + size] != 0.0 if name in _FOLDED_FIELDS else np.ones(size, dtype=bool))
        at += size
    return np.concatenate(keep)


def with_constants(model: "MultibodyModel", c, keep: np.ndarray | None = None) -> "MultibodyModel":
    """The model with its parameter-dependent fields taken from the vector c (numbers or traced symbols);
    with `keep` (constant_pattern), c holds only the kept entries and the others are zero."""
    if keep is not None:
        full = np.zeros(keep.shape, dtype=object)
        full[keep] = list(c)
        c = full
    fields, at = {}, 0
    for name, shape in constant_shapes(model).items():
        size = int(np.prod(shape))
        fields[name] = np.asarray(c[at:at + size]).reshape(shape)  # scalars as 0-d arrays (stay numpy for symbols)
        at += size
    fields["M_inv"] = np.concatenate([fields["M_inv"], np.zeros((1, 6, 6), dtype=fields["M_inv"].dtype)])
    coords = replace(model.coords, **{k: fields.pop(k) for k in _COORDINATE_FIELDS})
    return replace(model, coords=coords, **fields)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def compile_model(spec: VehicleSpec) -> MultibodyModel:
    """Spec -> model: eq. (2) inertias (+ M_A), primitive constraints, joint coordinates."""
    names = [b.name for b in spec.bodies]
    index = {n: i for i, n in enumerate(names)}
    N = len(names)
    index[WORLD] = N
    mass = np.array([b.mass for b in spec.bodies], dtype=float)
    r_g = np.array([b.center_of_gravity for b in spec.bodies], dtype=float).reshape(N, 3)
    I_cg = np.array([b.inertia for b in spec.bodies], dtype=float).reshape(N, 3, 3)
    M_a = np.array([np.zeros((6, 6)) if b.added_mass is None else b.added_mass for b in spec.bodies])
    M_rb, M_inv, B, _ = inertia_terms(mass, I_cg, r_g, M_a)
    design_r = np.vstack([np.array([b.position for b in spec.bodies], dtype=float).reshape(N, 3), np.zeros(3)])
    design_q = np.vstack([quat_normalize(np.array([b.orientation for b in spec.bodies], dtype=float).reshape(N, 4)),
                          [1.0, 0, 0, 0]])

    records, coord_rows, coord_names = [], [], []
    for j, js in enumerate(spec.joints):
        a, b = index[js.parent], index[js.child]
        q_ab0 = quat_mul(quat_conj(design_q[a]), design_q[b])
        R_ab0 = quat_to_R(q_ab0)
        ea = _unit(js.axis) if js.axis is not None else np.array([1.0, 0, 0])
        eb = R_ab0.T @ ea
        e2 = _unit(js.second_axis) if js.second_axis is not None else eb
        rec = SimpleNamespace(kind=js.kind, a=a, b=b, sa=np.asarray(js.parent_anchor, float),
                              sb=np.asarray(js.child_anchor, float), ea=ea, eb=eb, e2=e2)
        records.append(rec)
        n = JOINT_DOFS[js.kind]
        kinds = {"hinge": [HINGE], "slider": [SLIDER], "universal": [UNIVERSAL_1, UNIVERSAL_2]}.get(js.kind, [])
        limits = js.limits if js.limits else [(-np.inf, np.inf)] * n
        for k, code in enumerate(kinds):
            coord_rows.append((j, code, a, b, rec.sa, rec.sb, ea, e2 if js.kind == "universal" else eb, q_ab0,
                               js.stiffness[k] if js.stiffness else 0.0, js.damping[k] if js.damping else 0.0,
                               limits[k][0], limits[k][1]))
            coord_names.append(js.coordinate_names[k])
    cols = list(zip(*coord_rows)) if coord_rows else [()] * 13
    as_arr = lambda c, w=None: np.array(c, dtype=float).reshape((-1,) + ((w,) if w else ()))
    coords = CoordinateSet(
        joint=np.array(cols[0], dtype=int), kind=np.array(cols[1], dtype=int),
        a=np.array(cols[2], dtype=int), b=np.array(cols[3], dtype=int),
        sa=as_arr(cols[4], 3), sb=as_arr(cols[5], 3), axis_a=as_arr(cols[6], 3), axis_b=as_arr(cols[7], 3),
        q_ab0=as_arr(cols[8], 4), stiffness=as_arr(cols[9]), damping=as_arr(cols[10]),
        lower=as_arr(cols[11]), upper=as_arr(cols[12]))
    s = spec.solver
    return MultibodyModel(
        body_names=tuple(names), joint_names=tuple(j.name for j in spec.joints),
        coordinate_names=tuple(coord_names), mass=mass, r_g=r_g, M_rb=M_rb, M_a=M_a, M_inv=M_inv,
        gravity=spec.gravity, design_r=design_r, design_q=design_q,
        constraints=cons.build_constraints(records, N, design_q), coords=coords,
        method=s.method, position_tolerance=s.position_tolerance, velocity_tolerance=s.velocity_tolerance,
        max_iterations=s.max_iterations, time_step=s.time_step, source=spec.source,
        to_cg=cg_shift(-r_g), B=B, limited=np.isfinite(coords.lower) | np.isfinite(coords.upper))


def _relative_rotation(js, q_ab0, ea, e2):
    """q_a^-1 q_b of a joint at its initial coordinates (hinge: exp(eta e_a) q_ab0; universal: two axes)."""
    if js.kind == "hinge":
        return quat_mul(quat_from_axis_angle(ea, js.initial[0]), q_ab0)
    if js.kind == "universal":
        return quat_mul(quat_mul(quat_from_axis_angle(ea, js.initial[0]), q_ab0),
                        quat_from_axis_angle(e2, js.initial[1]))
    return q_ab0


def _initial_relative_velocity(js, Ra, Rb, ea, e2):
    """(relative angular velocity, relative anchor velocity) in the inertial frame from initial rates."""
    rate = js.initial_rate
    if js.kind == "hinge":
        return rate[0] * (Ra @ ea), np.zeros(3)
    if js.kind == "universal":
        return rate[0] * (Ra @ ea) + rate[1] * (Rb @ e2), np.zeros(3)
    if js.kind == "slider":
        return np.zeros(3), rate[0] * (Ra @ ea)
    return np.zeros(3), np.zeros(3)


def attached_to_world(spec: VehicleSpec) -> bool:
    """Whether a joint connects the vehicle to "world" (then [initial] is ignored)."""
    return any(WORLD in (j.parent, j.child) for j in spec.joints)


def initial_state(model: MultibodyModel, spec: VehicleSpec) -> BodyState:
    """Place the bodies by forward kinematics from the root and the joints' initial coordinates."""
    N = model.n_bodies
    index = {n: i for i, n in enumerate(model.body_names)}
    index[WORLD] = N
    r = np.zeros((N + 1, 3))
    q = np.tile([1.0, 0, 0, 0], (N + 1, 1))
    w_w = np.zeros((N + 1, 3))  # inertial-frame angular velocity
    v_w = np.zeros((N + 1, 3))  # inertial-frame velocity of the body origin
    placed = np.zeros(N + 1, dtype=bool)
    if attached_to_world(spec):
        root = N
    else:
        root = index[spec.root] if spec.root else 0
        r[root] = spec.initial.position
        q[root] = quat_normalize(np.asarray(spec.initial.orientation, float))
        R = quat_to_R(q[root])
        v_w[root] = R @ np.asarray(spec.initial.velocity, float)
        w_w[root] = R @ np.asarray(spec.initial.angular_velocity, float)
    placed[root] = True
    adjacency = {i: [] for i in range(N + 1)}
    for j, js in enumerate(spec.joints):
        adjacency[index[js.parent]].append(j)
        adjacency[index[js.child]].append(j)
    queue = deque([root])
    tree = set()
    while queue:
        i = queue.popleft()
        for j in adjacency[i]:
            js = spec.joints[j]
            a, b = index[js.parent], index[js.child]
            if placed[a] and placed[b]:
                continue
            tree.add(j)
            rec_ea = model.coords.axis_a[model.coords.joint == j]
            ea = rec_ea[0] if len(rec_ea) else np.array([1.0, 0, 0])
            q_ab0 = quat_mul(quat_conj(model.design_q[a]), model.design_q[b])
            e2 = np.asarray(js.second_axis, float) / np.linalg.norm(js.second_axis) if js.second_axis is not None else ea
            q_ab = _relative_rotation(js, q_ab0, ea, e2)
            sa, sb = np.asarray(js.parent_anchor, float), np.asarray(js.child_anchor, float)
            slide = js.initial[0] if js.kind == "slider" else 0.0
            if placed[a]:  # place the child
                q[b] = quat_normalize(quat_mul(q[a], q_ab))
                Ra, Rb = quat_to_R(q[a]), quat_to_R(q[b])
                p = r[a] + Ra @ sa + slide * (Ra @ ea)
                r[b] = p - Rb @ sb
                dw, dv = _initial_relative_velocity(js, Ra, Rb, ea, e2)
                w_w[b] = w_w[a] + dw
                v_p = v_w[a] + cross(w_w[a], p - r[a]) + dv
                v_w[b] = v_p + cross(w_w[b], r[b] - p)
                placed[b] = True
                queue.append(b)
            else:  # place the parent from its child
                q[a] = quat_normalize(quat_mul(q[b], quat_conj(q_ab)))
                Ra, Rb = quat_to_R(q[a]), quat_to_R(q[b])
                p = r[b] + Rb @ sb
                r[a] = p - slide * (Ra @ ea) - Ra @ sa
                dw, dv = _initial_relative_velocity(js, Ra, Rb, ea, e2)
                w_w[a] = w_w[b] - dw
                v_p = v_w[b] + cross(w_w[b], p - r[b]) - dv
                v_w[a] = v_p + cross(w_w[a], r[a] - p)
                placed[a] = True
                queue.append(a)
    R = quat_to_R(q)
    err = cons.evaluate(model.constraints, r, R, q, geometry=False)
    if err.size and np.max(np.abs(err)) > LOOP_CLOSURE_TOLERANCE:
        row = int(np.argmax(np.abs(err)))
        name = model.joint_names[model.constraints.row_joint[row]]
        raise VehicleFileError(spec.source, f"joint '{name}'", "initial",
                               f"the initial joint coordinates do not close the kinematic loop "
                               f"(constraint error {np.max(np.abs(err)):.3g} at this joint)")
    nu = np.zeros((N, 6))
    Rt = np.swapaxes(R[:N], -1, -2)
    nu[:, :3] = np.einsum("nij,nj->ni", Rt, v_w[:N])
    nu[:, 3:] = np.einsum("nij,nj->ni", Rt, w_w[:N])
    return BodyState(t=0.0, r=r[:N].copy(), q=q[:N].copy(), nu=nu, acceleration=np.zeros((N, 6)))
