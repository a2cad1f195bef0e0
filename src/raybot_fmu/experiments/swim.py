"""The main job: a steady swim of a vehicle through its SSP with our FMI master.

Builds (or takes from the cache) the vehicle's FMUs and .ssp, co-simulates with our Gauss-Seidel
master, and reports the mean speed, the tailbeat frequency, the tail-tip amplitude, the Strouhal
number St = f A / U over the second half of the run, and the real-time factor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..components import components_for, vehicle_file
from ..fmi.build import ensure_system
from ..fmi.master import simulate
from ..system import compile_system
from .tailbeat import measure


def trajectory(result, model) -> dict:
    """The master's columns dynamics.<body>.r[k], .q[k], <coordinate>.angle as the arrays of simulate_system."""
    bodies = model.body.body_names
    r = np.stack([np.column_stack([result[f"dynamics.{b}.r[{k}]"] for k in (1, 2, 3)]) for b in bodies], axis=1)
    q = np.stack([np.column_stack([result[f"dynamics.{b}.q[{k}]"] for k in (1, 2, 3, 4)]) for b in bodies], axis=1)
    eta = np.column_stack([result[f"dynamics.{c}.angle"] for c in model.body.coordinate_names])
    return {"time": result.time, "r": r, "q": q, "eta": eta}


def swim(vehicle: str, stop_time: float, step_size: float | None, out_dir: Path, progress=None,
         build: str | None = None, observe=None) -> dict:
    """Co-simulate the vehicle's SSP (FMUs of the `build`, default fmi.build.default_build()); write swim.csv and
    swim.png into out_dir; return the summary. `observe` is fmi.master.simulate's (the live viewer)."""
    from ..plots import plot_run

    path, spec = vehicle_file(vehicle)
    ssp = ensure_system(path, components_for(spec), build=build)
    result = simulate(ssp, stop_time, step_size, output_interval=0.01, progress=progress, observe=observe)
    out_dir.mkdir(parents=True, exist_ok=True)
    result.write_csv(out_dir / "swim.csv")
    model = compile_system(spec)
    out = trajectory(result, model)
    plot_run(out, model, out_dir / "swim.png")
    summary = measure(model, out, window=stop_time / 2)  # the tailbeat frequency measured from the tail
    summary.update(real_time_factor=result.real_time_factor, ssp=str(ssp), csv=str(out_dir / "swim.csv"),
                   png=str(out_dir / "swim.png"))
    return summary
