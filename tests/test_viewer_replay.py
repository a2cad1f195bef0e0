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
