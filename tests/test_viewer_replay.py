"""The replay's data side: one reader for the three column namings, and the GUI's time slider moving the bodies
and the plot's cursor (server side; the browser side is tests/test_viewer_render.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from raybot_fmu.cli import main
from raybot_fmu.errors import RaybotError
from raybot_fmu.viewer.recording import read_recording

SWING = Path(__file__).parent / "data" / "swing.toml"  # one body, "bob", on a hinge


@pytest.fixture(scope="module")
def run_csv(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("swing")
    assert main(["run", str(SWING), "--stop-time", "0.5", "--out", str(out)]) == 0
    return out / "run.csv"


def _renamed(run_csv: Path, path: Path, naming: str) -> Path:
    """The run's CSV with its pose columns named as the SSP's (`dynamics.bob.r[1]`) or one FMU's (`bob.r[1]`)."""
    header, body = run_csv.read_text().split("\n", 1)
    names = {"x": "r[1]", "y": "r[2]", "z": "r[3]", "qw": "q[1]", "qx": "q[2]", "qy": "q[3]", "qz": "q[4]"}
    renamed = []
    for column in header.split(","):
        body_name, _, key = column.partition(".")
        renamed.append(naming.format(b=body_name, v=names[key]) if key in names else column)
    path.write_text(",".join(renamed) + "\n" + body)
    return path


@pytest.mark.parametrize("naming", ["dynamics.{b}.{v}", "{b}.{v}"])
def test_the_three_column_namings_read_the_same_poses(run_csv, tmp_path, naming):
    plain = read_recording(run_csv)
    other = read_recording(_renamed(run_csv, tmp_path / "renamed.csv", naming))
    assert plain.bodies == other.bodies == ("bob",)
    assert np.array_equal(plain.r, other.r) and np.array_equal(plain.q, other.q)
    assert np.ptp(plain.r[:, 0, 0]) > 0.5  # it swung


@pytest.mark.parametrize("text, fragment", [
    ("", "empty file"),
    ("t,bob.x\n0,1\n", "no 'time' column"),
    ("time,bob.x,bob.y,bob.z,bob.qw,bob.qx,bob.qy,bob.qz\n0,0,0,nan,1,0,0,0\n", "column 'bob.z' at t = 0 s"),
    ("time,bob.x,bob.y,bob.z,bob.qw,bob.qx,bob.qy,bob.qz\n0,0,0,x,1,0,0,0\n", "not a numeric CSV"),
])
def test_unusable_results_are_refused_naming_file_and_what(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RaybotError, match=fragment) as error:
        read_recording(path)
    assert str(path) in str(error.value)


def test_the_time_slider_moves_the_bodies_and_the_plot_cursor(run_csv):
    pytest.importorskip("viser", reason="the viewer's optional extra 'view' is not installed")
    from raybot_fmu.vehicle import load_vehicle
    from raybot_fmu.viewer.replay import Replay, start_server, stop_server

    recording = read_recording(run_csv)
    server = start_server(0)
    try:
        replay = Replay(server, recording, load_vehicle(str(SWING)))
        replay.signal.value = "bob.z"
        replay.slider.value = 0.3
        k = recording.index_at(0.3)
        assert abs(recording.time[k] - 0.3) < 1e-9
        assert np.allclose(replay.scene.frames[0].position, recording.r[k, 0])
        assert np.allclose(replay.scene.frames[0].wxyz, recording.q[k, 0])
        t, y, now = replay.plot.data
        assert np.array_equal(y, recording.signals["bob.z"])
        assert np.flatnonzero(np.isfinite(now)).tolist() == [k] and now[k] == y[k]
    finally:
        stop_server(server)


def _force_csv(path: Path) -> Path:
    """Two samples of raybot_tail with known poses, fluid forces and tendon tensions in the SSP's naming: the disc
    at (1, 0, 0) turned 90 deg about z, tail1 at (0.8, 0, 0) and tail2 at (0.6, 0, 0) unturned."""
    columns = {"time": [0.0, 0.1]}
    for body, x, q in (("disc", 1.0, (np.sqrt(0.5), 0, 0, np.sqrt(0.5))), ("tail1", 0.8, (1, 0, 0, 0)),
                       ("tail2", 0.6, (1, 0, 0, 0))):
        columns.update({f"dynamics.{body}.r[{k + 1}]": [v, v] for k, v in enumerate((x, 0.0, 0.0))})
        columns.update({f"dynamics.{body}.q[{k + 1}]": [v, v] for k, v in enumerate(q)})
    force = {"F_buoyancy": (0.0, 0.0, 40.0), "F_lift": (1.0, 0.0, -2.0), "F_drag": (-0.5, 0.0, 0.0)}
    for part, f in force.items():
        columns.update({f"hydro.disc.{part}[{k + 1}]": [v, 2 * v] for k, v in enumerate(f)})
    columns.update({f"hydro.disc.F[{k + 1}]": [sum(f[k] for f in force.values()), 2 * sum(f[k] for f in force.values())]
                    for k in range(3)})
    columns.update({"actuator.servo_angle": [0.0, 0.3], "actuator.port.tension": [5.0, 7.0],
                    "actuator.starboard.tension": [0.0, 1.0]})
    path.write_text(",".join(columns) + "\n" + "\n".join(",".join(repr(float(c[k])) for c in columns.values())
                                                           for k in range(2)) + "\n")
    return path


def test_force_arrows_of_each_kind_start_at_the_body_and_point_along_the_force(tmp_path):
    from raybot_fmu.vehicle import load_vehicle
    from raybot_fmu.viewer.forces import recorded_arrows

    spec = load_vehicle("raybot_tail")
    recording = read_recording(_force_csv(tmp_path / "forces.csv"))
    centres = np.array([[[1.0, 0.0, 0.0], [0.8, 0.0, 0.0], [0.6, 0.0, 0.0]]] * 2)  # the shapes' centres: none set
    centres[:, 1:] += [np.asarray(b.shape.center) for b in spec.bodies[1:]]
    arrows = recorded_arrows(recording, spec, centres)
    assert set(arrows) == {"total", "buoyancy", "lift", "drag", "tendon"}  # no added-mass, reactive columns
    lift = arrows["lift"]
    assert lift.starts.shape == (2, 1, 3) and np.allclose(lift.starts[:, 0], [1.0, 0.0, 0.0])
    assert np.allclose(lift.vectors[1, 0], [0.0, 2.0, -4.0])  # body x is inertial y after the 90 deg turn
    assert np.allclose(sum(arrows[k].vectors for k in ("buoyancy", "lift", "drag")), arrows["total"].vectors)
    tendon = arrows["tendon"]  # per route: the exit guide on the disc and the first guide on tail1 pull together
    assert tendon.starts.shape == (2, 4, 3)
    exit_guide = np.array([1.0, 0.0, 0.0]) + [-0.02, -0.2, -0.03]  # disc point (-0.2, 0.02, -0.03) turned
    guide = np.array([0.8, 0.0, 0.0]) + [-0.03, 0.018, 0.0]
    unit = (guide - exit_guide) / np.linalg.norm(guide - exit_guide)
    assert np.allclose(tendon.starts[0, :2], [exit_guide, guide])
    assert np.allclose(tendon.vectors[0, :2], [5.0 * unit, -5.0 * unit])
    assert np.allclose(np.linalg.norm(tendon.vectors[1], axis=1), [7.0, 7.0, 1.0, 1.0])
    assert np.allclose(tendon.vectors.sum(axis=1), 0.0)  # pulls between bodies cancel in pairs


def test_the_replay_draws_each_force_kind_in_its_colour_with_a_legend_and_a_toggle(tmp_path):
    pytest.importorskip("viser", reason="the viewer's optional extra 'view' is not installed")
    from raybot_fmu.vehicle import load_vehicle
    from raybot_fmu.viewer.forces import KINDS
    from raybot_fmu.viewer.replay import Replay, force_legend, start_server, stop_server
    from raybot_fmu.viewer.scene import FORCE_LENGTH

    recording = read_recording(_force_csv(tmp_path / "forces.csv"))
    server = start_server(0)
    try:
        replay = Replay(server, recording, load_vehicle("raybot_tail"))
        scene = replay.scene
        assert {k: a.visible for k, a in scene.arrows.items()} == \
            {"total": True, "buoyancy": False, "drag": False, "lift": False, "tendon": False}
        colours = {k.name: k.colour for k in KINDS}
        assert all(tuple(np.asarray(a.colors).reshape(-1, 3)[0]) == colours[k] for k, a in scene.arrows.items())
        assert len(set(colours.values())) == len(KINDS)
        replay.slider.value = 0.1
        buoyancy = scene.arrows["buoyancy"].points[0]  # (start, end): 80 N, the largest buoyancy, FORCE_LENGTH long
        assert np.allclose(buoyancy[1] - buoyancy[0], [0.0, 0.0, FORCE_LENGTH])
        legend = force_legend(scene)
        assert "buoyancy" in legend and f"{FORCE_LENGTH:g} m = 80 N" in legend and "tendon" in legend
        boxes = {name: box for name, box in replay.force_boxes.items()}
        boxes["buoyancy"].value = True
        assert scene.arrows["buoyancy"].visible
    finally:
        stop_server(server)
