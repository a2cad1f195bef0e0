"""Plain, frozen description of a vehicle: what a vehicle file (or Python code) declares.

Frames: the *design frame* is the frame in which the vehicle is drawn; each body's `position` and
`orientation` place its body frame in the design frame and define the zero of every joint
coordinate. A vehicle attached to "world" by a joint is drawn directly in the inertial frame.
Units are SI; quaternions are (w, x, y, z), body -> design/inertial.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

MIN_TIME_STEP = 1e-6  # s, the smallest [solver] time_step: below it a second of simulation costs hours
WORLD = "world"

SHAPE_KINDS = ("box", "ellipsoid", "sphere", "cylinder")
JOINT_KINDS = ("hinge", "ball", "universal", "slider", "fixed")
# number of joint coordinates (angles or, for a slider, a displacement) of each joint kind
JOINT_DOFS = {"hinge": 1, "ball": 0, "universal": 2, "slider": 1, "fixed": 0}
SOLVER_METHODS = ("lgs", "sequential")


@dataclass(frozen=True)
class Shape:
    """Geometry of a body for buoyancy and hydrodynamics, aligned with the body axes.

    box: dimensions = full lengths (lx, ly, lz); ellipsoid: semi-axes (a, b, c);
    sphere: (radius,); cylinder: (radius, length) with its axis along body X.
    `center` is the geometric centre in the body frame.
    """

    kind: str
    dimensions: tuple[float, ...]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def volume(self) -> float:
        d = self.dimensions
        if self.kind == "box":
            return d[0] * d[1] * d[2]
        if self.kind == "ellipsoid":
            return 4.0 / 3.0 * np.pi * d[0] * d[1] * d[2]
        if self.kind == "sphere":
            return 4.0 / 3.0 * np.pi * d[0] ** 3
        if self.kind == "cylinder":
            return np.pi * d[0] ** 2 * d[1]
        raise ValueError(f"unknown shape kind {self.kind!r}")

    def half_extents(self) -> np.ndarray:
        """Half sizes along body X, Y, Z (the bounding box about `center`)."""
        d = self.dimensions
        if self.kind == "box":
            return 0.5 * np.array(d, dtype=float)
        if self.kind == "ellipsoid":
            return np.array(d, dtype=float)
        if self.kind == "sphere":
            return np.full(3, float(d[0]))
        return np.array([0.5 * d[1], d[0], d[0]], dtype=float)


@dataclass(frozen=True)
class BodySpec:
    """One rigid body L_i: inertia about its CG in body axes, CG/CB in the body frame, design pose."""

    name: str
    mass: float
    inertia: np.ndarray  # (3, 3) about the CG, body axes
    center_of_gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    center_of_buoyancy: np.ndarray | None = None  # default: shape centre, else the CG
    volume: float = 0.0  # displaced volume when fully submerged [m^3]
    shape: Shape | None = None
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # design pose
    orientation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    added_mass: np.ndarray | None = None  # (6, 6) M_A about the body origin, body axes
    hydro: Any = None  # hydrodynamic coefficients (raybot_fmu.hydro), None = no fluid loads


@dataclass(frozen=True)
class JointSpec:
    """A joint between `parent` (a body or "world") and `child`.

    Anchors are the joint point in each body's frame (they coincide in the design pose).
    `axis` is given in the parent frame (hinge and slider axis, first universal axis);
    `second_axis` in the child frame (universal only). Per coordinate: stiffness D1, damping D2,
    initial value and rate, optional (lower, upper) limits. Torque on the child about the axis:
    tau = -D1*eta - D2*eta_dot + u (u the actuation effort); the parent gets the reaction.
    """

    name: str
    kind: str
    parent: str
    child: str
    parent_anchor: np.ndarray
    child_anchor: np.ndarray
    axis: np.ndarray | None = None
    second_axis: np.ndarray | None = None
    stiffness: tuple[float, ...] = ()
    damping: tuple[float, ...] = ()
    initial: tuple[float, ...] = ()
    initial_rate: tuple[float, ...] = ()
    limits: tuple[tuple[float, float], ...] | None = None

    @property
    def dofs(self) -> int:
        return JOINT_DOFS[self.kind]

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """"<name>" for a one-coordinate joint, "<name>[1]", "<name>[2]" for a universal joint."""
        n = self.dofs
        return (self.name,) if n == 1 else tuple(f"{self.name}[{k + 1}]" for k in range(n))


@dataclass(frozen=True)
class PayloadSpec:
    """A point mass carried inside `body` (default: the root body) at `position` (m, that body's frame).

    It adds mass and moves the body's CG and inertia (`with_payloads`); it displaces no water.
    """

    name: str
    mass: float
    position: np.ndarray
    body: str | None = None


@dataclass(frozen=True)
class InitialSpec:
    """Initial pose and body-frame velocity of the root body (ignored when attached to world)."""

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class SolverSpec:
    """Impulse solver settings: method, tolerances (m, rad; m/s, rad/s), iteration cap, step."""

    method: str = "lgs"
    position_tolerance: float = 1e-9
    velocity_tolerance: float = 1e-9
    max_iterations: int = 50
    time_step: float = 1e-3


@dataclass(frozen=True)
class VehicleSpec:
    """A whole vehicle. `source` names the file it came from (or "<python>"): where it came from, for messages,
    not what it is (an "origin" field, left out of its content digest, compiled.digest)."""

    name: str
    bodies: tuple[BodySpec, ...]
    joints: tuple[JointSpec, ...] = ()
    root: str | None = None  # body placed by `initial`; default: the first body
    gravity: float = 9.81
    initial: InitialSpec = field(default_factory=InitialSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    description: str = ""
    environment: Any = None  # fluid: density, current (raybot_fmu.hydro)
    actuator: Any = None  # tendon-servo actuator (raybot_fmu.actuator)
    controller: Any = None  # tailbeat controller (raybot_fmu.controller)
    source: str = field(default="<python>", metadata={"origin": True})

    def body_index(self, name: str) -> int:
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise KeyError(name)
