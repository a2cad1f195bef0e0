"""`raybot-fmu movie RESULTS --out DIR`: a recorded run rendered offline in a headless browser, written as
DIR/<results name>.mp4 (H.264, imageio-ffmpeg's ffmpeg), .gif, or .png (one still of the last sample)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..cli_options import out, progress
from ..errors import RaybotError
from .browser import headless_client, look, render
from .forces import KINDS
from .recording import read_recording
from .replay import recording_vehicle, scene_for, show_sample, start_server, stop_server

FORMATS = ("mp4", "gif", "png")
VIEW_DIRECTION = np.array([-0.55, -0.75, 0.45])  # from the vehicle towards the camera: above, behind, to starboard
VIEW_DISTANCE = 1.4  # m
VIEW_FOV = 0.7  # rad, vertical


def camera_for(scene, r: np.ndarray, q: np.ndarray):
    """(position, target) of a camera following the vehicle: VIEW_DISTANCE along VIEW_DIRECTION from its middle."""
    target = scene.centres(r, q).mean(axis=0)
    return target + VIEW_DISTANCE * VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION), target


def frame_indices(recording, fps: float, speed: float) -> list[int]:
    """The sample shown in each frame: frames every speed/fps s of simulated time from the first sample to the last."""
    return [recording.index_at(t) for t in np.arange(recording.time[0], recording.time[-1] + 1e-9, speed / fps)]


def write_movie(results: Path, out_dir: Path, fmt: str = "mp4", *, vehicle: str | None = None, fps: float = 25.0,
                speed: float = 1.0, width: int = 960, height: int = 720, progress: bool = False,
                forces=("total",)) -> Path:
    """Render the run of `results` to out_dir/<stem>.<fmt>, drawing the force kinds `forces` it records
    (viewer/forces.py); returns the path."""
    import imageio.v2 as imageio

    for option, value in (("--fps", fps), ("--speed", speed)):
        if not (np.isfinite(value) and value > 0):
            raise RaybotError(f"{option} {value:g}: must be a positive number")
    if out_dir.exists() and not out_dir.is_dir():
        raise RaybotError(f"--out {out_dir}: exists and is not a folder")
    recording = read_recording(results)
    spec = recording_vehicle(recording, vehicle)
    frames = frame_indices(recording, fps, speed) if fmt != "png" else [len(recording.time) - 1]
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{Path(results).stem}.{fmt}"
    server = start_server(0)
    try:
        scene = scene_for(server, recording, spec, shown=forces)
        with headless_client(server) as client:
            if fmt == "png":
                show_sample(scene, recording, int(frames[0]))
                look(client, *camera_for(scene, recording.r[frames[0]], recording.q[frames[0]]), VIEW_FOV)
                imageio.imwrite(path, render(client, width, height))
                return path
            options = {"fps": fps, "codec": "libx264", "macro_block_size": 8} if fmt == "mp4" else \
                {"duration": 1000.0 / fps, "loop": 0}
            with imageio.get_writer(path, **options) as writer:
                for n, k in enumerate(frames):
                    show_sample(scene, recording, int(k))
                    look(client, *camera_for(scene, recording.r[k], recording.q[k]), VIEW_FOV)
                    writer.append_data(render(client, width, height))
                    if progress:
                        sys.stdout.write(f"\rframe {n + 1}/{len(frames)}")
                        sys.stdout.flush()
            if progress:
                sys.stdout.write("\n")
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    finally:
        stop_server(server)
    return path


def _pixels(text: str) -> int:
    value = int(text) if text.isdigit() else 0
    if not 16 <= value <= 1280 or value % 8:
        raise argparse.ArgumentTypeError(f"expected a multiple of 8 from 16 to 1280 pixels, got '{text}'")
    return value


def _kinds(text: str) -> tuple[str, ...]:
    kinds = () if text == "none" else tuple(filter(None, text.split(",")))
    unknown = [k for k in kinds if k not in {k.name for k in KINDS}]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown force kind '{unknown[0]}' (known: "
                                         f"{', '.join(k.name for k in KINDS)}, or none)")
    return kinds


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", type=Path, help="a results CSV of run, swim or simulate (or fmpy's simulate_ssp)")
    out(parser, "<results stem>.mp4 (or .gif, .png)")
    parser.add_argument("--format", choices=FORMATS, default="mp4",
                        help="mp4 (default), gif, or png: one still of the last sample")
    parser.add_argument("--vehicle", default=None,
                        help="the vehicle (name or .toml) whose shapes are drawn (default: the shipped vehicle "
                             "owning the CSV's bodies)")
    parser.add_argument("--fps", type=float, default=25.0, help="frames per second of the movie (default 25)")
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per movie second (default 1)")
    parser.add_argument("--width", type=_pixels, default=960, help="frame width [px] (default 960)")
    parser.add_argument("--height", type=_pixels, default=720, help="frame height [px] (default 720)")
    parser.add_argument("--forces", type=_kinds, default=("total",),
                        help="force arrows drawn where the CSV has them: comma-separated kinds of "
                             f"{', '.join(k.name for k in KINDS)}, or none (default total)")
    progress(parser, "a frame counter")


def run(args) -> int:
    progress = sys.stdout.isatty() if args.progress is None else args.progress
    path = write_movie(args.results, args.out, args.format, vehicle=args.vehicle, fps=args.fps, speed=args.speed,
                       width=args.width, height=args.height, progress=progress, forces=args.forces)
    print(f"wrote {path}")
    return 0
