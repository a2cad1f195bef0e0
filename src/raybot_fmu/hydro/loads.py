"""The hydrodynamic loads of all bodies: compiled model, filter state, and the per-step wrench.

fluid_wrenches returns, per body, the body-frame force and moment about the body origin of
buoyancy + added-mass Coriolis and current terms + Froude-Krylov + drag + lift + the reactive thrust
of shedding trailing edges: every fluid load
except -M_A nu_dot, because M_A is an inertia of the dynamics (HydroModel.added_mass).
Gravity is the dynamics' too. Bodies are hydrodynamically independent (seed II.C).
`loads` is written once with numpy and is only evaluated compiled: `step_functions` traces it with
CasADi SX object arrays (value-dependent choices such as the surface cut's cases and stall go through
spatial.less/where; a mesh body's surface cut runs only when its bounding box crosses the surface,
compiled.Guards), the parameters (`parameters.py`) entering as a vector, into the component's whole
step: x = (t, Jones lag states), u = the body states, y = the wrenches. HydrodynamicLoads.fmu and
`fluid_wrenches` evaluate that one Function; fluid_wrenches checks the inputs in Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputValueError, refuse_non_finite
from ..compiled import Kernel, KeepsCompiled, Recipe, everywhere, flat_kernel, loaded, whole_step
from ..spatial import array_of, as_array, quat_normalize, sign
from .added_mass import added_mass_coriolis
from .buoyancy import SurfaceGeometry, buoyancy_force, compile_surface_geometry, submerged
from .current import current_velocity
from .drag import drag_wrench
from .geometry import cross, point_transform, projected_areas
from .lift import folded_attack_angle, lift_force, munk_arm, normal_coefficient
from .parameters import moving_water, parameter_rules, parameter_values, parameters, with_parameters
from .params import BodyHydroSpec, EnvironmentSpec, body_hydro_error, complete_body_hydro, cp_geometry
from .reactive import trailing_edge_force
from .unsteady import advance_lags, circulatory_force

NO_LOADS = BodyHydroSpec(buoyancy=False, added_mass=False, drag=False, lift=False, froude_krylov=False)
# the parts of a body's fluid force F that `loads` also returns, each (N, 3) in the body frame; they sum to F
LOAD_PARTS = (("buoyancy", "buoyancy (hydrostatic, surface cut; + Froude-Krylov of an accelerating current)"),
              ("added_mass", "added-mass force -C_A(nu_r) nu_r + M_A nu_c_dot (no -M_A nu_dot)"),
              ("drag", "drag"), ("lift", "lift/normal and tangential force of the lifting surface"),
              ("reactive", "reactive thrust of the shedding trailing edge"))


@dataclass(frozen=True)
class HydroModel(KeepsCompiled):
    """Arrays over the N bodies (switched-off terms have zero coefficients); lifting surfaces over L of them.
    Coefficients are traced expressions in a model compiled from a spec with traced parameter values."""

    spec: object  # the VehicleSpec it was compiled from, [body.hydro] completed (parameters.parameter_values)
    names: tuple[str, ...]
    density: float
    gravity: float
    environment: EnvironmentSpec
    buoyancy_volume: np.ndarray  # (N,) fully submerged volume, 0 where buoyancy is off
    froude_krylov_volume: np.ndarray  # (N,) the same for the Froude-Krylov force
    center_of_buoyancy: np.ndarray  # (N, 3) fully submerged
    surface: SurfaceGeometry
    added_mass: np.ndarray  # (N, 6, 6) M_A about the origin: the dynamics adds it to M_i
    drag_linear: np.ndarray  # (N, 6)
    drag_quadratic: np.ndarray  # (N, 6)
    drag_transform: np.ndarray  # (N, 6, 6) point_transform of each drag centre
    lift_bodies: np.ndarray  # (L,) body indices
    chord: np.ndarray  # (L, 3)
    normal: np.ndarray  # (L, 3)
    cp_reference: np.ndarray  # (L, 3) r_0 of params.cp_geometry: mid-chord (travelling CP) or the fixed CP
    cp_reference_transform: np.ndarray  # (L, 3, 6): v_0 = T nu_r, the velocity at r_0 (top rows of point_transform)
    cp_travel: np.ndarray  # (L,) e [m]: r_CP = r_0 + e sign(v_av.c) (1 - 2|alpha_f|/pi) c_cs; 0 where fixed
    munk_scale: np.ndarray  # (L,) (m_n - m_c) / (1/2 rho A_cs) [m] where cp_net_of_munk (lift.munk_arm), else 0
    any_net_of_munk: bool
    lift_area: np.ndarray  # (L,)
    normal_c0: np.ndarray  # (L,)
    tangential_c0: np.ndarray  # (L,)
    stall_angle: np.ndarray  # (L,)
    post_stall_slope: np.ndarray  # (L,) (C_N90 - C_N0) / (1 - sin stall) where post_stall is on, else 0
    suction_efficiency: np.ndarray  # (L,) 0 where suction is off
    unsteady: np.ndarray  # (L,) bool
    semi_chord: np.ndarray  # (L,) m, 1 where unsteady lift is off
    any_unsteady: bool
    reactive_bodies: np.ndarray  # (R,) body indices with a shedding trailing edge
    edge_transform: np.ndarray  # (R, 3, 6): V = T nu_r, the velocity of the trailing edge's mid-span point
    edge_point: np.ndarray  # (R, 3) that point, body frame
    edge_tangent: np.ndarray  # (R, 3) t = -c_cs, towards the tail
    edge_normal: np.ndarray  # (R, 3) n = n_cs
    edge_added_mass: np.ndarray  # (R,) m = pi/4 rho d^2 [kg/m], the lateral added mass per length of the edge's strip
    moving_water: bool  # a current (constant or varying) is set


@dataclass(frozen=True)
class FilterState:
    """Jones lag states y_j (N, 2) of the circulatory normal force [N]; zeros where unsteady lift is off."""

    lag: np.ndarray

    @staticmethod
    def zeros(model: HydroModel) -> "FilterState":
        return FilterState(np.zeros((len(model.names), 2)))


def _center_of_buoyancy(body) -> np.ndarray:
    if body.center_of_buoyancy is not None:
        return np.asarray(body.center_of_buoyancy, dtype=float)
    if body.shape is not None:
        return np.asarray(body.shape.center, dtype=float)
    return np.asarray(body.center_of_gravity, dtype=float)


def compile_hydro(spec) -> HydroModel:
    """Build the immutable HydroModel of a VehicleSpec (bodies without hydro get no fluid loads)."""
    env = spec.environment if spec.environment is not None else EnvironmentSpec()
    rho = env.water_density
    bodies = spec.bodies
    hydro = [NO_LOADS if b.hydro is None else
             complete_body_hydro(b.hydro, b, body_hydro_error(spec.source, b.name)) for b in bodies]
    cb = np.array([_center_of_buoyancy(b) for b in bodies])
    volume = array_of(b.volume for b in bodies)
    # the one M_A of each body: the dynamics adds it to its inertia, the loads apply C_A(nu_r) nu_r;
    # validate_vehicle already drops it where [body.hydro] switches added mass off
    added = np.array([np.zeros((6, 6)) if (b.added_mass is None or not h.added_mass) else as_array(b.added_mass)
                      for b, h in zip(bodies, hydro)])
    quadratic = []
    for b, h in zip(bodies, hydro):
        q = as_array(h.drag_quadratic)
        if b.shape is not None:  # C_d = 0 adds exactly 0
            q = np.concatenate([q[:3] + as_array(0.5 * rho) * h.drag_coefficient * projected_areas(b.shape), q[3:]])
        quadratic.append(q if h.drag else np.zeros(6))
    # a traced lift_area is a parameter, which only the file's lifting surfaces (lift_area > 0) have
    lifting = [i for i, h in enumerate(hydro) if h.lift and (hasattr(h.lift_area, "is_symbolic") or h.lift_area > 0)]
    hl = [hydro[i] for i in lifting]

    def lift_array(get, shape=None):  # scalars (numbers or traced) or numeric vectors of the given shape
        if shape is None:
            return array_of(get(h) for h in hl)
        return np.array([get(h) for h in hl], dtype=float).reshape((len(hl),) + shape)

    cp = [cp_geometry(h) for h in hl]
    reactive = [i for i, h in enumerate(hydro) if h.reactive_thrust]
    hr = [hydro[i] for i in reactive]
    edge_point = np.array([h.trailing_edge for h in hr], dtype=float).reshape(len(hr), 3)
    cp_reference = np.array([r for r, _ in cp], dtype=float).reshape(len(hl), 3)

    def munk_scale(i, h):  # (m_n - m_c) / (1/2 rho A_cs) from the translational block of the body's M_A
        m = added[i][:3, :3]
        return (h.normal @ m @ h.normal - h.chord @ m @ h.chord) / (0.5 * rho * h.lift_area) if h.cp_net_of_munk else 0.0

    return HydroModel(
        spec=replace(spec, bodies=tuple(b if b.hydro is None else replace(b, hydro=h) for b, h in zip(bodies, hydro))),
        names=tuple(b.name for b in bodies), density=rho, gravity=spec.gravity, environment=env,
        buoyancy_volume=volume * np.array([h.buoyancy for h in hydro]),
        froude_krylov_volume=volume * np.array([h.froude_krylov for h in hydro]),
        center_of_buoyancy=cb, surface=compile_surface_geometry([b.shape for b in bodies]), added_mass=added,
        drag_linear=np.array([as_array(h.drag_linear) if h.drag else np.zeros(6) for h in hydro]),
        drag_quadratic=np.array(quadratic),
        drag_transform=point_transform(np.array([c if h.drag_center is None else h.drag_center
                                                 for c, h in zip(cb, hydro)], dtype=float)),
        lift_bodies=np.array(lifting, dtype=int),
        chord=lift_array(lambda h: h.chord, (3,)), normal=lift_array(lambda h: h.normal, (3,)),
        cp_reference=cp_reference, cp_reference_transform=point_transform(cp_reference)[:, :3, :],
        cp_travel=np.array([e for _, e in cp], dtype=float),
        munk_scale=array_of([munk_scale(i, h) for i, h in zip(lifting, hl)]).reshape(len(hl)),
        any_net_of_munk=any(h.cp_net_of_munk for h in hl),
        lift_area=lift_array(lambda h: h.lift_area), normal_c0=lift_array(lambda h: h.normal_coefficient),
        tangential_c0=lift_array(lambda h: h.tangential_coefficient), stall_angle=lift_array(lambda h: h.stall_angle),
        post_stall_slope=lift_array(lambda h: (h.normal_coefficient_90 - h.normal_coefficient) /
                                    (1.0 - np.sin(h.stall_angle)) if h.post_stall else 0.0),
        suction_efficiency=lift_array(lambda h: h.suction_efficiency * h.leading_edge_suction),
        unsteady=np.array([h.unsteady_lift for h in hl], dtype=bool),
        semi_chord=lift_array(lambda h: 0.5 * h.chord_length if h.unsteady_lift else 1.0),
        any_unsteady=any(h.unsteady_lift for h in hl),
        reactive_bodies=np.array(reactive, dtype=int), edge_transform=point_transform(edge_point)[:, :3, :],
        edge_point=edge_point, edge_tangent=-np.array([h.chord for h in hr], dtype=float).reshape(len(hr), 3),
        edge_normal=np.array([h.normal for h in hr], dtype=float).reshape(len(hr), 3),
        edge_added_mass=array_of([0.25 * np.pi * rho * h.trailing_edge_height ** 2 for h in hr]).reshape(len(hr)),
        moving_water=moving_water(env))


def _check_finite(model: HydroModel, t, arrays: dict) -> None:
    """Raise InputValueError naming the first NaN/inf entry, as '<body>.<name>[k]' (k from 1)."""
    if not np.isfinite(t):
        raise InputValueError("time", float("nan"), f"must be finite, got {t}")
    if not np.isfinite(np.concatenate(list(arrays.values()), axis=1)).all():
        refuse_non_finite(model.names, t, arrays)


def _up(q):
    """n_b = R(q)^T e_z, the third row of R, for unit quaternions (N, 4) -> (N, 3)."""
    w, x, y, z = q.T
    return np.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], axis=1)


def _to_body(q, u):
    """R(q)^T u = u - 2 w (p x u) + 2 p x (p x u) for unit q = (w, p) (N, 4) and inertial vectors u (K, 3) -> (N, K, 3)."""
    w, p = q[:, None, :1], q[:, None, 1:]
    pu = cross(p, u)
    return u - 2.0 * w * pu + 2.0 * cross(p, pu)


def load_parts(model: HydroModel) -> tuple[tuple[int, str], ...]:
    """(body index, part of LOAD_PARTS) of every part a body can have: buoyancy, added mass and drag of a body with
    a [body.hydro] section, lift of a lifting surface, reactive thrust of a shedding trailing edge."""
    return tuple((i, kind) for i, b in enumerate(model.spec.bodies) if b.hydro is not None for kind, _ in LOAD_PARTS
                 if (kind != "lift" or i in model.lift_bodies) and (kind != "reactive" or i in model.reactive_bodies))


def loads(model: HydroModel, t, r, q, v, w, lag, dt, guard=everywhere):
    """All fluid loads (N, 6) [force; moment about the origin], body frame, the lag states (N, 2) after dt, and the
    force's parts {LOAD_PARTS name: (N, 3)}, body frame, summing to the force.

    t, dt (1,); r (N, 3), q (N, 4) (zero -> identity), v, w (N, 3), lag (N, 2): checked inputs. Written once
    for numpy and traced symbols (also the model's coefficients): evaluated compiled (step_functions), the
    surface cut through `guard` (buoyancy.submerged).
    """
    q = quat_normalize(q)
    n_b = _up(q)  # the inertial up direction in body axes
    if model.moving_water:
        u_c, a_c = current_velocity(model.environment, t)
        v_c, a_b = np.moveaxis(_to_body(q, np.stack([u_c, a_c])), 1, 0)
    rho = array_of([model.density])  # (1,): a traced scalar broadcasts over arrays only inside one

    fraction, shift = submerged(model.surface, r[:, 2], n_b, len(model.names), guard)
    r_B = model.center_of_buoyancy + shift
    force = buoyancy_force(model.buoyancy_volume * fraction, n_b, rho, array_of([model.gravity]))

    nu_r = np.concatenate([v, w], axis=-1)
    if model.moving_water:
        # relative velocity, the added-mass current term M_A nu_c_dot, nu_c_dot = [R^T du_c/dt - w x v_c; 0],
        # and Froude-Krylov: the accelerating water's pressure gradient on the displaced volume, at r_B
        nu_r = np.concatenate([nu_r[:, :3] - v_c, nu_r[:, 3:]], axis=-1)
        force = force + (rho * model.froude_krylov_volume * fraction)[:, None] * a_b
        current = (model.added_mass[:, :, :3] @ (a_b - cross(w, v_c))[..., None])[..., 0]
    else:
        current = 0.0
    added = current - added_mass_coriolis(model.added_mass, nu_r)
    drag = drag_wrench(model.drag_linear, model.drag_quadratic, model.drag_transform, nu_r)
    total = np.concatenate([force, cross(r_B, force)], axis=-1) + added + drag
    parts = {"buoyancy": force, "added_mass": added[:, :3], "drag": drag[:, :3], "lift": np.zeros_like(force),
             "reactive": np.zeros_like(force)}

    if len(model.lift_bodies):
        i = model.lift_bodies
        # the CP's place on the chord follows the attack angle seen at r_0; the load uses the velocity at the CP
        v_0 = (model.cp_reference_transform @ nu_r[i][..., None])[..., 0]
        vc_0 = (v_0 * model.chord).sum(axis=-1)
        alpha_0 = folded_attack_angle((v_0 * model.normal).sum(axis=-1), vc_0)
        travel = model.cp_travel * (1.0 - (2.0 / np.pi) * np.abs(alpha_0))
        if model.any_net_of_munk:  # the normal force's share of the CP law: the law minus C_A's Munk moment
            travel = travel - munk_arm(alpha_0, model.normal_c0, model.stall_angle, model.post_stall_slope,
                                       model.munk_scale)
        travel = sign(vc_0) * travel
        r_cp = model.cp_reference + travel[:, None] * model.chord
        v_cp = nu_r[i, :3] + cross(nu_r[i, 3:], r_cp)
        vn = (v_cp * model.normal).sum(axis=-1)
        vc = (v_cp * model.chord).sum(axis=-1)
        alpha_f = folded_attack_angle(vn, vc)
        speed2 = vn * vn + vc * vc
        dyn = (0.5 * rho) * model.lift_area * speed2
        quasi_steady = dyn * normal_coefficient(alpha_f, model.normal_c0, model.stall_angle, model.post_stall_slope)
        if model.any_unsteady:
            u = model.unsteady
            normal_force = np.where(u, circulatory_force(lag[i], quasi_steady), quasi_steady)
            lag = lag.copy()
            advanced = advance_lags(lag[i], quasi_steady, np.sqrt(speed2), model.semi_chord, dt)
            lag[i] = np.where(u[:, None], advanced, 0.0)
        else:
            normal_force = quasi_steady
        f_cs = lift_force(normal_force, dyn, alpha_f, sign(vc), model.chord, model.normal,
                          model.tangential_c0, model.stall_angle, model.suction_efficiency)
        total[i, :3] += f_cs
        total[i, 3:] += cross(r_cp, f_cs)
        parts["lift"][i] = f_cs
    if len(model.reactive_bodies):
        k = model.reactive_bodies
        f_te = trailing_edge_force(model.edge_added_mass, (model.edge_transform @ nu_r[k][..., None])[..., 0],
                                   model.edge_tangent, model.edge_normal)
        total[k, :3] += f_te
        total[k, 3:] += cross(model.edge_point, f_te)
        parts["reactive"][k] = f_te
    return total, lag, parts


def step_functions(spec, time_step: float, start=None, guarded: bool = True):
    """The hydro loads' StepFunctions: x = (t, the Jones lag states (N, 2)), u = every body's r, q, v, w (N, 13),
    y = every body's wrench (N, 6), then the force parts of `load_parts` (3 each), p = `parameters(spec)`; h_max = the vehicle's time step with unsteady
    lift (the lag states), else inf (memoryless loads); y0 = the loads at `start` (default zeros), t = 0.
    `guarded`: a mesh body's surface cut is evaluated only when its bounding box crosses the surface
    (compiled.Guards); False: in every step, selected with `where` (the same numbers, one SX graph)."""
    model = compile_hydro(spec)
    spec = model.spec  # its [body.hydro] sections completed
    table = parameters(spec)
    n = len(model.names)
    start = np.zeros(n * 13) if start is None else np.asarray(start, dtype=float).ravel()
    shown = load_parts(model)

    def evaluate(p, x, u, h, guard=everywhere):
        traced = compile_hydro(with_parameters(spec, dict(zip((q.name for q in table), p))))
        u = np.reshape(u, (n, 13))
        t, dt = array_of([x[0]]), array_of([h])
        total, lag, parts = loads(traced, t, u[:, :3], u[:, 3:7], u[:, 7:10], u[:, 10:], np.reshape(x[1:], (n, 2)), dt,
                                  guard)
        return [x[0] + h, *np.ravel(lag)], [*np.ravel(total), *(f for i, kind in shown for f in parts[kind][i])]

    def configure(p):
        x0 = np.zeros(1 + 2 * n)
        _, y0 = evaluate(p, x0, start, 0.0)
        h_max = time_step if model.any_unsteady else math.inf
        return x0, y0, h_max, parameter_rules(spec, p)

    return whole_step("hydrodynamic_loads", table, 1 + 2 * n, 13 * n, configure,
                      lambda x, u, p, h, guard=everywhere: evaluate(p, x, u, h, guard), guarded)


def compiled_step(model: HydroModel) -> Kernel:
    """The model's whole step compiled, kept on it (p: parameter_values(model.spec))."""
    return model._kept("_compiled_step", lambda: flat_kernel(loaded(Recipe(step_functions, (model.spec, math.inf))).step))


def _lift_area_index(model: HydroModel) -> np.ndarray:
    """Index in the parameter vector of each body's lift_area (-1 where the body has no lifting surface)."""
    names = [p.name for p in parameters(model.spec)]
    return np.array([names.index(f"{b}.lift_area") if f"{b}.lift_area" in names else -1 for b in model.names])


def fluid_wrenches(model: HydroModel, t: float, r, q, v, w, filter_state: FilterState, dt: float,
                   area_scale=None):
    """All fluid loads (N, 6) [force; moment about the origin], body frame, and the filter state after dt.

    r (N, 3) inertial positions, q (N, 4) body->inertial quaternions (zero -> identity), v, w (N, 3)
    body-frame velocities; area_scale (N,) multiplies each lifting area A_cs (configuration, default 1).
    The inputs are checked here; the compiled whole step computes (parameters: the model's spec's).
    """
    n = len(model.names)
    r, q, v, w = (np.asarray(x, dtype=float).reshape(n, k) for x, k in ((r, 3), (q, 4), (v, 3), (w, 3)))
    inputs = {"r": r, "q": q, "v": v, "w": w}
    if area_scale is not None:
        area_scale = np.asarray(area_scale, dtype=float).reshape(n, 1)
        inputs["area_scale"] = area_scale
    _check_finite(model, t, inputs)
    if area_scale is not None and np.any(area_scale < 0):
        body = int(np.argmax(area_scale[:, 0] < 0))
        raise InputValueError(f"{model.names[body]}.area_scale", float(t),
                              f"must be non-negative, got {area_scale[body, 0]}")
    if not (np.isfinite(dt) and dt >= 0):
        raise InputValueError("dt", float(t), f"must be finite and non-negative, got {dt}")
    p = model._kept("_compiled_parameters", lambda: parameter_values(model.spec))
    if area_scale is not None:
        index = model._kept("_compiled_lift_index", lambda: _lift_area_index(model))
        p = p.copy()
        p[index[index >= 0]] *= area_scale[index >= 0, 0]
    x, y, _ = compiled_step(model)(np.concatenate([[t], filter_state.lag.ravel()]),
                                    np.hstack([r, q, v, w]).ravel(), p, dt)
    return y[:6 * n].reshape(n, 6).copy(), FilterState(x[1:].reshape(n, 2).copy())
