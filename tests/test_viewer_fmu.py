"""Visualizer.fmu: the viewer as a component of an SSP. Its core draws the poses it is given; in a co-simulation
with our master (pythonfmu build, in a child process) it serves the viewer's page while the run goes and leaves
the other components' results bit for bit unchanged."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viewer's optional extra 'view' is not installed")
from raybot_fmu.viewer.browser import find_chromium, headless_client, look, render  # noqa: E402
from raybot_fmu.viewer.fmu import make_component  # noqa: E402
from viewer_camera import FOV, HEIGHT, WIDTH, camera, project  # noqa: E402

SWING = Path(__file__).parent / "data" / "swing.toml"  # one 0.1 m cube, colour viewer.scene.BODY_COLOURS[0]
TOLERANCE_PX = 1.5  # as in test_viewer_render


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium browser installed (apt-get install chromium)")
def test_visualizer_core_draws_its_input_pose_with_its_shape_parameters():
    core = make_component(SWING)
    parameters = {p.name: p.start for p in core.ports if p.causality == "parameter"}
    assert parameters["bob.shape[1]"] == 0.1 and parameters["port"] == 8080
    parameters.update({"port": 0, "bob.shape[1]": 0.3})  # any free port; a box 0.3 m long instead of 0.1
    core.configure(parameters)
    r, q = np.array([0.4, -0.2, -0.7]), np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])  # yawed 0.6 rad
    assert core.step(0.0, 0.01, np.concatenate([r, q])).size == 0
    try:
        with headless_client(core.stream.server) as client:
            position, target = camera(r)
            look(client, position, target, FOV)
            image = render(client, WIDTH, HEIGHT).astype(int)
    finally:
        core.stream.close()
    red = (image[..., 0] - np.maximum(image[..., 1], image[..., 2])) > 30  # the cube, lit and shaded faces
    pixels = np.argwhere(red)
    assert len(pixels) > 100
    assert np.linalg.norm(pixels.mean(axis=0)[::-1] + 0.5 - project(r[None], position, target)[0]) < TOLERANCE_PX
    spread = np.sqrt(np.linalg.eigvalsh(np.cov(pixels.T)))  # along its principal axes: 0.3 m x 0.1 m, not a cube
    assert spread[1] > 2.0 * spread[0], spread


def test_visualizer_fmu_serves_the_viewer_in_a_cosimulation_and_changes_no_result():
    port = _free_port()
    child = subprocess.run([sys.executable, str(Path(__file__).parent / "viewer_fmu_child.py"), str(SWING),
                            str(port), "0.3"], capture_output=True, text=True, timeout=1800, env=os.environ.copy(),
                           cwd=Path(__file__).parent)
    assert child.returncode == 0, child.stderr[-2000:]
    report = json.loads(child.stdout.strip().splitlines()[-1])
    assert report["page"]["status"] == 200 and report["page"]["size"] > 200, report
    assert report["final"]["viewer"] == report["final"]["plain"]
    assert np.linalg.norm(np.subtract(report["final"]["plain"], report["start"])) > 0.1  # it swung


def test_build_with_the_visualizer_but_the_native_build_is_one_line_exit_2(tmp_path, capsys):
    from raybot_fmu.cli import main

    assert main(["build", str(SWING), "--out", str(tmp_path / "fmus"), "--visualizer", "--build", "native"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--visualizer" in err and "pythonfmu" in err, err
    assert not (tmp_path / "fmus").exists()
