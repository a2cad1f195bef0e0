"""The cost of --live: the main job's co-simulation with and without streaming to the viewer.

Run:  .venv/bin/python benchmarks/bench_live.py [--vehicle raybot_full] [--stop-time 10] [--repeat 3] [--rate 30]
                                                [--browser]

Runs the swim's co-simulation (fmi.master.simulate of the vehicle's SSP, native FMUs, the SSP's step, as
`raybot-fmu swim` does) --repeat times each way, alternating: without a stream, and with viewer.live.LiveStream at
--rate frames per second (what --live adds); --browser also connects a headless Chromium to the stream (on this
machine it renders with SwiftShader, on the CPU the run uses). Prints the real-time factor of the master's step
loop (the best of the runs: the machine is shared) and the slowdown 1 - RTF_live / RTF_plain. The process ends
with os._exit (FMUs loaded, docs/fmi.md).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="raybot_full")
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--browser", action="store_true")
    args = parser.parse_args()

    from raybot_fmu.components import components_for, vehicle_file
    from raybot_fmu.fmi.build import ensure_system
    from raybot_fmu.fmi.master import simulate
    from raybot_fmu.viewer.browser import headless_client
    from raybot_fmu.viewer.live import LiveStream

    path, spec = vehicle_file(args.vehicle)
    ssp = ensure_system(path, components_for(spec))
    stream = LiveStream(spec, port=0, rate=args.rate)
    rtf = {"plain": [], "live": []}
    with contextlib.ExitStack() as viewer:
        if args.browser:
            viewer.enter_context(headless_client(stream.server))
        for _ in range(args.repeat):
            for mode in ("plain", "live"):
                result = simulate(ssp, args.stop_time, None, output_interval=0.01,
                                  observe=stream.outputs if mode == "live" else None)
                rtf[mode].append(result.real_time_factor)
                print(f"{mode:>5}: real-time factor {rtf[mode][-1]:.3f}", flush=True)
    plain, live = max(rtf["plain"]), max(rtf["live"])
    print(f"{args.vehicle}, swim {args.stop_time:g} s, best of {args.repeat}: RTF {plain:.3f} without, {live:.3f} with "
          f"--live at {args.rate:g} frames/s ({stream.frames} frames drawn, "
          f"{'a headless Chromium' if args.browser else 'no browser'} viewing): slowdown {100 * (1 - live / plain):.1f} %")
    stream.close()
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
