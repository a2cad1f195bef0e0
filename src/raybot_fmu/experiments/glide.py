"""Seed Fig. 5: passive glides of a negatively buoyant (ballasted) ray, glide angle vs speed.

A point ballast of mass m_b is added to the central (root) body at x_b (body frame; `with_payloads`, as a
vehicle file's [[payload]]); the tail is still (tailbeat amplitude 0). Moving the ballast changes the
trim, hence the attack angle of the disc and the glide. From rest at depth the vehicle settles into a
steady glide; over the last `window` seconds we measure the glide angle gamma = atan2(-w_z, |w_xy|) of the
central body's inertial velocity (positive = descending) and the speed along the path |v|. A glide is
`steady` when the path speed's linear trend over the window changes it by less than STEADY_TOLERANCE: a
trim too nose-heavy for the disc's centre of pressure to balance does not glide, it keeps pitching over
and speeding up. A steady run is a *glide* only with the disc `level` (mean |pitch| < LEVEL_PITCH_DEG), as the
seed's rays glide; steady with the nose far down it is a dive, with the nose far up a nose-up fall (`regime`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..controller import REFERENCE_NAMES
from ..spatial import quat_to_R
from ..system import compile_system, default_references, simulate_system
from ..study.engine import Run, run_local
from ..vehicle import PayloadSpec, with_payloads
from ..vehicle.overrides import read_document
from .runner import write_rows

COLUMNS = ("ballast_x_m", "glide_angle_deg", "glide_speed_m_s", "pitch_deg", "steady", "level")
STEADY_TOLERANCE = 0.05  # relative change of the path speed over the window
LEVEL_PITCH_DEG = 10.0  # |mean pitch| of a level disc


def regime(row) -> str:
    """'glide' (steady, disc level), 'dive' (steady, nose down), 'nose-up fall' (steady, nose up) or 'not steady'."""
    if not row["steady"]:
        return "not steady"
    if row["level"]:
        return "glide"
    return "dive" if row["pitch_deg"] > 0 else "nose-up fall"


def glide(spec, ballast_x: float = 0.0, ballast_mass: float = 0.6, depth: float = 3.0, duration: float = 10.0,
          window: float = 3.0, step_size: float | None = None) -> tuple[dict, dict]:
    """One passive glide (a study run) with the ballast at x = ballast_x on the root body, from rest at `depth`:
    its glide angle, path speed, pitch and steadiness (module docstring); and its trajectory (time, r, q, nu)."""
    spec = with_payloads(spec, [PayloadSpec("ballast", ballast_mass, np.array([ballast_x, 0.0, 0.0]))])
    spec = dataclasses.replace(spec, initial=dataclasses.replace(spec.initial, position=np.array([0.0, 0.0, -depth])))
    model = compile_system(spec)
    refs = default_references(model)
    if model.controller:
        refs[list(REFERENCE_NAMES).index("amplitude_ref")] = 0.0  # the tail is held straight
    out = simulate_system(model, duration, step_size, refs, record_every=10)
    t = out["time"]
    keep = t >= t[-1] - window
    R = quat_to_R(out["q"][keep, model.root])
    v_path = np.einsum("kij,kj->ki", R, out["nu"][keep, model.root, :3])
    v_inertial, speed = v_path.mean(axis=0), np.linalg.norm(v_path, axis=1)
    trend = np.polyfit(t[keep], speed, 1)[0] * window
    pitch = -np.degrees(np.arcsin(np.clip(R[:, 2, 0], -1, 1))).mean()
    if not np.all(np.isfinite(out["r"])):
        raise FloatingPointError(f"{spec.name}: the glide with ballast at x = {ballast_x} m diverged")
    metrics = {"ballast_x_m": ballast_x, "glide_angle_deg": float(np.degrees(np.arctan2(
                   -v_inertial[2], np.linalg.norm(v_inertial[:2])))),
               "glide_speed_m_s": float(np.linalg.norm(v_inertial)), "pitch_deg": float(pitch),
               "steady": int(abs(trend) < STEADY_TOLERANCE * speed.mean()), "level": int(abs(pitch) < LEVEL_PITCH_DEG)}
    return metrics, {k: out[k] for k in ("time", "r", "q", "nu")}


def sweep_glide(vehicle, positions, ballast_mass: float = 0.6, depth: float = 3.0, duration: float = 10.0,
                window: float = 3.0, dt: float | None = None, jobs: int | None = None,
                scheduler: str | None = None, progress: bool | None = None) -> tuple[list[dict], list[tuple[str, str]]]:
    """One passive glide per ballast position, a study on Dask (`jobs` local workers, or the `scheduler`'s).
    Returns (the rows of the glides that succeeded, (name, error) of each failed
    glide, named by its ballast position)."""
    document = read_document(vehicle)
    runs = [Run(glide, document, settings=dict(ballast_x=float(x), ballast_mass=ballast_mass, depth=depth,
                                               duration=duration, window=window, step_size=dt)) for x in positions]
    result = run_local(runs, jobs, scheduler, "glide sweep", show_progress=progress)
    return [{c: row[c] for c in COLUMNS} for row in result.succeeded], result.failures(("ballast_x",))


def write_glide(rows: list[dict], out_dir: Path, vehicle: str, missing=()) -> tuple[Path, Path]:
    """DIR/glide.csv and DIR/glide.png (speed along the path vs glide angle, seed Fig. 5C, marked by regime; the
    `missing` points named)."""
    from ..plots import plot_glide

    csv = out_dir / "glide.csv"
    table = write_rows(rows, COLUMNS, csv)
    return csv, plot_glide(table[:, :3], [regime(r) for r in rows], out_dir / "glide.png", vehicle, missing)
