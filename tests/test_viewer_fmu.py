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


@pytest.fixture(scope="module")
def native_ssps(tmp_path_factory):
    """(the swing's native SSP, the same with Visualizer.fmu): the four-FMU build of `build --visualizer`."""
    from raybot_fmu.cli import main

    out = {}
    for name, extra in (("plain", []), ("viewer", ["--visualizer"])):
        folder = tmp_path_factory.mktemp(name)
        assert main(["build", str(SWING), "--out", str(folder), "--native", *extra]) == 0
        out[name] = folder / "swing.ssp"
    return out


def test_native_build_with_the_visualizer_keeps_the_visualizer_pythonfmu(native_ssps):
    import zipfile

    folder = native_ssps["viewer"].parent
    for model in ("RigidBodyDynamics", "HydrodynamicLoads"):  # native: the C step, no Python
        with zipfile.ZipFile(folder / f"{model}.fmu") as fmu:
            assert f"binaries/linux64/{model}.so" in fmu.namelist() and not any(n.endswith(".py") for n in fmu.namelist())
    with zipfile.ZipFile(folder / "Visualizer.fmu") as fmu:  # the viewer: pythonfmu's binary and a script
        assert any(n.startswith("resources/") and n.endswith(".py") for n in fmu.namelist())
    assert "resources/Visualizer.fmu" in zipfile.ZipFile(native_ssps["viewer"]).namelist()


def _external(master: str, native_ssps, tmp_path) -> dict:
    """tests/viewer_external_child.py MASTER on the two SSPs (0.5 s, the Visualizer on a free port)."""
    import sysconfig

    env = os.environ.copy()
    if master == "libcosim":  # a C host loading the pythonfmu Visualizer needs libpython's symbols (docs/fmi.md)
        env["LD_PRELOAD"] = str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))
    child = subprocess.run([sys.executable, str(Path(__file__).parent / "viewer_external_child.py"), master,
                            str(native_ssps["plain"]), str(native_ssps["viewer"]), str(_free_port()), "0.5", "0.001",
                            str(tmp_path), "bob"], capture_output=True, text=True, timeout=600, env=env)
    assert child.returncode == 0, child.stderr[-2000:]
    report = json.loads(child.stdout.strip().splitlines()[-1])
    assert report["page"].get("status") == 200 and report["page"]["size"] > 200, report["page"]  # served mid-run
    return report


def test_fmpy_runs_the_native_ssp_with_the_visualizer_serving_and_unchanged_results(native_ssps, tmp_path):
    series = _external("fmpy", native_ssps, tmp_path)["series"]
    assert series["viewer"] == series["plain"]  # bit for bit: the Visualizer has no outputs
    assert abs(series["plain"]["1"][-1] - series["plain"]["1"][0]) > 0.1  # it swung


def test_libcosim_runs_the_native_ssp_with_the_visualizer_and_its_csv_replays(native_ssps, tmp_path, capsys):
    pytest.importorskip("libcosimpy", reason="libcosim (libcosimpy) is not installed")
    from raybot_fmu.cli import main
    from raybot_fmu.viewer.recording import read_recording

    _external("libcosim", native_ssps, tmp_path)
    csvs = {name: sorted((tmp_path / name).glob("dynamics_*.csv")) for name in ("plain", "viewer")}
    assert [len(c) for c in csvs.values()] == [1, 1], csvs  # libcosim's file observer: <instance>_<date>.csv
    header = csvs["viewer"][0].read_text().split("\n", 1)[0]
    assert header.startswith("Time,StepCount,") and ",bob.r[1]," in header and ",bob.q[4]," in header  # its naming
    assert ",bob.I[1,1]," in header  # a matrix entry's comma unquoted: the reader joins it back
    plain, viewer = (read_recording(c[0]) for c in csvs.values())
    assert np.array_equal(plain.r, viewer.r) and np.array_equal(plain.q, viewer.q)  # unchanged by the viewer
    assert viewer.bodies == ("bob",) and abs(viewer.time[-1] - 0.5) < 1e-9
    assert np.linalg.norm(viewer.r[-1, 0] - viewer.r[0, 0]) > 0.1  # it swung
    if find_chromium() is not None:  # the libcosim file replayed: a still of its last sample
        assert main(["movie", str(csvs["viewer"][0]), "--vehicle", str(SWING), "--format", "png", "--width", "160",
                     "--height", "120", "--out", str(tmp_path / "movie")]) == 0
        assert (tmp_path / "movie" / f"{csvs['viewer'][0].stem}.png").stat().st_size > 1000
