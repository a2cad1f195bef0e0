"""Runs one CIL scenario's co-simulation in its own process (FMUs are loaded only here; ends with os._exit).

Usage: python -m raybot_fmu.cil.child CONFIG.json OUT.npz. CONFIG: ssp, controller, duration,
schedule {input: [[t, value], ...]}, parameters (an .ssv or null), names (recorded outputs), live (null, or
{fd, rate, columns}: write "t value ..." lines of those output columns -- the bodies' poses -- to the inherited
file descriptor fd, at most `rate` a wall-clock second and the last sample at the end: `raybot-fmu cil --live`).
Writes OUT.npz (time + the named outputs) or, on a co-simulation failure, OUT.npz.error (the message).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def live_writer(live: dict):
    """(observe for the master, finish) writing samples of the output columns live["columns"] to descriptor live["fd"]."""
    stream, period = os.fdopen(live["fd"], "w"), 1.0 / live["rate"]
    state = {"last": -float("inf"), "latest": None, "index": None}

    def write():
        t, values = state["latest"]
        stream.write(" ".join(map(repr, [float(t), *values.tolist()])) + "\n")
        stream.flush()
        state["last"] = time.perf_counter()

    def observe(names, t, y):
        if state["index"] is None:
            state["index"] = [list(names).index(c) for c in live["columns"]]
        state["latest"] = (t, y[state["index"]])  # a copy: the master reuses y
        if time.perf_counter() - state["last"] >= period:
            write()

    def finish():
        if state["latest"] is not None:
            write()
        stream.close()
    return observe, finish


def main(config: Path, out: Path) -> int:
    from raybot_fmu.errors import RaybotError
    from raybot_fmu.fmi.master import simulate

    cfg = json.loads(Path(config).read_text())
    schedule = {k: np.array(v, dtype=float) for k, v in cfg["schedule"].items()}

    def inputs(t: float) -> dict[str, float]:
        return {k: float(v[np.searchsorted(v[:, 0], t + 1e-12, side="right") - 1, 1]) for k, v in schedule.items()}
    observe, finish = live_writer(cfg["live"]) if cfg.get("live") else (None, None)
    try:
        result = simulate(Path(cfg["ssp"]), cfg["duration"], cfg.get("step_size"),
                          replace={"controller": Path(cfg["controller"])}, inputs=inputs,
                          parameters=cfg["parameters"] and Path(cfg["parameters"]),
                          output_interval=cfg["output_interval"], progress=False, observe=observe)
        if finish is not None:
            finish()
    except RaybotError as error:
        Path(str(out) + ".error").write_text(str(error))
        return 3
    np.savez(out, time=result.time, **{n: result[n] for n in cfg["names"]}, wall_time=result.wall_time)
    return 0


if __name__ == "__main__":
    status = 1
    try:
        status = main(Path(sys.argv[1]), Path(sys.argv[2]))
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
