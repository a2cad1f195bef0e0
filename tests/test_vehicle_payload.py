"""[[payload]] point masses folded into their bodies, and derived vehicle files (base = "...")."""

import numpy as np
import pytest

from test_vehicle_file import same

from raybot_fmu.errors import VehicleFileError
from raybot_fmu.spatial import quat_to_R
from raybot_fmu.vehicle import BodySpec, PayloadSpec, fold_point_mass, load_vehicle, with_payloads

# two free bodies: "a" (the root, CG off its origin) hinged to "b"
VEHICLE = """
[vehicle]
name = "t"

[[body]]
name = "a"
mass = 2.0
inertia = [0.1, 0.2, 0.3]
center_of_gravity = [0.1, 0.0, 0.0]

[[body]]
name = "b"
mass = 1.0
inertia = [0.01, 0.01, 0.01]
position = [-0.5, 0.0, 0.0]

[[joint]]
name = "j"
kind = "hinge"
parent = "a"
child = "b"
parent_anchor = [-0.25, 0.0, 0.0]
child_anchor = [0.25, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
"""
PAYLOAD = '\n[[payload]]\nname = "box"\nmass = 1.0\nposition = [0.0, 0.3, -0.2]\n'


def steiner(m, d):
    """m (|d|^2 E - d d^T): a point mass m at d, about the origin of d."""
    d = np.asarray(d, float)
    return m * (d @ d * np.eye(3) - np.outer(d, d))


def test_off_axis_point_mass_by_hand():
    body = BodySpec("a", 2.0, np.diag([0.1, 0.2, 0.3]), center_of_gravity=np.array([0.1, 0.0, 0.0]))
    folded = fold_point_mass(body, 1.0, [0.0, 0.3, -0.2])
    assert folded.mass == 3.0
    np.testing.assert_allclose(folded.center_of_gravity, [1 / 15, 1 / 10, -1 / 15], rtol=1e-14)
    # by hand, about the new CG c: the body's CG is at d_a = (1/30, -1/10, 1/15) from c, the box at
    # d_p = (-1/15, 1/5, -2/15); each part adds m (|d|^2 E - d d^T): 2 (14/900 E - d_a d_a^T) + (56/900 E - d_p d_p^T)
    steiner_parts = np.array([[78, 18, -12], [18, 30, 36], [-12, 36, 60]]) / 900
    np.testing.assert_allclose(folded.inertia, np.diag([0.1, 0.2, 0.3]) + steiner_parts, rtol=1e-13)


def test_point_mass_conserves_mass_first_and_second_moments():
    body = BodySpec("a", 2.0, np.array([[0.1, 0.01, 0.0], [0.01, 0.2, 0.0], [0.0, 0.0, 0.3]]),
                    center_of_gravity=np.array([0.1, -0.05, 0.02]))
    p, m = np.array([-0.2, 0.3, 0.15]), 0.7
    folded = fold_point_mass(body, m, p)
    assert folded.mass == pytest.approx(2.7)
    np.testing.assert_allclose(folded.mass * folded.center_of_gravity, 2.0 * body.center_of_gravity + m * p)
    # inertia about the body origin = sum of the parts' (Steiner from each CG)
    about_origin = lambda b: b.inertia + steiner(b.mass, b.center_of_gravity)
    np.testing.assert_allclose(about_origin(folded), about_origin(body) + steiner(m, p), rtol=1e-13)


def test_file_payload_goes_into_the_root_body_by_default_and_leaves_the_hydro(tmp_path):
    plain, loaded = tmp_path / "t.toml", tmp_path / "p.toml"
    plain.write_text(VEHICLE)
    loaded.write_text(VEHICLE + PAYLOAD + '\n[[payload]]\nname = "tip"\nbody = "b"\nmass = 0.5\nposition = [0.1, 0, 0]\n')
    before, after = load_vehicle(plain), load_vehicle(loaded)
    np.testing.assert_allclose(after.bodies[0].inertia, fold_point_mass(before.bodies[0], 1.0, [0, 0.3, -0.2]).inertia)
    assert after.bodies[0].mass == 3.0 and after.bodies[1].mass == 1.5
    np.testing.assert_allclose(after.bodies[1].center_of_gravity, [0.1 / 3, 0, 0])
    for b, a in zip(before.bodies, after.bodies):  # no volume: buoyancy unchanged
        assert a.volume == b.volume
        np.testing.assert_array_equal(a.center_of_buoyancy, b.center_of_buoyancy)


def test_python_payload_equals_the_file_payload(tmp_path):
    plain, loaded = tmp_path / "t.toml", tmp_path / "p.toml"
    plain.write_text(VEHICLE)
    loaded.write_text(VEHICLE + PAYLOAD)
    built = with_payloads(load_vehicle(plain), [PayloadSpec("box", 1.0, np.array([0.0, 0.3, -0.2]))])
    np.testing.assert_array_equal(built.bodies[0].inertia, load_vehicle(loaded).bodies[0].inertia)


BAD_PAYLOAD = {
    "unknown body": ('body = "c"', "body", "unknown body 'c' (bodies: a, b)"),
    "zero mass": ("mass = 0.0", "mass", "must be positive"),
    "negative mass": ("mass = -1.0", "mass", "must be positive"),
    "mass not a number": ('mass = "1 kg"', "mass", "must be a number"),
    "position shape": ("position = [0.0, 0.3]", "position", "shape"),
    "unknown key": ("volume = 1e-3", "volume", "unknown key"),
}


@pytest.mark.parametrize("line, key, fragment", BAD_PAYLOAD.values(), ids=BAD_PAYLOAD.keys())
def test_bad_payload_is_refused(tmp_path, line, key, fragment):
    path = tmp_path / "bad.toml"
    kept = [x for x in PAYLOAD.split("\n") if not x.startswith(line.split(" =")[0] + " =")]
    path.write_text(VEHICLE + "\n".join(kept) + "\n" + line + "\n")
    with pytest.raises(VehicleFileError) as info:
        load_vehicle(path)
    err = info.value
    assert (err.source, err.section, err.key) == (str(path), "payload 'box'", key)
    assert fragment in err.message


def test_payload_without_name_or_mass_and_duplicates(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(VEHICLE + "\n[[payload]]\nmass = 1.0\nposition = [0, 0, 0]\n")
    with pytest.raises(VehicleFileError, match=r"\[payload #1\] key 'name': required key is missing"):
        load_vehicle(path)
    path.write_text(VEHICLE + PAYLOAD + PAYLOAD)
    with pytest.raises(VehicleFileError, match=r"\[payload 'box'\] key 'name': duplicate payload name"):
        load_vehicle(path)


# ---- derived files -------------------------------------------------------------------------------

def test_derived_file_adds_payload_and_overrides_initial_and_controller_key_by_key(tmp_path):
    derived = tmp_path / "heavy_tail.toml"
    derived.write_text('base = "raybot_tail"\n[vehicle]\ndescription = "d"\n'
                       '[[payload]]\nname = "lead"\nmass = 0.2\nposition = [0.05, 0.0, -0.02]\n'
                       '[initial]\nposition = [0.0, 0.0, -0.5]\n'
                       '[controller]\nfrequency = 2.0\n[controller.heading]\nenabled = true\n')
    base, spec = load_vehicle("raybot_tail"), load_vehicle(derived)
    assert (spec.name, spec.description, spec.source) == ("heavy_tail", "d", str(derived))
    np.testing.assert_allclose(spec.initial.position, [0, 0, -0.5])
    np.testing.assert_array_equal(spec.initial.orientation, base.initial.orientation)  # not overridden: kept
    assert spec.controller.frequency == 2.0 and spec.controller.amplitude == base.controller.amplitude
    assert spec.controller.heading.enabled and spec.controller.heading.kp == base.controller.heading.kp
    same(spec.bodies[0], fold_point_mass(base.bodies[0], 0.2, [0.05, 0.0, -0.02]))
    for part in ("bodies[1:]", "joints", "actuator", "environment", "solver", "gravity", "root"):
        same(eval(f"spec.{part}"), eval(f"base.{part}"), part)  # the rest is the base's


def test_derived_orientation_replaces_the_base_euler_angles(tmp_path):
    derived = tmp_path / "turned.toml"  # raybot_tail gives euler_deg; orientation is its alternative, not a clash
    derived.write_text('base = "raybot_tail"\n[initial]\norientation = [0.0, 0.0, 0.0, 1.0]\n')
    spec = load_vehicle(derived)
    np.testing.assert_array_equal(spec.initial.orientation, [0, 0, 0, 1])
    np.testing.assert_array_equal(spec.initial.position, load_vehicle("raybot_tail").initial.position)


def test_derived_of_a_derived_file_by_relative_path_adds_both_payloads(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "one.toml").write_text('base = "chain3"\n[[payload]]\nname = "p1"\nmass = 0.1\nposition = [0, 0, 0]\n')
    (tmp_path / "sub" / "two.toml").write_text('base = "../one.toml"\n[[payload]]\nname = "p2"\nmass = 0.2\n'
                                               'position = [0, 0, 0]\n')
    spec = load_vehicle(tmp_path / "sub" / "two.toml")
    assert spec.name == "two"
    assert spec.bodies[0].mass == pytest.approx(load_vehicle("chain3").bodies[0].mass + 0.3)


def test_an_fmu_build_hashes_the_base_and_refuses_a_base_given_by_path(tmp_path):
    from importlib import resources

    from raybot_fmu.fmi.build import vehicle_content
    texts = vehicle_content(resources.files("raybot_fmu").joinpath("vehicles", "raybot_dive.toml"))
    base = resources.files("raybot_fmu").joinpath("vehicles", "raybot_full.toml").read_text(encoding="utf-8")
    assert len(texts) == 2 and texts[1] == base  # an edit of raybot_full.toml changes raybot_dive's cache key
    (tmp_path / "one.toml").write_text('base = "chain3"\n')
    (tmp_path / "two.toml").write_text('base = "one.toml"\n')
    assert len(vehicle_content(tmp_path / "one.toml")) == 2
    with pytest.raises(VehicleFileError) as err:
        vehicle_content(tmp_path / "two.toml")
    assert (err.value.section, err.value.key) == ("top level", "base") and "one.toml" in err.value.message


REFUSED = {
    "a body": ('[[body]]\nname = "x"\nmass = 1.0\ninertia = [1, 1, 1]\n', "top level", "body", "takes its body from the base"),
    "a joint": ('[[joint]]\nname = "x"\n', "top level", "joint", "it may set only: base, vehicle, initial, controller, payload"),
    "the actuator": ("[actuator]\nkind = \"tendon\"\n", "top level", "actuator", "takes its actuator from the base"),
    "the solver": ("[solver]\ntime_step = 2e-3\n", "top level", "solver", "takes its solver from the base"),
    "the environment": ("[environment]\nwater_density = 1025.0\n", "top level", "environment", "from the base"),
    "gravity": ("[vehicle]\ngravity = 1.62\n", "vehicle", "gravity", "may set only: name, description"),
    "a bad controller value": ("[controller]\nfrequency = -1.0\n", "controller", "frequency", "non-negative"),
    "an unknown controller key": ("[controller.heading]\ngain = 1.0\n", "controller.heading", "gain", "unknown key"),
}


@pytest.mark.parametrize("text, section, key, fragment", REFUSED.values(), ids=REFUSED.keys())
def test_derived_file_refuses_what_belongs_to_the_base(tmp_path, text, section, key, fragment):
    path = tmp_path / "derived.toml"
    path.write_text('base = "raybot_tail"\n' + text)
    with pytest.raises(VehicleFileError) as info:
        load_vehicle(path)
    err = info.value
    assert (err.source, err.section, err.key) == (str(path), section, key)
    assert fragment in err.message


def test_base_cycles_and_missing_bases_are_refused(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('base = "b.toml"\n')
    b.write_text('base = "a.toml"\n')
    with pytest.raises(VehicleFileError, match=r"b\.toml: \[top level\] key 'base': the base files form a cycle: "
                                               r".*a\.toml -> .*b\.toml -> .*a\.toml"):
        load_vehicle(a)
    a.write_text('base = "a.toml"\n')
    with pytest.raises(VehicleFileError, match=r"a\.toml: \[top level\] key 'base': .*cycle"):
        load_vehicle(a)
    a.write_text('base = "raybot_ful"\n')
    with pytest.raises(VehicleFileError, match=r"a\.toml: \[top level\] key 'base': 'raybot_ful' is neither a "
                                               r"shipped vehicle \(chain3, .*\) nor a file"):
        load_vehicle(a)
    a.write_text('base = "bad.toml"\n')
    (tmp_path / "bad.toml").write_text(VEHICLE.replace("mass = 2.0", "mass = -2.0"))
    with pytest.raises(VehicleFileError, match=r"bad\.toml: \[body 'a'\] key 'mass'"):  # the base's own error
        load_vehicle(a)


# ---- the shipped raybot_dive -----------------------------------------------------------------------

def _design_frame_totals(spec):
    """Total mass, displaced volume, and design-frame CG and CB (joints at zero)."""
    mass = sum(b.mass for b in spec.bodies)
    volume = sum(b.volume for b in spec.bodies)
    place = lambda b, p: b.position + quat_to_R(b.orientation) @ p
    cg = sum(b.mass * place(b, b.center_of_gravity) for b in spec.bodies) / mass
    cb = sum(b.volume * place(b, b.center_of_buoyancy) for b in spec.bodies) / volume
    return mass, volume, cg, cb


def test_raybot_dive_is_raybot_full_trimmed_near_neutral_and_level():
    full, dive = load_vehicle("raybot_full"), load_vehicle("raybot_dive")
    same(dive.bodies[1:], full.bodies[1:])
    same(dive.joints, full.joints)
    mass, volume, cg, cb = _design_frame_totals(dive)
    density = dive.environment.water_density
    reserve = density * volume / mass - 1.0
    assert 0.0025 <= reserve <= 0.01  # 0.30 %: the 3.6 % of raybot_full less the trim ballast
    assert abs(cg[0] - cb[0]) < 2e-4  # submerged, the CG sits over the CB: level trim
    assert cg[2] < cb[2]  # and below it: upright
    assert dive.controller.depth.enabled and -dive.initial.position[2] >= 0.3
