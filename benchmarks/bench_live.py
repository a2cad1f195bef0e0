"""The cost of --live: the main job's swim with and without streaming to the viewer, a headless viewer connected.

Run:  .venv/bin/python benchmarks/bench_live.py [--vehicle raybot_full] [--stop-time 10] [--repeat 3] [--rate 30]

Runs experiments.swim.swim (our master, the vehicle's native FMUs, the SSP's step) --repeat times each way,
alternating: without a stream, and with viewer.live.LiveStream at --rate frames per second and a headless Chromium
viewing it. Prints the real-time factor of the master's step loop (the best of the runs: the machine is shared)
and the slowdown 1 - RTF_live / RTF_plain. The process ends with os._exit (FMUs loaded, docs/fmi.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="raybot_full")
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--rate", type=float, default=30.0)
    args = parser.parse_args()

    from raybot_fmu.experiments.swim import swim
    from raybot_fmu.vehicle import load_vehicle
    from raybot_fmu.viewer.browser import headless_client
    from raybot_fmu.viewer.live import LiveStream

    spec = load_vehicle(args.vehicle)
    stream = LiveStream(spec, port=0, rate=args.rate)
    rtf = {"plain": [], "live": []}
    with tempfile.TemporaryDirectory() as out, headless_client(stream.server):
        for _ in range(args.repeat):
            for mode in ("plain", "live"):
                s = swim(args.vehicle, args.stop_time, None, Path(out),
                         observe=stream.outputs if mode == "live" else None)
                rtf[mode].append(s["real_time_factor"])
                print(f"{mode:>5}: real-time factor {rtf[mode][-1]:.3f}", flush=True)
    plain, live = max(rtf["plain"]), max(rtf["live"])
    print(f"{args.vehicle}, swim {args.stop_time:g} s, best of {args.repeat}: RTF {plain:.3f} without, {live:.3f} with "
          f"--live at {args.rate:g} frames/s ({stream.frames} frames drawn): slowdown {100 * (1 - live / plain):.1f} %")
    stream.close()
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
