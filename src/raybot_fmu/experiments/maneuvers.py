"""Seed Fig. 11: 6-DOF manoeuvres of the full ray — straight swim, turn, dive and surface.

Each manoeuvre is a vehicle file's controller driven by a reference schedule:
  straight — the default tailbeat, heading held;
  turn     — a tail bias step (bias_ref) at t_turn: the yaw rate follows the bias;
  dive     — the depth loop on (the tail bend): depth_ref steps from the vehicle's default depth down by
             `depth_step` at t_dive and back at t_surface.
Without a vehicle given, each manoeuvre runs on its own vehicle (VEHICLES): the floating raybot_full swims
and turns; it cannot dive (3.6 % reserve buoyancy against ~1 N of disc lift at its speed,
docs/validation.md), so the dive runs on raybot_dive, the same ray trimmed near neutral (docs/raybot.md).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..controller import REFERENCE_NAMES
from ..spatial import quat_to_euler
from ..system import compile_system, default_references, pose_columns, simulate_system
from ..study.engine import Run, run_local
from ..vehicle import as_spec
from ..vehicle.overrides import read_document

MANEUVERS = ("straight", "turn", "dive")
METRICS = ("x_m", "y_m", "depth_m", "yaw_change_deg")
VEHICLES = {"straight": "raybot_full", "turn": "raybot_full", "dive": "raybot_dive"}
REF = {name: i for i, name in enumerate(REFERENCE_NAMES)}


def maneuver_spec(vehicle, name: str):
    """The vehicle (a spec, a shipped name or a path) of a manoeuvre; for the dive with its depth loop on."""
    spec = as_spec(vehicle)
    if name == "dive":
        c = spec.controller
        spec = dataclasses.replace(spec, controller=dataclasses.replace(
            c, depth=dataclasses.replace(c.depth, enabled=True)))
    return spec


def schedule(name: str, base: np.ndarray, duration: float, bias: float = 0.2, depth_step: float = 0.3):
    """references(t) of a manoeuvre, from the vehicle's default references `base`: the turn's bias step at
    0.3 duration; the dive's depth_ref = default + depth_step over [0.2, 0.6) duration."""
    def refs(t: float) -> np.ndarray:
        r = base.copy()
        if name == "turn" and t >= 0.3 * duration:
            r[REF["bias_ref"]] = bias
        if name == "dive" and 0.2 * duration <= t < 0.6 * duration:
            r[REF["depth_ref"]] = base[REF["depth_ref"]] + depth_step
        return r
    return refs


def maneuver(spec, name: str = "straight", duration: float = 15.0, step_size: float | None = None) -> tuple[dict, dict]:
    """One manoeuvre (a study run): where it ends (x, y, depth) and how far it turned (yaw change); and its
    trajectory (time, position, roll/pitch/yaw in degrees, joint coordinates and their names)."""
    if name not in MANEUVERS:
        raise ValueError(f"unknown manoeuvre '{name}' (known: {', '.join(MANEUVERS)})")
    model = compile_system(maneuver_spec(spec, name))
    out = simulate_system(model, duration, step_size, schedule(name, default_references(model), duration),
                          record_every=max(1, int(round(0.02 / (step_size or model.body.time_step)))))
    roll, pitch, yaw = quat_to_euler(out["q"][:, model.root])
    rpy = np.degrees(np.column_stack([roll, pitch, np.unwrap(yaw)]))
    end = out["r"][-1, model.root]
    metrics = dict(zip(METRICS, (float(end[0]), float(end[1]), float(-end[2]), float(rpy[-1, 2] - rpy[0, 2]))))
    return metrics, {"time": out["time"], "position": out["r"][:, model.root], "rpy": rpy, "eta": out["eta"],
                     "coordinates": np.array(model.body.coordinate_names), "r": out["r"], "q": out["q"],
                     "bodies": np.array(model.body.body_names)}


def run_maneuvers(vehicle=None, duration: float = 15.0, dt: float | None = None, names=MANEUVERS, jobs=None,
                  scheduler: str | None = None, progress: bool | None = None):
    """One run per manoeuvre, on `vehicle` or (None) on each manoeuvre's own vehicle, VEHICLES: a study on Dask.
    Returns (the trajectories of the manoeuvres that succeeded, (name, error) of each failed one)."""
    documents = {v: read_document(v) for v in {VEHICLES[n] if vehicle is None else vehicle for n in names}}
    runs = [Run(maneuver, documents[VEHICLES[n] if vehicle is None else vehicle],
                settings=dict(name=n, duration=duration, step_size=dt)) for n in names]
    result = run_local(runs, jobs, scheduler, "manoeuvres", keep_trajectories=True, show_progress=progress)
    return [{"name": n, "vehicle": str(VEHICLES[n] if vehicle is None else vehicle), **result.trajectories[run.run_id]}
            for n, run in zip(names, runs) if run.run_id in result.trajectories], result.failures(("name",))


def write_maneuvers(results, out_dir: Path) -> list[Path]:
    """Per manoeuvre: DIR/maneuver_<name>.csv (time; the root body's x, y, z and roll, pitch, yaw in degrees;
    every body's pose and the joint coordinates in `run`'s naming, system.pose_columns, which `raybot-fmu view` and
    `movie` read) and .png."""
    from ..plots import plot_maneuver

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for res in results:
        csv = out_dir / f"maneuver_{res['name']}.csv"
        root = np.column_stack([res["position"], res["rpy"]])
        columns = pose_columns(res["bodies"], res["coordinates"], res)
        columns = {"time": columns.pop("time"),
                   **dict(zip(("x", "y", "z", "roll_deg", "pitch_deg", "yaw_deg"), root.T)), **columns}
        np.savetxt(csv, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns),
                   comments="", fmt="%.6g")
        written += [csv, plot_maneuver(res, out_dir / f"maneuver_{res['name']}.png", Path(res["vehicle"]).stem)]
    return written
