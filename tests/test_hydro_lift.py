"""Control-surface normal force, eq. (5)-(8): sine law and stall, signs, perpendicular lift, mirror symmetry."""

import numpy as np
import pytest

from raybot_fmu.hydro import EnvironmentSpec, FilterState, compile_hydro, estimate_added_mass, fluid_wrenches
from raybot_fmu.errors import VehicleFileError
from raybot_fmu.hydro.lift import attack_angle, folded_attack_angle, munk_arm, normal_coefficient, sine_law
from raybot_fmu.hydro.params import parse_body_hydro
from raybot_fmu.spatial import R_to_quat, quat_to_R
from raybot_fmu.tables import Table
from raybot_fmu.spec import BodySpec, Shape, VehicleSpec

RHO = 1000.0
STALL = np.radians(20)


def fin_model(environment=None, shape=None, M_A=None, **keys):
    """One body whose only load is its lifting surface (unless keys switch more on; M_A: its 6x6 added mass)."""
    table = {"buoyancy": False, "added_mass": False, "drag": False, "froude_krylov": False,
             "lift_area": 0.02, "chord_length": 0.1, "normal_coefficient": 1.4, "stall_angle": float(STALL)}
    table.update(keys)
    hydro = parse_body_hydro(Table(table, "<test>", "body 'fin'.hydro"))
    body = BodySpec(name="fin", mass=1.0, inertia=np.eye(3), volume=0 if shape is None else shape.volume(),
                    shape=shape, hydro=hydro, added_mass=M_A)
    return compile_hydro(VehicleSpec(name="fin", bodies=(body,), environment=environment))


def wrench(model, v, w=(0, 0, 0), r=(0, 0, -1), q=(1, 0, 0, 0), t=0.0, area_scale=None):
    out, _ = fluid_wrenches(model, t, [r], [q], [v], [w], FilterState.zeros(model), 1e-3, area_scale=area_scale)
    return out[0]


def test_sine_law_follows_eq_8_across_stall_and_for_negative_angles():
    c0 = 1.3
    alpha = np.array([0.0, STALL / 3, STALL / 2, STALL * 0.999999, STALL, 2 * STALL, np.pi / 2])
    expected = c0 * np.array([0.0, np.sin(np.pi / 6), np.sin(np.pi / 4), 1.0, 1.0, 1.0, 1.0])
    assert np.allclose(sine_law(alpha, c0, STALL), expected, atol=1e-9)
    assert np.allclose(sine_law(-alpha, c0, STALL), -expected, atol=1e-9)


def test_normal_force_magnitude_and_direction_per_eq_6_8():
    model = fin_model()
    speed = 1.5
    for alpha in np.radians([-60, -20, -10, -3, 3, 10, 19, 45]):
        # CP moving forward along the chord (+X) and along the normal (+Z) at attack angle alpha
        f = wrench(model, speed * np.array([np.cos(alpha), 0, np.sin(alpha)]))
        expected = -0.5 * RHO * 0.02 * speed ** 2 * sine_law(alpha, 1.4, STALL)
        assert np.allclose(f[:3], [0, 0, expected], rtol=1e-12, atol=1e-12)


def test_no_lift_at_zero_attack_angle():
    model = fin_model(tangential_coefficient=0.3, leading_edge_suction=True)
    assert np.allclose(wrench(model, [2.0, 0.0, 0.0]), 0.0)
    assert np.allclose(wrench(model, [-2.0, 0.0, 0.0]), 0.0)


def test_lift_is_perpendicular_to_the_relative_flow_with_full_suction():
    """Below stall, normal force plus suction N tan(alpha) is a pure lift (no pressure drag)."""
    model = fin_model(leading_edge_suction=True, suction_efficiency=1.0)
    rng = np.random.default_rng(5)
    for _ in range(20):
        alpha = rng.uniform(-0.95, 0.95) * STALL
        direction = rng.choice([-1.0, 1.0])
        v = np.array([direction * np.cos(alpha), rng.normal(), np.sin(alpha)]) * 1.3
        f = wrench(model, v)[:3]
        v_av = np.array([v[0], 0.0, v[2]])
        assert abs(f @ v_av) < 1e-12 * np.linalg.norm(f) * np.linalg.norm(v_av)
        assert np.linalg.norm(f) > 0.1


def test_normal_force_opposes_normal_motion_and_is_continuous_through_reversed_flow():
    model = fin_model(tangential_coefficient=0.2)
    rng = np.random.default_rng(6)
    v = rng.normal(size=(50, 3))
    f = np.array([wrench(model, x)[:3] for x in v])
    assert np.all(np.sum(f * v, axis=1) <= 1e-12)  # without suction the surface only resists
    # flow from the trailing edge at alpha = +-(pi - small): the same as from the leading edge
    eps = 1e-3
    back_up = wrench(model, [-np.cos(eps), 0, np.sin(eps)])
    back_down = wrench(model, [-np.cos(eps), 0, -np.sin(eps)])
    assert np.allclose(back_up[2], -back_down[2]) and abs(back_up[2]) < 0.5 * RHO * 0.02 * 1.4 * 2 * eps / STALL


def test_attack_angle_of_eq_5_and_its_folding():
    assert attack_angle(1.0, 1.0) == pytest.approx(np.pi / 4)
    assert attack_angle(1.0, -1.0) == pytest.approx(3 * np.pi / 4)
    assert folded_attack_angle(1.0, -1.0) == pytest.approx(np.pi / 4)
    assert folded_attack_angle(-0.5, 2.0) == attack_angle(-0.5, 2.0)


def lever(f):
    """x of the point on the chord line (body X axis) where the force f of a wrench acts: M_y = z F_x - x F_z."""
    return -f[4] / f[2]


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.6, 1.2, np.pi / 2])
def test_centre_of_pressure_travels_from_quarter_chord_to_mid_chord(alpha):
    """Chord 0.1 m, leading edge at x = 0.3: x_cp = 0.3 - 0.1 (1/4 + 1/4 (2|alpha|/pi)) for flow from the
    leading edge, mirrored about mid-chord (x = 0.25) for flow from the trailing edge; at 90 deg both at 0.25."""
    model = fin_model(leading_edge=[0.3, 0.0, 0.0])
    behind = 0.1 * (0.25 + 0.25 * 2 * alpha / np.pi)
    for direction, expected in ((1.0, 0.3 - behind), (-1.0, 0.2 + behind)):
        f = wrench(model, [direction * np.cos(alpha), 0.0, np.sin(alpha)])
        assert lever(f) == pytest.approx(expected, abs=1e-12)
    fixed = fin_model(leading_edge=[0.3, 0.0, 0.0], cp_travel=False)
    for direction in (1.0, -1.0):
        assert lever(wrench(fixed, [direction * np.cos(alpha), 0.0, np.sin(alpha)])) == pytest.approx(0.275, abs=1e-12)


def test_travelling_centre_of_pressure_gives_a_plate_pitch_stability_about_its_trim_angle():
    """A plate whose pivot sits at x_g behind the leading edge trims where x_cp(alpha) = x_g, i.e. at
    alpha* = pi/2 (x_g - 1/4) / (1/2 - 1/4), and the moment about the pivot restores the angle (dM/dalpha < 0)."""
    x_g = 0.35
    model = fin_model(leading_edge=[0.1 * x_g, 0.0, 0.0])  # pivot (body origin) x_g c behind the leading edge
    trim = 0.5 * np.pi * (x_g - 0.25) / 0.25
    moment = [wrench(model, [np.cos(a), 0.0, np.sin(a)])[4] for a in (trim - 0.05, trim, trim + 0.05)]
    # a rotation +theta about y turns this body-frame velocity to the angle alpha + theta: M_y > 0 below the trim
    # and < 0 above it drive alpha back (the CP is ahead of the pivot below the trim, behind it above)
    assert abs(moment[1]) < 1e-12 and moment[0] > 1e-3 and moment[2] < -1e-3


def test_force_scales_with_area():
    model = fin_model(leading_edge=[0.3, 0.0, 0.0])
    f = wrench(model, [1.0, 0.0, 0.2])
    assert np.allclose(wrench(model, [1.0, 0.0, 0.2], area_scale=[2.5]), 2.5 * f)


MIRROR = np.diag([1.0, -1.0, 1.0])  # reflection y -> -y of both the inertial and the body frame


def mirrored(r, q, v, w):
    """The mirror image of a state: r, v polar vectors, w axial (w -> -M w), R -> M R M."""
    R = MIRROR @ quat_to_R(np.asarray(q, float)) @ MIRROR
    return MIRROR @ r, R_to_quat(R), MIRROR @ v, -MIRROR @ w


@pytest.mark.parametrize("normal", [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
def test_mirror_symmetric_body_mirror_equivariant_loads(normal):
    """A body symmetric about its XZ plane: the mirrored state gives the mirrored wrench (all terms on)."""
    shape = Shape("box", (0.3, 0.2, 0.06))
    hydro = parse_body_hydro(Table({"drag_linear": [1, 2, 3, 0.1, 0.2, 0.3], "drag_quadratic": [3, 2, 1, .3, .2, .1],
                                    "lift_area": 0.05, "normal": normal, "normal_coefficient": 1.2,
                                    "tangential_coefficient": 0.3, "stall_angle": 0.4, "leading_edge_suction": True},
                                   "<test>", "body 'b'.hydro"), None)
    body = BodySpec(name="b", mass=1.0, inertia=np.eye(3), volume=shape.volume(), shape=shape,
                    added_mass=estimate_added_mass(shape, RHO), hydro=hydro)
    env = EnvironmentSpec(current=np.array([0.2, 0.0, -0.1]), current_amplitude=np.array([0.1, 0, 0.05]),
                          current_frequency=np.array([0.5, 0, 1.0]))
    model = compile_hydro(VehicleSpec(name="b", bodies=(body,), environment=env))
    rng = np.random.default_rng(8)
    for _ in range(10):
        r = np.array([0.1, 0.2, rng.uniform(-0.05, 0.05)])  # piercing the surface
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v, w = rng.normal(size=3), rng.normal(size=3)
        a = wrench(model, v, w, r, q, t=0.3)
        r_m, q_m, v_m, w_m = mirrored(r, q, v, w)
        b = wrench(model, v_m, w_m, r_m, q_m, t=0.3)
        assert np.allclose(b[:3], MIRROR @ a[:3], atol=1e-10)
        assert np.allclose(b[3:], -MIRROR @ a[3:], atol=1e-10)
    # mirror-symmetric motion (in the XZ plane, pitching only): no lateral force, roll or yaw moment
    q = np.array([np.cos(0.2), 0.0, np.sin(0.2), 0.0])
    f = wrench(model, [1.0, 0.0, -0.4], [0.0, 0.7, 0.0], [0.0, 0.0, -0.01], q, t=0.3)
    assert abs(f[1]) < 1e-12 and abs(f[3]) < 1e-12 and abs(f[5]) < 1e-12
    assert abs(f[0]) > 1e-3 and abs(f[2]) > 1e-3


def test_post_stall_normal_force_rises_from_the_stall_value_to_the_broadside_plate():
    """post_stall: C_N continuous at stall, C_N90 at 90 deg, linear in sin|alpha| between; off: the seed's C_N0."""
    c0, c90 = 1.0, 1.17
    k = (c90 - c0) / (1 - np.sin(STALL))
    alpha = np.array([STALL * (1 - 1e-9), STALL, 0.5 * (STALL + np.pi / 2), np.pi / 2])
    expected = np.array([c0, c0, c0 + (c90 - c0) * (np.sin(alpha[2]) - np.sin(STALL)) / (1 - np.sin(STALL)), c90])
    assert np.allclose(normal_coefficient(alpha, c0, STALL, k), expected, atol=1e-8)
    assert np.allclose(normal_coefficient(-alpha, c0, STALL, k), -expected, atol=1e-8)
    assert np.allclose(normal_coefficient(alpha, c0, STALL, 0.0), sine_law(alpha, c0, STALL))
    speed = 1.2
    on = fin_model(post_stall=True, normal_coefficient=c0, normal_coefficient_90=c90)
    off = fin_model(normal_coefficient=c0)
    assert wrench(on, [0, 0, speed])[2] == pytest.approx(-0.5 * RHO * 0.02 * speed ** 2 * c90, rel=1e-12)
    assert wrench(off, [0, 0, speed])[2] == pytest.approx(-0.5 * RHO * 0.02 * speed ** 2 * c0, rel=1e-12)


def test_post_stall_needs_a_stall_below_90_degrees():
    with pytest.raises(VehicleFileError, match="stall_angle"):
        parse_body_hydro(Table({"lift_area": 0.1, "post_stall": True, "stall_angle": np.pi / 2}, "<test>", "b"))


# A 2-D strip of chord c = 0.1 m and span 0.2 m (A = 0.02 m^2) in thin-aerofoil theory: lift slope 2 pi
# (C_N0 = 4 stall gives pi C_N0 / (2 stall) = 2 pi), added mass pi rho (c/2)^2 per span broadside, 0 edgewise.
STRIP_C0 = 4 * float(STALL)
STRIP_M_A = np.diag([0.0, 0.0, np.pi * RHO * 0.05 ** 2 * 0.2, 0.0, 0.0, 0.0])


def strip_model(**keys):
    """The strip with its Munk moment in C_A (added_mass on), mid-chord at the body origin."""
    return fin_model(M_A=STRIP_M_A, added_mass=True, normal_coefficient=STRIP_C0, **keys)


def test_thin_aerofoil_normal_force_of_a_strip_is_placed_at_mid_chord_at_small_angles():
    """Thin-aerofoil theory: lift at c/4 = lift at mid-chord + Munk couple, so the lever that removes C_A's
    Munk moment from the quarter-chord law is c/4 at small angles, and finite (no 0/0) at alpha = 0."""
    scale = STRIP_M_A[2, 2] / (0.5 * RHO * 0.02)
    for alpha in (0.0, 1e-3, -1e-3):
        assert munk_arm(alpha, STRIP_C0, STALL, 0.0, scale) == pytest.approx(0.1 / 4, rel=1e-5)


def test_steady_strip_pitching_moment_about_mid_chord_is_the_quarter_chord_lift_moment_once():
    """Translation at alpha = 0.01 rad: total M_y about mid-chord (C_A's Munk moment + the normal force) equals
    thin-aerofoil theory's L c/4 = pi rho U^2 (c/2)^2 alpha s with cp_net_of_munk; without it the moment is
    counted twice (the quarter-chord placement and C_A's Munk couple each carry it)."""
    speed, alpha = 1.5, 0.01
    v = speed * np.array([np.cos(alpha), 0.0, np.sin(alpha)])
    theory = np.pi * RHO * speed ** 2 * 0.05 ** 2 * alpha * 0.2
    once = wrench(strip_model(cp_net_of_munk=True), v)[4]
    twice = wrench(strip_model(), v)[4]
    assert once == pytest.approx(theory, rel=0.01)
    assert twice == pytest.approx(2 * theory, rel=0.01)


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.6, 1.0, 1.4])
def test_net_of_munk_total_moment_is_the_cp_law_whatever_c_a_carries(alpha):
    """Steady translation at any angle, post-stall law on: with cp_net_of_munk the normal force and C_A's Munk
    moment together give exactly the moment of the travelling-CP law alone (added mass off), force unchanged."""
    keys = dict(post_stall=True, tangential_coefficient=0.1, leading_edge=[0.08, 0.0, 0.0])
    for direction in (1.0, -1.0):
        v = 1.3 * np.array([direction * np.cos(alpha), 0.0, -np.sin(alpha)])
        net = wrench(strip_model(cp_net_of_munk=True, **keys), v)
        law = wrench(fin_model(normal_coefficient=STRIP_C0, **keys), v)
        assert np.allclose(net, law, rtol=1e-9, atol=1e-12)


def test_net_of_munk_needs_a_positive_normal_coefficient():
    with pytest.raises(VehicleFileError, match="normal_coefficient"):
        parse_body_hydro(Table({"lift_area": 0.1, "cp_net_of_munk": True, "normal_coefficient": 0.0}, "<test>", "b"))


def test_net_of_munk_parameters_refuse_a_zero_normal_coefficient_or_area():
    """The FMU parameters disc.normal_coefficient and disc.lift_area (raybot_tail: cp_net_of_munk on) must stay > 0."""
    from raybot_fmu.hydro.parameters import parameter_rules, parameter_values, parameters
    from raybot_fmu.vehicle import load_vehicle

    spec = compile_hydro(load_vehicle("raybot_tail")).spec
    names = [q.name for q in parameters(spec)]
    assert all(bool(ok) for ok in parameter_rules(spec, parameter_values(spec)))
    for key in ("disc.normal_coefficient", "disc.lift_area"):
        p = parameter_values(spec)
        p[names.index(key)] = 0.0
        assert [names[k] for k, ok in enumerate(parameter_rules(spec, p)) if not ok] == [key]
