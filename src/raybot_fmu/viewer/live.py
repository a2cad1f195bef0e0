"""`--live`: a running simulation streams its body poses to the 3D viewer (a viser server in this process).

The run hands the stream its poses after every step; the stream draws at most `rate` frames per wall-clock second
(and the last sample at the end), keeping only the latest sample otherwise, so the run is slowed only by the frames
drawn. Viewers (browser tabs) may come and go
at any time: the server keeps the scene and the latest poses, and sends them to a viewer that opens late; one
that closes mid-run leaves the run going. The stream raises nothing into the run.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np

from ..errors import RaybotError
from .recording import pose_columns
from .replay import start_server, stop_server
from .scene import VehicleScene

FRAME_RATE = 15.0  # Hz: frames drawn per wall-clock second (default of --live-rate; 30 cost 12 % of a swim here)


class LiveStream:
    """The vehicle `spec` shown live on a viser server at `port` (0: a free one), `rate` frames per second;
    `flat` as in VehicleScene. `shown` is the last sample drawn, (t, r, q)."""

    def __init__(self, spec, port: int = 8080, rate: float = FRAME_RATE, flat: bool = False):
        self.spec, self.period, self.last = spec, 1.0 / rate, -np.inf
        self.server = start_server(port)
        self.scene = VehicleScene(self.server, spec, [b.name for b in spec.bodies],
                                  extent=(np.full(3, -1.0), np.full(3, 1.0)), flat=flat)
        self.columns = None  # indices of each body's pose in the output vector of `outputs`
        self.frames, self.shown, self.pending = 0, None, None

    @property
    def url(self) -> str:
        return f"http://localhost:{self.server.get_port()}"

    def poses(self, t: float, r: np.ndarray, q: np.ndarray) -> None:
        """Take the sample r (bodies, 3), q (bodies, 4) of time t; draw it if a frame is due."""
        self.pending = (t, r, q)
        if time.perf_counter() - self.last >= self.period:
            self.flush()

    def outputs(self, names, t: float, y: np.ndarray) -> None:
        """Take the poses in an FMI master's output vector y of the columns `names` (the SSP's naming)."""
        if self.columns is None:
            self.columns = np.array([[list(names).index(c) for c in pose_columns(list(names), b.name)]
                                     for b in self.spec.bodies])
        pose = y[self.columns]  # a copy: the master reuses y
        self.poses(t, pose[:, :3], pose[:, 3:])

    def flush(self) -> None:
        """Draw the last sample taken, if not drawn yet."""
        if self.pending is None:
            return
        t, r, q = self.pending
        self.pending, self.last = None, time.perf_counter()
        self.scene.show(r, q)
        self.frames += 1
        self.shown = (t, np.array(r), np.array(q))

    def close(self) -> None:
        stop_server(self.server)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--live, --port and --live-rate on a command that runs a simulation."""
    parser.add_argument("--live", action="store_true", help="stream the run to the 3D viewer in the browser")
    parser.add_argument("--port", type=int, default=8080, help="--live: the viewer's port (default 8080)")
    parser.add_argument("--live-rate", type=float, default=FRAME_RATE,
                        help=f"--live: frames per second (default {FRAME_RATE:g})")


def vehicle_of(target: str):
    """The vehicle of `simulate`'s target: a vehicle name or .toml, or an .ssp named after a shipped vehicle."""
    from pathlib import Path

    from ..vehicle import load_vehicle, vehicle_names

    if not target.endswith(".ssp"):
        return load_vehicle(target)
    if Path(target).stem in vehicle_names():
        return load_vehicle(Path(target).stem)
    raise RaybotError(f"{target}: --live draws a vehicle's shapes: name the vehicle (a shipped name or its .toml) "
                      "instead of the .ssp, or an .ssp named after a shipped vehicle")


@contextlib.contextmanager
def live_stream(args, spec):
    """The LiveStream the options of add_arguments ask for (its address printed), else None; closed after."""
    if not getattr(args, "live", False):
        yield None
        return
    if not (np.isfinite(args.live_rate) and args.live_rate > 0):
        raise RaybotError(f"--live-rate {args.live_rate:g}: must be a positive number of frames per second")
    stream = LiveStream(spec, args.port, args.live_rate)
    print(f"{spec.name}: streaming live to {stream.url}", flush=True)
    try:
        yield stream
        stream.flush()
    finally:
        stream.close()
