"""`raybot-fmu view RESULTS`: a recorded run in 3D in the browser (viser), with a time slider, play/pause, speed,
body frames and force arrows on demand, and a plot of a chosen signal linked to the same time cursor."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..errors import RaybotError
from .recording import TIME_COLUMNS, Recording, read_recording
from .forces import KINDS, recorded_arrows
from .scene import FORCE_LENGTH, VehicleScene, body_shape, shape_centres

FRAME_RATE = 30.0  # Hz of the playback loop


def import_viser():
    """viser, or a one-line RaybotError telling how to install the optional extra."""
    try:
        import viser
    except ImportError:
        raise RaybotError("the 3D viewer needs the optional extra 'view': pip install 'raybot_fmu[view]'") from None
    return viser


def recording_vehicle(recording: Recording, vehicle: str | None):
    """The vehicle spec of a recording: the given name/.toml, else the shipped vehicle owning its bodies (of several,
    the one named in the results' path, else the first by name: they differ in their parameters, not in shapes)."""
    from ..vehicle import load_vehicle, vehicle_names

    if vehicle is not None:
        return load_vehicle(vehicle)
    owners = [s for s in map(load_vehicle, vehicle_names()) if set(recording.bodies) <= {b.name for b in s.bodies}]
    if not owners:
        raise RaybotError(f"{recording.source}: no shipped vehicle has the bodies {', '.join(recording.bodies)}: "
                          "name its vehicle file with --vehicle")
    named = [s for s in owners if s.name in Path(recording.source).as_posix()]
    return (named or owners)[0]


def start_server(port: int, host: str = "127.0.0.1"):
    """A viser server on exactly `port` (0: any free port); a one-line RaybotError if the port is taken (viser
    itself would move to the next port). viser's banner and its log of refused handshakes are kept off the output."""
    import contextlib
    import io
    import logging
    import socket

    viser = import_viser()
    if not 0 <= port <= 65535:
        raise RaybotError(f"--port {port}: not a TCP port (0 to 65535; 0: any free one)")
    if port:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            try:
                probe.bind((host, port))
            except OSError as exc:
                raise RaybotError(f"--port {port}: cannot serve the viewer there ({exc.strerror})") from None
    logging.getLogger("websockets.server").setLevel(logging.CRITICAL)
    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)


def stop_server(server) -> None:
    """Stop a server of start_server (without viser's 'Server stopped' line)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def scene_for(server, recording: Recording, spec, *, flat: bool = False, shown=("total",)) -> VehicleScene:
    """The vehicle's scene for `recording`, spanning its trajectory, at its first sample; the force kinds it records
    (viewer/forces.py, none when `flat`), those in `shown` visible. Its arrows are kept on it (`recorded`)."""
    root = recording.bodies.index(spec.root) if spec.root in recording.bodies else 0
    extent = (recording.r.min(axis=(0, 1)), recording.r.max(axis=(0, 1)))
    centres = shape_centres([body_shape(spec, b) for b in recording.bodies], recording.r, recording.q)
    arrows = {} if flat else recorded_arrows(recording, spec, centres)
    scene = VehicleScene(server, spec, recording.bodies, trail=None if flat else recording.r[:, root], extent=extent,
                         flat=flat, forces={k: (a.starts.shape[1], a.largest) for k, a in arrows.items()}, shown=shown)
    scene.recorded = arrows
    show_sample(scene, recording, 0)
    return scene


def show_sample(scene: VehicleScene, recording: Recording, k: int) -> None:
    scene.show(recording.r[k], recording.q[k], {kind: (a.starts[k], a.vectors[k]) for kind, a in scene.recorded.items()})


def force_legend(scene: VehicleScene) -> str:
    """Markdown: one line per force kind drawn, its colour's square, what it is, and its scale."""
    return "\n\n".join(f"{k.swatch} **{k.name}**: {k.label}, {FORCE_LENGTH:g} m = {FORCE_LENGTH / scene.force_scale[k.name]:.3g} N"
                        for k in KINDS if k.name in scene.arrows)


class Replay:
    """The interactive replay: scene plus GUI (time slider, play, speed, frames, forces, a signal plot)."""

    def __init__(self, server, recording: Recording, spec):
        self.server, self.recording = server, recording
        self.scene = scene_for(server, recording, spec)
        gui, t = server.gui, recording.time
        step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        self.slider = gui.add_slider("time [s]", min=float(t[0]), max=float(t[-1]), step=step, initial_value=float(t[0]))
        self.playing = gui.add_checkbox("play", initial_value=True)
        self.speed = gui.add_number("speed", initial_value=1.0, min=0.01, max=100.0, step=0.1)
        frames = gui.add_checkbox("body frames", initial_value=False)
        frames.on_update(lambda _: self.scene.show_frames(frames.value))
        self.force_boxes = {}  # kind -> its checkbox
        if self.scene.arrows:
            with gui.add_folder("forces"):
                gui.add_markdown(force_legend(self.scene))
                for kind, arrows in self.scene.arrows.items():
                    box = self.force_boxes[kind] = gui.add_checkbox(kind, initial_value=arrows.visible)
                    box.on_update(lambda event, arrows=arrows: setattr(arrows, "visible", event.target.value))
        names = [n for n in recording.signals if n not in TIME_COLUMNS]
        self.signal = gui.add_dropdown("plot", options=names, initial_value=names[0])
        self.plot = gui.add_uplot(self._plot_data(), ({"label": "time [s]"}, {"label": "value", "stroke": "blue"},
                                                      {"label": "now", "stroke": "red", "points": {"show": True}}),
                                  aspect=1.5)
        self.signal.on_update(lambda _: self._replot())
        self.slider.on_update(lambda _: self._moved())

    def _plot_data(self):
        t, y = self.recording.time, self.recording.signals[self.signal.value]
        now = np.full_like(y, np.nan)
        now[self.recording.index_at(self.slider.value)] = y[self.recording.index_at(self.slider.value)]
        return (t, y, now)

    def _replot(self):
        self.plot.data = self._plot_data()

    def _moved(self):
        show_sample(self.scene, self.recording, self.recording.index_at(self.slider.value))
        self._replot()

    def play(self) -> None:
        """Advance the slider while 'play' is on (wrapping at the end), until interrupted."""
        t0, t1 = float(self.recording.time[0]), float(self.recording.time[-1])
        last = time.perf_counter()
        while True:
            time.sleep(1.0 / FRAME_RATE)
            now = time.perf_counter()
            if self.playing.value:
                t = self.slider.value + (now - last) * self.speed.value
                self.slider.value = t0 if t > t1 else t
            last = now


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", type=Path, help="a results CSV of run, swim or simulate (or fmpy's simulate_ssp)")
    parser.add_argument("--vehicle", default=None,
                        help="the vehicle (name or .toml) whose shapes are drawn (default: the shipped vehicle "
                             "owning the CSV's bodies)")
    parser.add_argument("--port", type=int, default=8080, help="port of the viewer's web page (default 8080)")


def run(args) -> int:
    recording = read_recording(args.results)
    spec = recording_vehicle(recording, args.vehicle)
    server = start_server(args.port)
    replay = Replay(server, recording, spec)
    print(f"{recording.source}: {len(recording.bodies)} bodies of {spec.name}, {recording.time[-1]:g} s; "
          f"open http://localhost:{server.get_port()} (Ctrl-C ends)")
    try:
        replay.play()
    except KeyboardInterrupt:
        pass
    finally:
        stop_server(server)
    return 0
