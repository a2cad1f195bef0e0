"""The compiled hydro step of a swimming vehicle, replayed on the body states of a monolithic swim, deep and at the
surface: µs per step and (under callgrind) instructions per step, independent of the machine's load.

Run:  .venv/bin/python benchmarks/bench_hydro_step.py [VEHICLE] [--steps N] [--pose deep|surface]
      valgrind --tool=callgrind --toggle-collect='hydrodynamic_loads_step*' \
          .venv/bin/python benchmarks/bench_hydro_step.py --steps 300 --repeat 1 --pose surface
      (callgrind counts the C of the step alone, over the replay's N steps: "Collected" / N = instructions per
      hydro step; --pose picks the one pose replayed; the swim runs in a child process, which valgrind does
      not follow)

The swim (system.system_step at dt = 1 ms from the vehicle file's start, fully submerged) records every body's
state r, q, v, w before each step. `deep` replays them as they are; `surface` lifts every state by the same
height so that the root body's origin lies on the surface z = 0 (the wings and tail then pierce it). The replay
writes them into the buffers of the compiled step the HydrodynamicLoads FMU runs and evaluates it. Also printed:
the bodies whose bounding box crosses the surface in the pose, the step Function's instructions (those of the
Functions it calls, by name), and the size of its compiled library.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np

from raybot_fmu.compiled import compiled_library, flat_kernel, loaded
from raybot_fmu.components import HYDRO, vehicle_file
from raybot_fmu.hydro import compile_hydro
from raybot_fmu.hydro.parameters import parameter_values
from raybot_fmu.spatial import quat_to_R
from raybot_fmu.system import compile_system, default_references, initial_system_state, system_step

DT = 1e-3


def record(vehicle: str, steps: int) -> np.ndarray:
    """(steps, N, 13): every body's r, q, v, w before each step of a swim."""
    model = compile_system(vehicle_file(vehicle)[1])
    state, references, out = initial_system_state(model), default_references(model), []
    for _ in range(steps):
        b = state.body
        out.append(np.hstack([b.r, b.q, b.v, b.w]))
        state = system_step(model, state, references, DT)
    return np.array(out)


def crossing(spec, states: np.ndarray) -> np.ndarray:
    """(steps, N) bool: the mesh bodies with vertices on both sides of z = 0 (a box: its bounding box crosses)."""
    hydro = compile_hydro(spec)
    geom = hydro.surface
    out = np.zeros(states.shape[:2], dtype=bool)
    for k, i in enumerate(geom.mesh_bodies):
        corners = geom.tet_vertices[geom.tet_owner == k].reshape(-1, 3)
        up = quat_to_R(states[:, i, 3:7] / np.linalg.norm(states[:, i, 3:7], axis=1)[:, None])[:, 2]
        height = states[:, i, 2, None] + up @ corners.T
        out[:, i] = (height.min(axis=1) < 0) & (height.max(axis=1) > 0)
    return out


def replay(step, rows: np.ndarray, p: np.ndarray, repeat: int) -> float:
    """Best of `repeat`: µs per evaluation of the compiled step on the rows of u (x = 0, c = p, h = DT)."""
    kernel = flat_kernel(step)
    _, u, c, h = kernel.inputs
    c[...] = p
    h[0] = DT
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for row in rows:
            u[...] = row
            kernel.evaluate()
        best = min(best, (time.perf_counter() - start) / len(rows))
    return best * 1e6


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("vehicle", nargs="?", default="raybot_full")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--pose", choices=("deep", "surface", "both"), default="both")
    args = parser.parse_args(argv)
    path, spec = vehicle_file(args.vehicle)
    component = HYDRO.create(path)
    traced = component.functions.step
    step = loaded(component.functions).step  # the same C, compiled (cached by content)
    with multiprocessing.get_context("spawn").Pool(1) as pool:  # a fresh process: valgrind does not follow it
        states = pool.apply(record, (args.vehicle, args.steps))
    poses = {"deep": states, "surface": states - np.eye(13)[2] * states[:, :1, 2, None]}
    library = compiled_library(traced)
    inner = {f.name(): f.n_instructions() for f in traced.find_functions() if f.is_a("SXFunction")}
    print(f"{args.vehicle}: hydro step {traced.name()}: {traced.n_instructions()} instructions"
          + (f" ({', '.join(f'{k} {v}' for k, v in inner.items())})" if inner else "")
          + f"; compiled library {library.stat().st_size / 1024:.0f} KiB")
    for name in (("deep", "surface") if args.pose == "both" else (args.pose,)):
        rows = poses[name].reshape(len(states), -1)
        cuts = crossing(spec, poses[name]).sum(axis=1)
        print(f"  {name}: bodies crossing the surface per step {cuts.min()}..{cuts.max()} (mean {cuts.mean():.1f}); "
              f"{replay(step, rows, parameter_values(compile_hydro(spec).spec), args.repeat):.2f} µs/step (best of {args.repeat})")


if __name__ == "__main__":
    main()
