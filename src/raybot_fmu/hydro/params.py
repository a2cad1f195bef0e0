"""Hydrodynamic parameters of a vehicle file: the fluid ([environment]) and each body ([body.hydro]).

Keys, units and defaults are listed in docs/hydrodynamics.md. Parsing checks form and range with
`Table`; `complete_body_hydro` adds the checks and defaults that need the body (its shape), and is
run by `parse_body_hydro` when the body is known and again by `compile_hydro` for every body.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from ..errors import VehicleFileError
from ..tables import Table

DEFAULT_DENSITY = 1000.0  # kg/m^3, fresh water (the RayBot tests are in a tank)

if TYPE_CHECKING:
    from ..spec import BodySpec

ZERO_NORM = 1e-12  # a direction vector shorter than this has no direction
PERPENDICULAR_TOL = 1e-6  # |cos| allowed between chord and normal


@dataclass(frozen=True)
class EnvironmentSpec:
    """The water: density and a uniform current u_c(t) = current + amplitude * sin(2 pi f t + phase), inertial frame."""

    water_density: float = DEFAULT_DENSITY  # kg/m^3
    current: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s, inertial
    current_amplitude: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s, per inertial axis
    current_frequency: np.ndarray = field(default_factory=lambda: np.zeros(3))  # Hz, per inertial axis
    current_phase: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad, per inertial axis
    current_terms: bool = False  # keep the current terms with a zero current: `current` stays a settable parameter


@dataclass(frozen=True)
class BodyHydroSpec:
    """Per-body hydrodynamic coefficients and the on/off switch of every term (body frame, SI)."""

    buoyancy: bool = True
    added_mass: bool = True  # C_A(nu_r) nu_r and the current's M_A nu_c_dot; M_A itself goes to the dynamics
    drag: bool = True
    lift: bool = True
    froude_krylov: bool = True
    unsteady_lift: bool = False
    leading_edge_suction: bool = False
    drag_linear: np.ndarray = field(default_factory=lambda: np.zeros(6))  # N s/m (x3), N m s/rad (x3)
    drag_quadratic: np.ndarray = field(default_factory=lambda: np.zeros(6))  # N s^2/m^2 (x3), N m s^2/rad^2 (x3)
    drag_coefficient: np.ndarray = field(default_factory=lambda: np.zeros(3))  # C_d per body axis, on the projected area
    drag_center: np.ndarray | None = None  # m, body frame; None: the body's centre of buoyancy
    lift_area: float = 0.0  # A_cs, m^2; 0: no lifting surface
    chord: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))  # c_cs, unit, towards the leading edge
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))  # n_cs, unit
    chord_length: float | None = None  # m; None: the shape's extent along `chord`
    leading_edge: np.ndarray | None = None  # m, body frame, mid-span point of the leading edge
    center_of_pressure: np.ndarray | None = None  # m, body frame, fixed; None: placed on the chord (cp_geometry)
    cp_chord_fraction: float = 0.25  # x_0: the CP's distance behind the leading edge at small attack angles / chord
    cp_travel: bool | None = None  # CP moves to mid-chord as |alpha| -> 90 deg; None: unless center_of_pressure
    cp_net_of_munk: bool = False  # the CP law is the total's: N is placed net of the Munk moment C_A carries
    normal_coefficient: float = 0.0  # C_N0
    tangential_coefficient: float = 0.0  # C_T0
    stall_angle: float = np.pi / 4  # delta_stall, rad
    suction_efficiency: float = 1.0  # eta_s of the leading-edge suction
    post_stall: bool = False  # C_N rises from its stall value to normal_coefficient_90 at 90 deg (else held)
    normal_coefficient_90: float = 1.17  # C_N90 of a flat plate broadside to the flow (Hoerner: disc, square)
    reactive_thrust: bool = False  # Lighthill's momentum flux of the added mass shed at the trailing edge
    trailing_edge: np.ndarray | None = None  # m, body frame, mid-span point; None: chord_length behind leading_edge
    trailing_edge_height: float | None = None  # m, span d of the trailing edge; None: shape's extent along c x n


def parse_environment(table: Table | None) -> EnvironmentSpec:
    """The [environment] table (None: still water of 1000 kg/m^3)."""
    if table is None:
        return EnvironmentSpec()
    env = EnvironmentSpec(
        water_density=table.get_float("water_density", DEFAULT_DENSITY, positive=True),
        current=table.get_array("current", (3,), np.zeros(3)),
        current_amplitude=table.get_array("current_amplitude", (3,), np.zeros(3)),
        current_frequency=table.get_array("current_frequency", (3,), np.zeros(3), nonnegative=True),
        current_phase=table.get_array("current_phase", (3,), np.zeros(3)),
        current_terms=table.get_bool("current_terms", False))
    still = (env.current_frequency == 0) & (env.current_amplitude != 0)
    if np.any(still):
        axis = "xyz"[int(np.argmax(still))]
        raise table.error("current_amplitude", f"a {axis} amplitude needs a non-zero current_frequency on that "
                                               f"axis (a constant current goes in 'current')")
    table.finish()
    return env


def _unit(table: Table, key: str, default) -> np.ndarray:
    v = table.get_array(key, (3,), default)
    n = np.linalg.norm(v)
    if n < ZERO_NORM:
        raise table.error(key, f"must not be zero (it gives a direction), got {list(v)}")
    return v / n


def _optional_array(table: Table, key: str):
    return table.get_array(key, (3,)) if table.has(key) else None


def parse_body_hydro(table: Table, body: BodySpec | None = None) -> BodyHydroSpec:
    """The [body.hydro] table of one body; `body` (when known) completes the shape-dependent defaults."""
    d = BodyHydroSpec()
    switches = {k: table.get_bool(k, getattr(d, k)) for k in
                ("buoyancy", "added_mass", "drag", "lift", "froude_krylov", "unsteady_lift", "leading_edge_suction",
                 "post_stall", "reactive_thrust", "cp_net_of_munk")}
    spec = BodyHydroSpec(
        **switches,
        drag_linear=table.get_array("drag_linear", (6,), d.drag_linear, nonnegative=True),
        drag_quadratic=table.get_array("drag_quadratic", (6,), d.drag_quadratic, nonnegative=True),
        drag_coefficient=table.get_array("drag_coefficient", (3,), d.drag_coefficient, nonnegative=True),
        drag_center=_optional_array(table, "drag_center"),
        lift_area=table.get_float("lift_area", 0.0, nonnegative=True),
        chord=_unit(table, "chord", d.chord),
        normal=_unit(table, "normal", d.normal),
        chord_length=table.get_float("chord_length", positive=True) if table.has("chord_length") else None,
        leading_edge=_optional_array(table, "leading_edge"),
        center_of_pressure=_optional_array(table, "center_of_pressure"),
        cp_chord_fraction=table.get_float("cp_chord_fraction", d.cp_chord_fraction, low=0.0, high=1.0),
        cp_travel=table.get_bool("cp_travel") if table.has("cp_travel") else None,
        normal_coefficient=table.get_float("normal_coefficient", d.normal_coefficient),
        tangential_coefficient=table.get_float("tangential_coefficient", d.tangential_coefficient),
        stall_angle=table.get_float("stall_angle", d.stall_angle, positive=True, high=np.pi / 2),
        suction_efficiency=table.get_float("suction_efficiency", d.suction_efficiency, low=0.0, high=1.0),
        normal_coefficient_90=table.get_float("normal_coefficient_90", d.normal_coefficient_90, nonnegative=True),
        trailing_edge=_optional_array(table, "trailing_edge"),
        trailing_edge_height=(table.get_float("trailing_edge_height", positive=True)
                              if table.has("trailing_edge_height") else None))
    _check_surface_axes(spec, table.error)
    if spec.leading_edge is not None and spec.center_of_pressure is not None:
        raise table.error("center_of_pressure", "give either leading_edge or center_of_pressure, not both")
    for key in ("unsteady_lift", "leading_edge_suction", "post_stall", "reactive_thrust", "cp_net_of_munk"):
        if getattr(spec, key) and spec.lift_area == 0.0:
            raise table.error(key, "needs a lifting surface (lift_area > 0)")
    if spec.cp_net_of_munk and spec.normal_coefficient <= 0:
        raise table.error("normal_coefficient", "must be > 0 with cp_net_of_munk (the Munk lever divides by C_N)")
    if spec.post_stall and spec.stall_angle >= np.pi / 2:
        raise table.error("stall_angle", "must be below pi/2 with post_stall (there is no range beyond stall)")
    if spec.leading_edge_suction and spec.stall_angle >= np.pi / 2:
        raise table.error("stall_angle", "must be below pi/2 with leading_edge_suction (the suction "
                                         "N tan(alpha) has no limit at 90 deg)")
    table.finish()
    return spec if body is None else complete_body_hydro(spec, body, table.error)


def _extent(shape, direction: np.ndarray) -> float:
    """Length of the shape's bounding box along a unit direction (body frame)."""
    return float(2.0 * np.abs(direction) @ shape.half_extents())


def _check_surface_axes(spec: BodyHydroSpec, error) -> None:
    """chord and normal: unit vectors, perpendicular to each other."""
    for key in ("chord", "normal"):
        if abs(float(np.linalg.norm(getattr(spec, key))) - 1.0) > PERPENDICULAR_TOL:
            raise error(key, f"must be a unit vector, got {list(getattr(spec, key))}")
    cos = abs(float(spec.chord @ spec.normal))
    if cos > PERPENDICULAR_TOL:
        angle = np.degrees(np.arccos(min(cos, 1.0)))
        raise error("normal", f"must be perpendicular to chord; the angle between them is {angle:.6g} deg")


def complete_body_hydro(spec: BodyHydroSpec, body: BodySpec, error) -> BodyHydroSpec:
    """Check `spec` against its body and fill chord_length, leading_edge and cp_travel; error(key, msg) reports.

    Idempotent: compile_hydro runs it again on completed specs, also with traced parameter values (it then
    tests only the structure: switches, shapes, and what is still missing).
    """
    _check_surface_axes(spec, error)
    if body.shape is None and np.any(spec.drag_coefficient > 0):
        raise error("drag_coefficient", "needs the body's [body.shape] for the projected areas")
    fixed = spec.center_of_pressure is not None
    if fixed and spec.cp_travel:
        raise error("cp_travel", "a fixed center_of_pressure cannot travel: give leading_edge (or let the shape "
                                 "place it) and cp_chord_fraction instead, or set cp_travel = false")
    chord_length, leading_edge = spec.chord_length, spec.leading_edge
    if not fixed and (chord_length is None or leading_edge is None) and spec.lift_area > 0:
        if chord_length is None:
            if body.shape is None:
                raise error("chord_length", "required for a lifting surface on a body without a shape")
            chord_length = _extent(body.shape, spec.chord)
        if leading_edge is None:
            centre = np.zeros(3) if body.shape is None else np.asarray(body.shape.center, dtype=float)
            leading_edge = centre + 0.5 * chord_length * spec.chord
    if spec.unsteady_lift and chord_length is None:
        if body.shape is None:
            raise error("chord_length", "required by unsteady_lift (the semi-chord sets the wake's time scale)")
        chord_length = _extent(body.shape, spec.chord)
    trailing_edge, height = spec.trailing_edge, spec.trailing_edge_height
    if spec.reactive_thrust:
        if trailing_edge is None:
            if leading_edge is None:
                raise error("trailing_edge", "required by reactive_thrust with a fixed center_of_pressure "
                                             "(no leading edge to measure the chord from)")
            trailing_edge = leading_edge - chord_length * spec.chord
        if height is None:
            if body.shape is None:
                raise error("trailing_edge_height", "required by reactive_thrust on a body without a shape")
            height = _extent(body.shape, np.cross(spec.chord, spec.normal))
    return replace(spec, chord_length=chord_length, leading_edge=leading_edge, trailing_edge=trailing_edge,
                   trailing_edge_height=height, cp_travel=not fixed and spec.cp_travel is not False)


def cp_geometry(spec: BodyHydroSpec) -> tuple[np.ndarray, float]:
    """(r_0, e) of a completed lifting surface: r_CP(alpha) = r_0 + e sign(v_av.c) (1 - 2|alpha_f|/pi) c_cs.

    Travelling CP: r_0 = leading_edge - c/2 c_cs (mid-chord), e = (1/2 - x_0) c, so r_CP is x_0 c behind the
    edge meeting the flow at small |alpha_f| and at mid-chord at 90 deg. Otherwise r_CP = r_0 is fixed: the
    given center_of_pressure, or x_0 c behind the leading edge (e = 0).
    """
    if spec.center_of_pressure is not None:
        return np.asarray(spec.center_of_pressure, dtype=float), 0.0
    x0, c = spec.cp_chord_fraction, spec.chord_length
    if spec.cp_travel:
        return spec.leading_edge - 0.5 * c * spec.chord, (0.5 - x0) * c
    return spec.leading_edge - x0 * c * spec.chord, 0.0


def body_hydro_error(source: str, body_name: str):
    """The error(key, message) of a body's [body.hydro] section, for checks made outside the loader."""
    return partial(VehicleFileError, source, f"body '{body_name}'.hydro")
