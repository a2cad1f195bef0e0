"""--live: a running simulation streams to the viewer; a viewer closed mid-run leaves the run going, one opened late
gets the scene and the latest pose; the commands' bad options end in one line, exit status 2."""

from __future__ import annotations

import contextlib
import socket
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viewer's optional extra 'view' is not installed")
from raybot_fmu.cli import main  # noqa: E402
from raybot_fmu.system import compile_system, simulate_system  # noqa: E402
from raybot_fmu.vehicle import load_vehicle  # noqa: E402
from raybot_fmu.viewer.browser import find_chromium, headless_client, look, remove_stale_profiles, render  # noqa: E402
from raybot_fmu.viewer.live import LiveStream  # noqa: E402
from viewer_camera import FOV, HEIGHT, WIDTH, camera, drawn_centroid, project  # noqa: E402

SWING = Path(__file__).parent / "data" / "swing.toml"  # a cube on a 1 m hinge from 60 degrees
TOLERANCE_PX = 1.5  # as in test_viewer_render: a box's centroid at 20 m is its centre's image to < 1 px


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium browser installed (apt-get install chromium)")
def test_live_stream_survives_a_viewer_closing_mid_run_and_shows_the_latest_pose_to_a_late_one():
    spec = load_vehicle(str(SWING))
    model = compile_system(spec)
    stream = LiveStream(spec, port=0, flat=True)
    events = []
    with contextlib.ExitStack() as early, contextlib.ExitStack() as late:
        early.enter_context(headless_client(stream.server))

        def observe(t, r, q):
            stream.poses(t, r, q)
            if t >= 0.3 and "closed" not in events:  # the first viewer goes away mid-run
                early.close()
                events.append("closed")
            if t >= 0.5 and "joined" not in events:  # a second one opens later, mid-run
                events.append(late.enter_context(headless_client(stream.server)))
                events.append("joined")

        out = simulate_system(model, 0.8, 1e-3, observe=observe)
        assert "closed" in events and "joined" in events
        assert np.all(np.isfinite(out["r"])) and abs(out["time"][-1] - 0.8) < 1e-9
        stream.flush()  # the end of the run: its last sample is drawn
        t_shown, r_shown, q_shown = stream.shown
        assert abs(t_shown - 0.8) < 1e-9 and np.allclose(r_shown, out["r"][-1])
        client = events[-2]
        start = out["r"][0, 0]
        position, target = camera(r_shown[0])
        look(client, position, target, FOV)
        centroid, count = drawn_centroid(render(client, WIDTH, HEIGHT))
        stream.close()
    assert np.linalg.norm(r_shown[0] - start) > 0.5  # it did swing
    assert count > 100
    assert np.linalg.norm(centroid - project(r_shown[:1], position, target)[0]) < TOLERANCE_PX


def test_live_on_a_taken_port_is_one_line_exit_2(tmp_path, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        status = main(["run", "pendulum", "--stop-time", "0.01", "--live", "--port", str(port),
                       "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and f"--port {port}" in err, err
    assert not (tmp_path / "out").exists()


def test_view_of_a_missing_file_or_one_without_poses_is_one_line_exit_2(tmp_path, capsys):
    assert main(["view", str(tmp_path / "absent.csv")]) == 2
    assert capsys.readouterr().err.strip() == f"raybot-fmu: error: {tmp_path / 'absent.csv'}: no such results file"
    no_poses = tmp_path / "no_poses.csv"
    no_poses.write_text("time,controller.servo_command\n0,0.1\n0.01,0.2\n")
    assert main(["movie", str(no_poses), "--out", str(tmp_path / "movie")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no body pose columns" in err and str(no_poses) in err, err
    assert not (tmp_path / "movie").exists()


def _descendants(pid: int) -> set[int]:
    """The process ids below `pid` (children, their children, ...), read from /proc."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _running(pids: set[int]) -> set[int]:
    """Those of `pids` still running (zombies, which only wait to be reaped, do not count)."""
    alive = set()
    for pid in pids:
        with contextlib.suppress(OSError):
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                alive.add(pid)
    return alive


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium browser installed (apt-get install chromium)")
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process tree from /proc (Linux)")
def test_the_headless_browser_dies_with_a_process_killed_by_a_signal_and_its_profile_is_removed_later():
    import signal
    import subprocess
    import sys
    import time

    child = subprocess.Popen([sys.executable, "-c", (
        "import time\n"
        "from raybot_fmu.viewer.browser import headless_client\n"
        "from raybot_fmu.viewer.replay import start_server\n"
        "with headless_client(start_server(0)):\n"
        "    print('connected', flush=True)\n"
        "    time.sleep(600)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "connected"
        browser = _descendants(child.pid)
        assert browser, "the child started no browser process"
        main_browser = min(browser)  # the first one started; its profile flag names the folder
        flags = Path(f"/proc/{main_browser}/cmdline").read_text().split("\0")
        profile = Path(next(f for f in flags if f.startswith("--user-data-dir=")).split("=", 1)[1])
        assert profile.is_dir()
        child.send_signal(signal.SIGKILL)  # no finally, no atexit: only the kernel can end the browser now
        child.wait(10)
        deadline = time.monotonic() + 30.0
        while _running(browser) and time.monotonic() < deadline:
            time.sleep(0.2)
        survivors = _running(browser)
    finally:
        child.kill()
    assert not survivors, f"browser processes {sorted(survivors)} outlived their killed parent"
    assert profile.is_dir()  # nobody removed it: its owner was killed
    remove_stale_profiles()  # what the next headless_client does first
    assert not profile.exists()


def test_cil_live_streams_the_scenario_from_its_child_process_and_changes_no_result(tmp_path):
    from raybot_fmu.cil import Scenario, Thresholds
    from raybot_fmu.cil.runner import run_suite
    from raybot_fmu.spatial import quat_to_euler

    assert main(["build", "raybot_tail", "--out", str(tmp_path / "fmus")]) == 0
    controller = tmp_path / "fmus" / "TailbeatController.fmu"  # the plant's own controller, as the one under test
    s = Scenario("turn", "2 s, heading step at 0.5 s", 2.0, "heading", (("heading_ref", 0.5, 0.2),), 0.5, 0.05,
                 Thresholds(rms_error=10.0))
    spec = load_vehicle("raybot_tail")
    stream = LiveStream(spec, port=0, rate=200.0)
    try:
        (live,), _ = run_suite(controller, "raybot_tail", [s], stream=stream)
    finally:
        stream.close()
    (plain,), _ = run_suite(controller, "raybot_tail", [s], jobs=1)  # on a Dask worker, not streamed
    assert live.metrics == plain.metrics and np.array_equal(live.series["tracked"], plain.series["tracked"])
    t, r, q = stream.shown  # the last sample the child sent: the run's end
    assert stream.frames >= 2 and abs(t - 2.0) < 1e-9 and np.all(np.isfinite(r))
    root = [b.name for b in spec.bodies].index(spec.root or spec.bodies[0].name)
    yaw = quat_to_euler(q[root])[2]
    assert abs(np.angle(np.exp(1j * (yaw - live.series["tracked"][-1])))) < 1e-9  # the recorded heading at the end


def test_cil_live_with_a_scheduler_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "c.fmu").write_bytes(b"")
    status = main(["cil", "raybot_tail", str(tmp_path / "c.fmu"), "--live", "--port", "0", "--scheduler",
                   "tcp://127.0.0.1:1"])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "--live" in err and "--scheduler" in err, err
