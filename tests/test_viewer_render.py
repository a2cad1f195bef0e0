"""The viewer in a real headless browser (Chromium, WebGL on SwiftShader): a replayed raybot_full run shows every
body where the CSV's poses put it, for the column naming of `run` and for the SSP's naming (our master's `swim`)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viewer's optional extra 'view' is not installed")
from raybot_fmu.spatial import quat_to_R  # noqa: E402
from raybot_fmu.viewer.browser import find_chromium, headless_client, look, render  # noqa: E402
from raybot_fmu.viewer.recording import read_recording  # noqa: E402
from viewer_camera import HEIGHT, WIDTH, FOV, camera, drawn_centroid, project  # noqa: E402
from raybot_fmu.viewer.replay import recording_vehicle, scene_for, show_sample, start_server, stop_server  # noqa: E402

needs_browser = pytest.mark.skipif(find_chromium() is None, reason="no Chromium browser installed (apt-get install chromium)")

# The tolerance: pixel quantization and anti-aliased edges move a silhouette's centroid by well under 0.5 px; the
# perspective of a body 0.4 m off the optical axis at 20 m (0.02 rad) adds a side face 0.1 m deep x 0.02 = 2 mm
# wide (1.8 px at 900 px/m) to one side of its silhouette, moving the centroid by less than 1 px. A body 1 cm out of
# place is 9 px off.
TOLERANCE_PX = 1.5


def _results(tmp_path_factory, command: list[str], name: str) -> Path:
    out = tmp_path_factory.mktemp(command[0])
    subprocess.run([sys.executable, "-m", "raybot_fmu.cli", *command, "--out", str(out)], check=True,
                   capture_output=True, env=os.environ.copy(), timeout=1800)
    return out / name


@pytest.fixture(scope="session")
def run_csv(tmp_path_factory) -> Path:
    """1 s of raybot_full, monolithic: columns <body>.x .. <body>.qz."""
    return _results(tmp_path_factory, ["run", "raybot_full", "--stop-time", "1"], "run.csv")


@pytest.fixture(scope="session")
def swim_csv(tmp_path_factory) -> Path:
    """1 s of raybot_full swimming through its SSP with our master: the SSP's names dynamics.<body>.r[k], .q[k]."""
    return _results(tmp_path_factory, ["swim", "raybot_full", "--stop-time", "1"], "swim.csv")


def _centres(recording, spec, k: int) -> np.ndarray:
    """The shape centres of the CSV's bodies at sample k, r + R(q) c, from the vehicle file's shapes."""
    shapes = {b.name: b.shape for b in spec.bodies}
    return np.array([recording.r[k, i] + quat_to_R(recording.q[k, i]) @ np.asarray(shapes[b].center)
                     for i, b in enumerate(recording.bodies)])


@needs_browser
@pytest.mark.parametrize("results", ["run_csv", "swim_csv"])
def test_replayed_raybot_full_shows_each_body_at_its_projected_pose(results, request, tmp_path):
    recording = read_recording(request.getfixturevalue(results))
    spec = recording_vehicle(recording, "raybot_full")
    assert len(recording.bodies) == 9
    k = len(recording.time) - 1
    centres = _centres(recording, spec, k)
    position, target = camera(centres.mean(axis=0))
    expected = project(centres, position, target)
    server = start_server(0)
    try:
        scene = scene_for(server, recording, spec, flat=True)
        show_sample(scene, recording, k)
        with headless_client(server) as client:
            look(client, position, target, FOV)
            full = render(client, WIDTH, HEIGHT)
            colours, errors = [], []
            for i, name in enumerate(recording.bodies):
                for j, frame in enumerate(scene.frames):
                    frame.visible = i == j
                alone = render(client, WIDTH, HEIGHT)
                centroid, count = drawn_centroid(alone)
                assert count > 100, f"{name}: {count} pixels drawn"
                errors.append(np.linalg.norm(centroid - expected[i]))
                colours.append(np.median(alone[np.any(alone < 250, axis=2)], axis=0))
    finally:
        stop_server(server)
    from imageio.v3 import imwrite
    imwrite(tmp_path / f"viewer_flat_{results}.png", full)
    print(f"{results}: centroid - projected centre [px]:", dict(zip(recording.bodies, np.round(errors, 2))))
    assert max(errors) < TOLERANCE_PX, dict(zip(recording.bodies, np.round(errors, 2)))
    for name, colour in zip(recording.bodies, colours):  # and all 9 are seen together, each in its own colour
        seen = np.all(np.abs(full.astype(float) - colour) < 8, axis=2).sum()
        assert seen > 50, f"{name}: its colour {colour} covers {seen} pixels of the whole vehicle's image"
    if os.environ.get("RAYBOT_VIEWER_IMAGES"):  # regenerates docs/img/viewer_flat_*.png
        shutil.copy(tmp_path / f"viewer_flat_{results}.png", Path(os.environ["RAYBOT_VIEWER_IMAGES"]))


@needs_browser
@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_movie_writes_one_frame_per_step_of_the_run_headless(fmt, run_csv, tmp_path):
    from imageio.v3 import imread
    from raybot_fmu.cli import main

    out = tmp_path / "movie"
    assert main(["movie", str(run_csv), "--out", str(out), "--format", fmt, "--fps", "5", "--width", "320",
                 "--height", "240"]) == 0
    frames = imread(out / f"run.{fmt}", index=None)
    assert sorted(p.name for p in out.iterdir()) == [f"run.{fmt}"]
    assert frames.shape[0] == 6 and frames.shape[1:3] == (240, 320)  # 0, 0.2, .., 1 s
    assert np.abs(frames[-1].astype(float) - frames[0]).mean() > 1.0  # the ray moved between them
