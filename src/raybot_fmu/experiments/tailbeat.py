"""Seed Fig. 10: tailbeat frequency vs achieved tail amplitude and vs cruising speed (monolithic runs).

Per frequency f, at a fixed commanded servo amplitude, the vehicle swims from rest until steady; over
the last `window` seconds we measure
  A  = peak-to-peak lateral excursion of the tail tip in the central body's frame [m],
  U  = mean horizontal speed of the central body (inertial displacement / time) [m/s],
  St = f A / U (Strouhal number, A peak-to-peak).
The speed loop of the controller is switched off so that f is what is commanded; heading and depth
loops stay as the vehicle file sets them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..spatial import quat_to_R
from ..controller import REFERENCE_NAMES
from ..system import compile_system, default_references, simulate_system
from ..study.engine import Run, run_local
from ..vehicle import as_spec
from ..vehicle.overrides import read_document
from .runner import write_rows

COLUMNS = ("frequency_hz", "tail_amplitude_m", "cruise_speed_m_s", "strouhal")


def tail_tip(spec) -> tuple[int, np.ndarray]:
    """(body index, point in its frame) of the tail tip: of all bodies' shapes, the rearmost point
    (smallest design-frame X) of the rear face, center - half_x e_x in the body frame."""
    best = None
    for i, body in enumerate(spec.bodies):
        if body.shape is None:
            continue
        point = np.array(body.shape.center, dtype=float) - np.array([body.shape.half_extents()[0], 0.0, 0.0])
        x = (body.position + quat_to_R(body.orientation) @ point)[0]
        if best is None or x < best[0]:
            best = (x, i, point)
    return (best[1], best[2]) if best else (len(spec.bodies) - 1, np.zeros(3))


def open_loop_spec(vehicle):
    """The vehicle (a spec, a shipped name or a path) with the controller's speed loop off (frequency and
    amplitude as commanded)."""
    spec = as_spec(vehicle)
    ctrl = spec.controller
    return dataclasses.replace(spec, controller=dataclasses.replace(
        ctrl, speed=dataclasses.replace(ctrl.speed, enabled=False)))


def swim(vehicle, frequency: float, amplitude: float, duration: float, dt: float | None = None,
         every: int = 10):
    """Simulate a steady swim at (f, A); returns the model and the sampled signals."""
    model = compile_system(open_loop_spec(vehicle))
    refs = default_references(model)  # the vehicle's heading and depth references, then f and A:
    refs[list(REFERENCE_NAMES).index("frequency_ref")] = frequency
    refs[list(REFERENCE_NAMES).index("amplitude_ref")] = amplitude
    return model, simulate_system(model, duration, dt, refs, record_every=every)


def beat_frequency(t: np.ndarray, signal: np.ndarray) -> float:
    """Mean frequency of a periodic signal from its upward crossings of its mean [Hz]."""
    s = signal - signal.mean()
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if len(up) < 2:
        return 0.0
    crossings = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    return float((len(crossings) - 1) / (crossings[-1] - crossings[0]))


def measure(model, out, window: float, frequency: float | None = None) -> dict:
    """A, U, St over the last `window` seconds of a swim (definitions in the module docstring);
    the tailbeat frequency is the commanded one, or measured from the tail tip when not given."""
    t = out["time"]
    keep = t >= t[-1] - window
    root = model.root
    tip_body, tip_point = tail_tip(model.spec)
    R_tip = quat_to_R(out["q"][keep, tip_body])
    tip = out["r"][keep, tip_body] + np.einsum("kij,j->ki", R_tip, tip_point)
    R_root = quat_to_R(out["q"][keep, root])
    lateral = np.einsum("kji,kj->ki", R_root, tip - out["r"][keep, root])[:, 1]
    amplitude = float(np.ptp(lateral))
    if frequency is None:
        frequency = beat_frequency(t[keep], lateral)
    travel = out["r"][keep, root][-1, :2] - out["r"][keep, root][0, :2]
    speed = float(np.linalg.norm(travel) / (t[keep][-1] - t[keep][0]))
    return {"frequency_hz": frequency, "tail_amplitude_m": amplitude, "cruise_speed_m_s": speed,
            "strouhal": frequency * amplitude / speed if speed > 0 else float("inf")}


def steady_swim(spec, frequency: float | None = None, amplitude: float | None = None, duration: float = 12.0,
                window: float = 4.0, step_size: float | None = None) -> tuple[dict, dict]:
    """One point of Fig. 10 (a study run): A, U, St of a steady swim at (f, A) (default: the controller's
    frequency and amplitude); and its trajectory (time, r, q, eta)."""
    c = spec.controller
    frequency = c.frequency if frequency is None else frequency
    model, out = swim(spec, frequency, c.amplitude if amplitude is None else amplitude, duration, step_size)
    if not np.all(np.isfinite(out["r"])):
        raise FloatingPointError(f"{spec.name}: the swim at {frequency} Hz diverged")
    return measure(model, out, window, frequency), {k: out[k] for k in ("time", "r", "q", "eta")}


def sweep_tailbeat(vehicle, frequencies, amplitude: float | None = None, duration: float = 12.0,
                   window: float = 4.0, dt: float | None = None, jobs: int | None = None,
                   scheduler: str | None = None, progress: bool | None = None) -> tuple[list[dict], list[tuple[str, str]]]:
    """One steady swim per frequency, a study on Dask (`jobs` local workers, or the `scheduler`'s cluster);
    amplitude default: the vehicle's commanded one. Returns (the rows of the swims that succeeded, (name, error) of
    each failed swim, named by its frequency)."""
    document = read_document(vehicle)
    runs = [Run(steady_swim, document, settings=dict(frequency=float(f), amplitude=amplitude, duration=duration,
                                                     window=window, step_size=dt)) for f in frequencies]
    result = run_local(runs, jobs, scheduler, "tailbeat sweep", show_progress=progress)
    return [{c: row[c] for c in COLUMNS} for row in result.succeeded], result.failures(("frequency",))


def write_sweep(rows: list[dict], out_dir: Path, vehicle: str, missing=()) -> tuple[Path, Path]:
    """DIR/tailbeat_sweep.csv and DIR/tailbeat_sweep.png (the two panels of Fig. 10; the `missing` points named)."""
    from ..plots import plot_tailbeat_sweep

    csv = out_dir / "tailbeat_sweep.csv"
    return csv, plot_tailbeat_sweep(write_rows(rows, COLUMNS, csv), out_dir / "tailbeat_sweep.png", vehicle, missing)
