"""A headless Chromium as the viser client: it renders the scene (WebGL on SwiftShader) for screenshots and movies.

The camera is set from Python: `look(client, position, target, fov)` puts it at `position` (inertial, m) looking at
`target`, Z up, vertical field of view `fov` [rad]; `render` returns the client's (H, W, 3) RGB frame.
The browser is the child of the calling thread and ends with it (Linux PR_SET_PDEATHSIG), also when the
process is killed by a signal and no `finally` runs; its own child processes end when it does. Its profile
folder (a temporary folder named after the owning process) is removed at the end, or, when that process was
killed, by the next headless_client of any process.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import RaybotError

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
WINDOW = (1280, 960)  # the browser's window: every render must fit in it
CONNECT_TIMEOUT = 90.0  # s for the browser to start and open the scene (first start compiles its shaders)
PROFILE_PREFIX = "raybot_chromium_"  # + "<owner pid>_": the browser's profile folder in the temporary folder
PROFILE_PATIENCE = 10.0  # s to retry removing the profile while the browser's children still write into it
PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h): the signal a process gets when its parent thread ends


def find_chromium() -> str | None:
    """The path of a Chromium-family browser on the PATH, else None."""
    return next((path for path in map(shutil.which, BROWSERS) if path), None)


def _die_with_parent() -> None:
    """In the forked child before exec: ask the kernel for SIGKILL when the parent thread ends (Linux only)."""
    if ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_profiles() -> None:
    """Remove the profile folders left by processes that were killed while their browser ran."""
    for folder in Path(tempfile.gettempdir()).glob(f"{PROFILE_PREFIX}*_*"):
        owner = folder.name.removeprefix(PROFILE_PREFIX).split("_")[0]
        if owner.isdigit() and not _running(int(owner)):
            shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def headless_client(server):
    """A headless Chromium connected to the viser `server`; yields its ClientHandle, ends the browser after."""
    browser = find_chromium()
    if browser is None:
        raise RaybotError(f"no Chromium browser on the PATH (looked for {', '.join(BROWSERS)}): headless rendering "
                          "needs one (Debian: apt-get install chromium)")
    before = set(server.get_clients())
    remove_stale_profiles()
    profile = Path(tempfile.mkdtemp(prefix=f"{PROFILE_PREFIX}{os.getpid()}_"))
    try:
        process = subprocess.Popen(
            [browser, "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--disable-gpu-sandbox", "--no-first-run", "--mute-audio", f"--user-data-dir={profile}",
             f"--window-size={WINDOW[0]},{WINDOW[1]}", f"http://127.0.0.1:{server.get_port()}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        try:
            deadline = time.monotonic() + CONNECT_TIMEOUT
            while not set(server.get_clients()) - before:
                if process.poll() is not None or time.monotonic() > deadline:
                    raise RaybotError(f"{browser} did not open the viewer at port {server.get_port()} "
                                      f"within {CONNECT_TIMEOUT:g} s (exit status {process.poll()})")
                time.sleep(0.05)
            client_id = min(set(server.get_clients()) - before)
            yield server.get_clients()[client_id]
        finally:
            process.terminate()
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    finally:
        _remove_profile(profile)


def _remove_profile(folder: Path, patience: float = PROFILE_PATIENCE) -> None:
    """Remove the browser's profile folder. The browser's own child processes end shortly after it and may still
    write into the folder meanwhile (rmtree then fails: "Directory not empty"), so a failed removal is retried for
    `patience` s; what is still left then goes with remove_stale_profiles once this process has ended."""
    deadline = time.monotonic() + patience
    while folder.exists():
        try:
            shutil.rmtree(folder)
        except OSError:
            if time.monotonic() > deadline:
                return
            time.sleep(0.1)


def look(client, position, target, fov: float) -> None:
    """Camera at `position` looking at `target` (inertial, m), Z up, vertical field of view `fov` [rad]."""
    with client.atomic():
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.fov = float(fov)
        client.camera.position = tuple(float(x) for x in position)
        client.camera.look_at = tuple(float(x) for x in target)


def render(client, width: int, height: int) -> np.ndarray:
    """The client's frame, (height, width, 3) uint8 RGB (PNG transport: lossless)."""
    if width > WINDOW[0] or height > WINDOW[1]:
        raise RaybotError(f"a frame of {width} x {height} pixels is larger than the browser's window "
                          f"{WINDOW[0]} x {WINDOW[1]}")
    image = client.get_render(height, width, transport_format="png", timeout=120.0)
    rgb, alpha = image[..., :3].astype(float), image[..., 3:4].astype(float) / 255.0  # transparent background
    return (rgb * alpha + 255.0 * (1.0 - alpha)).round().astype(np.uint8)
