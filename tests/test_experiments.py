"""The seed's experiments on coarse grids: the shapes of Fig. 10 and Fig. 5, the Fig. 11 turn and dive."""

import numpy as np
import pytest

from raybot_fmu.experiments.glide import sweep_glide
from raybot_fmu.experiments.maneuvers import REF, VEHICLES, maneuver_spec, run_maneuvers, schedule
from raybot_fmu.spatial import quat_to_euler
from raybot_fmu.system import compile_system, default_references, simulate_system
from raybot_fmu.experiments.tailbeat import beat_frequency, sweep_tailbeat
from raybot_fmu.vehicle import load_vehicle


def test_beat_frequency_of_a_sine():
    t = np.linspace(0.0, 3.0, 3001)
    assert beat_frequency(t, 0.3 + np.sin(2 * np.pi * 1.7 * t + 0.4)) == pytest.approx(1.7, rel=1e-3)


@pytest.fixture(scope="module")
def sweep():
    # coarse Fig. 10 grid; 12 s swims at dt = 2.5 ms (the paper-grade run: orchestration/validation_tables.py fig10)
    return sweep_tailbeat("raybot_tail", [1.5, 2.0, 3.0], duration=12.0, window=3.0, dt=2.5e-3, jobs=2)


def test_tail_amplitude_falls_with_frequency(sweep):
    amplitude = [row["tail_amplitude_m"] for row in sweep]
    assert amplitude[0] > amplitude[1] > amplitude[2]  # the servo cannot follow: Fig. 10 top
    assert 0.03 < amplitude[0] < 0.3  # centimetres at the tip, less than the 0.3 m tail could sweep


def test_cruising_speed_rises_from_2_to_3_hz_and_strouhal_in_the_swimming_range(sweep):
    speed = {row["frequency_hz"]: row["cruise_speed_m_s"] for row in sweep}
    # Fig. 10 bottom: faster beats, faster swim up to the servo's limit (2 pi f A = 5.24 rad/s at 2.8 Hz);
    # measured 0.216 and 0.226 m/s. The 1.5 Hz swim is not steady after 12 s (the ray porpoises, pitch
    # -16 .. +26 deg over 30 s, docs/validation.md): 0.252 m/s here, 0.163 m/s over 20-30 s.
    assert speed[3.0] > speed[2.0] > 0.1
    row = next(r for r in sweep if r["frequency_hz"] == 2.0)
    assert row["strouhal"] == pytest.approx(2.0 * row["tail_amplitude_m"] / row["cruise_speed_m_s"])
    # with the caudal fin's reactive thrust (Lighthill) the ray swims at the Strouhal numbers of swimming
    # animals and robots, 0.2-0.8 (measured 0.62 at 2 Hz, 0.44 at 3 Hz; 1.2-1.6 with the quasi-steady loads
    # alone, docs/validation.md)
    assert all(0.2 < r["strouhal"] < 0.8 for r in sweep if r["frequency_hz"] >= 2.0)


def test_glide_speed_falls_as_the_glide_angle_rises():
    # centred ballast: the disc parachutes (80 deg, 0.19 m/s, steady); 8.5 cm forward the travelling centre
    # of pressure trims it at a small attack angle: a shallow, faster glide (26 deg, 0.22 m/s after 20 s).
    # Beyond ~10 cm no trim exists and the ray pitches over (docs/validation.md).
    rows = sweep_glide("raybot_full", [0.0, 0.085], duration=20.0, window=3.0, dt=5e-3, jobs=2)
    steep, shallow = rows
    assert steep["steady"] and abs(steep["pitch_deg"]) < 2.0
    assert steep["glide_angle_deg"] > shallow["glide_angle_deg"] + 30.0
    assert steep["glide_speed_m_s"] * 1.08 < shallow["glide_speed_m_s"]  # Fig. 5C: speed inversely related to angle
    assert all(r["glide_angle_deg"] > 0 for r in rows)  # negatively buoyant: it descends


def test_tail_bias_turns_the_ray():
    straight, turn = run_maneuvers("raybot_full", duration=4.0, dt=2.5e-3, names=("straight", "turn"), jobs=2)
    yaw_change = lambda res: res["rpy"][-1, 2] - res["rpy"][int(0.3 * len(res["rpy"])), 2]
    assert abs(yaw_change(turn) - yaw_change(straight)) > 2.0  # degrees: the bias step turns it


def test_depth_loop_bends_the_tail_and_a_dive_command_pitches_the_nose_down():
    model = compile_system(maneuver_spec("raybot_full", "dive"))
    assert [model.body.coordinate_names[k] for k in model.commanded] == ["tail_root[1]"]
    assert model.command_gain == pytest.approx([105.4])  # angle command -> effort D1 angle
    refs = default_references(model)
    refs[REF["amplitude_ref"]] = 0.0  # no tailbeat: only the bend acts
    pitch = {}
    for depth_ref in (0.0, 0.5):
        refs[REF["depth_ref"]] = depth_ref
        out = simulate_system(model, 0.25, 2.5e-3, refs.copy(), record_every=100)
        pitch[depth_ref] = np.degrees(quat_to_euler(out["q"][-1, model.root])[1])
        if depth_ref > 0:  # the dive command bends the tail down (eta < 0: the shipped sign is -1)
            assert out["eta"][-1, model.commanded[0]] < -0.2  # 0.32 rad after 0.25 s
    assert abs(pitch[0.0]) < 1.0 and pitch[0.5] > 3.0  # measured -0.02 and 6.2 deg; pitch positive = nose down


def test_trimmed_ray_dives_when_depth_ref_steps_down_and_holds_depth_otherwise():
    # raybot_dive (0.3 % reserve buoyancy, level trim) cruising 0.3 m deep; depth_ref 0.3 -> 0.6 m at t = 0
    assert VEHICLES["dive"] == "raybot_dive"
    model = compile_system(maneuver_spec("raybot_dive", "dive"))
    bend = model.body.coordinate_names.index("tail_root[1]")
    base = default_references(model)
    assert base[REF["depth_ref"]] == pytest.approx(0.3)
    depth, out = {}, {}
    for step in (0.0, 0.3):
        refs = base.copy()
        refs[REF["depth_ref"]] += step
        out[step] = simulate_system(model, 6.0, 2.5e-3, refs, record_every=40)
        depth[step] = -out[step]["r"][:, model.root, 2]
    assert abs(depth[0.0][-1] - 0.3) < 0.05  # held: measured 0.32 m after 6 s
    assert depth[0.3][-1] > depth[0.0][-1] + 0.1  # measured 0.47 m: 0.15 m deeper
    pitch = np.degrees(quat_to_euler(out[0.3]["q"][:, model.root])[1])
    assert pitch.max() > 8.0  # nose down (positive pitch), measured 17 deg
    assert out[0.3]["eta"][:, bend].min() < -0.3  # the tail bent down to pitch it (eta < 0), measured -0.42 rad


def test_dive_schedule_steps_depth_ref_from_the_vehicle_default_and_back():
    base = np.zeros(len(REF))
    base[REF["depth_ref"]] = 0.3
    refs = schedule("dive", base, 30.0)
    assert [refs(t)[REF["depth_ref"]] for t in (0.0, 6.0, 17.9, 18.0)] == pytest.approx([0.3, 0.6, 0.6, 0.3])
