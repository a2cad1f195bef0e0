"""The seed's experiments on coarse grids: the shapes of Fig. 10 and Fig. 5, the Fig. 11 turn and dive."""

import numpy as np
import pytest

from raybot_fmu.experiments.glide import regime, sweep_glide
from raybot_fmu.experiments.maneuvers import REF, VEHICLES, maneuver_spec, run_maneuvers, schedule
from raybot_fmu.spatial import quat_to_euler
from raybot_fmu.system import compile_system, default_references, simulate_system
from raybot_fmu.experiments.tailbeat import beat_frequency, sweep_tailbeat, swim
from raybot_fmu.vehicle import load_vehicle


def test_beat_frequency_of_a_sine():
    t = np.linspace(0.0, 3.0, 3001)
    assert beat_frequency(t, 0.3 + np.sin(2 * np.pi * 1.7 * t + 0.4)) == pytest.approx(1.7, rel=1e-3)


@pytest.fixture(scope="module")
def sweep():
    # coarse Fig. 10 grid; 12 s swims at dt = 2.5 ms (the paper-grade run: orchestration/validation_tables.py fig10)
    rows, failed = sweep_tailbeat("raybot_tail", [0.5, 1.0, 1.5, 2.0, 3.0], duration=12.0, window=3.0, dt=2.5e-3,
                                  jobs=2)
    assert not failed
    return {row["frequency_hz"]: row for row in rows}


def test_tail_amplitude_falls_with_frequency(sweep):
    amplitude = [sweep[f]["tail_amplitude_m"] for f in (1.0, 1.5, 2.0, 3.0)]
    # Fig. 10 top; measured 0.136, 0.092, 0.071, 0.048 m: the passive caudal segment lags the tail root
    assert amplitude[0] > amplitude[1] > amplitude[2] > amplitude[3]
    assert 0.03 < amplitude[0] < 0.3  # centimetres at the tip, less than the 0.3 m tail could sweep


def test_cruising_speed_rises_with_frequency_up_to_the_servo_limit_and_strouhal_in_the_swimming_range(sweep):
    # Fig. 10 bottom: measured 0.137, 0.286, 0.310, 0.324, 0.341 m/s at 0.5, 1, 1.5, 2, 3 Hz (3 Hz at 0.3 rad is the
    # servo's rate limit). With the caudal fin's strip-theory added mass (before 2026-12-17) the speed levelled off
    # above 1.5 Hz and fell (0.314, 0.298, 0.260 here): the fin's 3-D added mass is half of it (docs/validation.md)
    speed = [sweep[f]["cruise_speed_m_s"] for f in (0.5, 1.0, 1.5, 2.0, 3.0)]
    assert speed[1] > 1.8 * speed[0] > 0.1
    assert speed[1] < speed[2] < speed[3] < speed[4]
    row = sweep[2.0]
    assert row["strouhal"] == pytest.approx(2.0 * row["tail_amplitude_m"] / row["cruise_speed_m_s"])
    # with the caudal fin's reactive thrust (Lighthill) the ray swims at the Strouhal numbers of swimming
    # animals and robots, 0.2-0.8 (measured 0.48, 0.45, 0.44, 0.42 at 1-3 Hz; 1.2-2.3 with the quasi-steady
    # loads alone, docs/validation.md)
    assert all(0.2 < sweep[f]["strouhal"] < 0.8 for f in (1.0, 1.5, 2.0, 3.0))


def test_swim_at_1_5_hz_holds_pitch_and_height_without_porpoising():
    """Munk moment counted once (cp_net_of_munk): over the last 6 s of a 20 s swim the disc's pitch varies by
    0.05 deg and its height by 0.04 mm (measured); with the Munk moment counted twice (the option off) the same
    swim porpoises, 25.9 deg and 23 mm."""
    model, out = swim("raybot_tail", 1.5, 0.3, 20.0, 2.5e-3)
    keep = out["time"] >= out["time"][-1] - 6.0
    _, pitch, _ = quat_to_euler(out["q"][keep, model.root])
    assert np.degrees(np.ptp(pitch)) < 2.0
    assert np.ptp(out["r"][keep, model.root, 2]) < 0.005


def test_glide_speed_falls_as_the_glide_angle_rises():
    # centred ballast: the disc glides steeply (59 deg, 0.19 m/s, steady over 20-24 s); 4 cm forward the travelling
    # centre of pressure trims it at a small attack angle: a shallow, faster glide (16 deg, 0.31 m/s). With the
    # Munk moment counted once no trim exists from ~6 cm on: the ray pitches over (docs/validation.md).
    rows, failed = sweep_glide("raybot_full", [0.0, 0.04], duration=20.0, window=3.0, dt=5e-3, jobs=2)
    assert not failed
    steep, shallow = rows
    assert steep["steady"] and steep["level"] and abs(steep["pitch_deg"]) < 2.0
    assert steep["glide_angle_deg"] > shallow["glide_angle_deg"] + 30.0
    assert steep["glide_speed_m_s"] * 1.2 < shallow["glide_speed_m_s"]  # Fig. 5C: speed inversely related to angle
    assert all(r["glide_angle_deg"] > 0 for r in rows)  # negatively buoyant: it descends


def test_a_steady_run_is_a_glide_only_with_the_disc_level():
    """Fig. 5's classes: a steady run pitched 72 deg nose down (the 8 cm ballast) is a dive, not a glide."""
    row = {"steady": 1, "pitch_deg": 0.4}
    assert regime({**row, "level": 1}) == "glide"
    assert regime({**row, "pitch_deg": 71.7, "level": 0}) == "dive"
    assert regime({**row, "pitch_deg": -33.2, "level": 0}) == "nose-up fall"
    assert regime({**row, "steady": 0, "level": 1}) == "not steady"


def test_tail_bias_turns_the_ray():
    (straight, turn), failed = run_maneuvers("raybot_full", duration=4.0, dt=2.5e-3, names=("straight", "turn"),
                                             jobs=2)
    assert not failed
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


def test_maneuver_csv_holds_every_body_pose_which_the_viewer_reads(tmp_path):
    from raybot_fmu.experiments.maneuvers import write_maneuvers
    from raybot_fmu.viewer.recording import read_recording

    (turn,), failed = run_maneuvers(None, duration=0.2, dt=2.5e-3, names=("turn",), jobs=1)
    assert not failed
    csv, _ = write_maneuvers([turn], tmp_path)
    recording = read_recording(csv)
    spec = load_vehicle("raybot_full")
    assert recording.bodies == tuple(b.name for b in spec.bodies)
    assert np.allclose(recording.r, turn["r"], atol=1e-5) and np.allclose(recording.q, turn["q"], atol=1e-5)
    root = recording.bodies.index(spec.root or spec.bodies[0].name)
    assert np.array_equal(recording.signals["x"], recording.r[:, root, 0])  # the root's columns, as before
    assert np.ptp(recording.r[:, recording.bodies.index("tail2"), 1]) > 1e-3  # the tail moves sideways
