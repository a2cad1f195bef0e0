"""Vehicle-file keys of [environment] and [body.hydro]: defaults, and refusals naming file/section/key."""

import numpy as np
import pytest

from raybot_fmu.errors import VehicleFileError
from raybot_fmu.hydro import BodyHydroSpec, EnvironmentSpec, compile_hydro, parse_body_hydro, parse_environment
from raybot_fmu.hydro.params import cp_geometry
from raybot_fmu.tables import Table
from raybot_fmu.vehicle import load_vehicle
from raybot_fmu.spec import BodySpec, Shape, VehicleSpec

BOX = BodySpec(name="b", mass=1.0, inertia=np.eye(3), volume=0.0036, shape=Shape("box", (0.3, 0.2, 0.06)))
BARE = BodySpec(name="b", mass=1.0, inertia=np.eye(3))


def hydro(keys, body=None):
    return parse_body_hydro(Table(keys, "v.toml", "body 'b'.hydro"), body)


def test_defaults():
    assert parse_environment(None).water_density == EnvironmentSpec().water_density == 1000.0
    env = parse_environment(Table({}, "v.toml", "environment"))
    assert env.water_density == 1000.0 and not env.current.any()
    h = hydro({}, BOX)
    assert h.buoyancy and h.added_mass and h.drag and h.lift and h.froude_krylov
    assert not h.unsteady_lift and not h.leading_edge_suction and h.lift_area == 0.0


def test_centre_of_pressure_travels_from_quarter_chord_behind_the_leading_edge_to_mid_chord():
    h = hydro({"lift_area": 0.05, "normal_coefficient": 1.0}, BOX)
    assert h.chord_length == pytest.approx(0.3) and np.allclose(h.leading_edge, [0.15, 0, 0]) and h.cp_travel
    reference, travel = cp_geometry(h)  # mid-chord, and the 0.25 c the CP sits ahead of it at small angles
    assert np.allclose(reference, [0, 0, 0]) and travel == pytest.approx(0.075)
    h = hydro({"lift_area": 0.05, "chord": [-2, 0, 0], "leading_edge": [-0.1, 0, 0], "chord_length": 0.2,
               "cp_chord_fraction": 0.4, "cp_travel": False}, BARE)
    reference, travel = cp_geometry(h)
    assert np.allclose(h.chord, [-1, 0, 0]) and np.allclose(reference, [-0.02, 0, 0]) and travel == 0.0
    h = hydro({"lift_area": 0.05, "center_of_pressure": [0.01, 0, 0], "chord_length": 0.2}, BARE)
    assert not h.cp_travel and cp_geometry(h)[1] == 0.0 and np.allclose(cp_geometry(h)[0], [0.01, 0, 0])


@pytest.mark.parametrize("table, key", [
    ({"water_density": -1.0}, "water_density"),
    ({"current": [1.0, 2.0]}, "current"),
    ({"current_frequency": [0, -1, 0]}, "current_frequency"),
    ({"current_amplitude": [0.1, 0, 0]}, "current_amplitude"),
    ({"curent": [0.1, 0, 0]}, "curent"),
])
def test_environment_refusals(table, key):
    with pytest.raises(VehicleFileError) as err:
        parse_environment(Table(table, "v.toml", "environment"))
    assert (err.value.source, err.value.section, err.value.key) == ("v.toml", "environment", key)


@pytest.mark.parametrize("table, key, body", [
    ({"drag_linear": [1, 1, 1]}, "drag_linear", None),
    ({"drag_quadratic": [1, 1, 1, 1, 1, -1]}, "drag_quadratic", None),
    ({"lift_area": float("nan")}, "lift_area", None),
    ({"chord": [0, 0, 0]}, "chord", None),
    ({"normal": [1, 0, 0.1]}, "normal", None),
    ({"stall_angle": 2.0}, "stall_angle", None),
    ({"stall_angle": 0.0}, "stall_angle", None),
    ({"cp_chord_fraction": 1.5}, "cp_chord_fraction", None),
    ({"suction_efficiency": 1.2}, "suction_efficiency", None),
    ({"unsteady_lift": True}, "unsteady_lift", None),
    ({"leading_edge_suction": True, "lift_area": 0.1, "stall_angle": float(np.pi / 2)}, "stall_angle", None),
    ({"leading_edge": [0, 0, 0], "center_of_pressure": [0, 0, 0]}, "center_of_pressure", None),
    ({"lift_area": 0.1, "center_of_pressure": [0, 0, 0], "cp_travel": True}, "cp_travel", BOX),
    ({"buoyancy": 1}, "buoyancy", None),
    ({"lift_aera": 0.1}, "lift_aera", None),
    ({"drag_coefficient": [1, 1, 1]}, "drag_coefficient", BARE),
    ({"lift_area": 0.1}, "chord_length", BARE),
    ({"lift_area": 0.1, "chord_length": -0.1}, "chord_length", BARE),
])
def test_body_hydro_refusals(table, key, body):
    with pytest.raises(VehicleFileError) as err:
        hydro(table, body)
    assert (err.value.source, err.value.section, err.value.key) == ("v.toml", "body 'b'.hydro", key)


@pytest.mark.parametrize("hydro, key", [(BodyHydroSpec(lift_area=0.1), "chord_length"),
                                        (BodyHydroSpec(chord=np.array([2.0, 0, 0])), "chord"),
                                        (BodyHydroSpec(normal=np.array([0.6, 0, 0.8])), "normal")])
def test_compile_checks_python_built_bodies_too(hydro, key):
    body = BodySpec(name="fin", mass=1.0, inertia=np.eye(3), hydro=hydro)
    with pytest.raises(VehicleFileError) as err:
        compile_hydro(VehicleSpec(name="v", bodies=(body,), source="py"))
    assert (err.value.source, err.value.section, err.value.key) == ("py", "body 'fin'.hydro", key)


VEHICLE = """
[vehicle]
name = "floater"

[environment]
water_density = 1025.0
current = [0.1, 0.0, 0.0]

[[body]]
name = "hull"
mass = 10.0
inertia = [0.1, 0.2, 0.3]
[body.shape]
kind = "box"
dimensions = [0.5, 0.3, 0.1]
[body.hydro]
drag_coefficient = [0.8, 1.0, 1.2]
lift_area = 0.15
normal_coefficient = 1.2
stall_angle = 0.35
"""


def test_vehicle_file_sections_reach_the_model(tmp_path):
    path = tmp_path / "floater.toml"
    path.write_text(VEHICLE)
    spec = load_vehicle(path)
    assert spec.environment.water_density == 1025.0
    model = compile_hydro(spec)
    assert model.density == 1025.0 and model.moving_water
    assert model.drag_quadratic[0, :3] == pytest.approx(0.5 * 1025 * np.array([0.8, 1.0, 1.2]) *
                                                        [0.3 * 0.1, 0.5 * 0.1, 0.5 * 0.3])
    assert model.lift_area[0] == 0.15 and np.allclose(model.cp_reference[0], 0) and model.cp_travel[0] == pytest.approx(0.125)
    path.write_text(VEHICLE.replace("stall_angle = 0.35", "stall_angle = 0.35\nnormal = [1.0, 0.0, 0.0]"))
    with pytest.raises(VehicleFileError) as err:
        load_vehicle(path)
    assert (err.value.section, err.value.key) == ("body 'hull'.hydro", "normal")
