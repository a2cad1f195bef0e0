"""The main job: a steady swim of a vehicle through its SSP with our FMI master.

Builds (or takes from the cache) the vehicle's FMUs and .ssp, co-simulates with our Gauss-Seidel
master, and reports the mean speed, the tailbeat frequency, the tail-tip amplitude, the Strouhal
number St = f A / U over the second half of the run, and the real-time factor. `cosim_swim` is the
same swim as a study run: the .ssp travels as bytes, a user parameter set (.ssv) sets its FMUs' parameters.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..components import components_for, vehicle_file
from ..fmi.build import ensure_system
from ..fmi.master import simulate
from ..fmi.ssp import parameter_set_xml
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
    summary, out, model = _measured(result, spec, stop_time)
    plot_run(out, model, out_dir / "swim.png")
    summary.update(real_time_factor=result.real_time_factor, ssp=str(ssp), csv=str(out_dir / "swim.csv"),
                   png=str(out_dir / "swim.png"))
    return summary


def _measured(result, spec, stop_time: float) -> tuple[dict, dict, object]:
    """(A, U, St and the tailbeat frequency measured from the tail over the last half, the trajectory, the model)
    of a co-simulated swim."""
    model = compile_system(spec)
    out = trajectory(result, model)
    return measure(model, out, window=stop_time / 2), out, model


def cosim_swim(spec, plant: bytes, parameters: dict[str, float], duration: float = 10.0,
               step_size: float | None = None) -> tuple[dict, dict]:
    """One co-simulated swim (a study run): the .ssp `plant` (its bytes) run by our master for `duration` s at the
    communication step `step_size` (default the .ssp's), with `parameters` ({'element.variable': value}) as a user
    .ssv applied after the .ssp's own; A, U, St and f over the last half (as `swim`) and the trajectory."""
    with tempfile.TemporaryDirectory(prefix="raybot_cosim_") as tmp:
        ssp, ssv = Path(tmp) / "plant.ssp", Path(tmp) / "study.ssv"
        ssp.write_bytes(plant)
        ssv.write_bytes(parameter_set_xml("study", [(name, value, None) for name, value in parameters.items()]))
        result = simulate(ssp, duration, step_size, parameters=ssv, output_interval=0.01)
    metrics, out, _ = _measured(result, spec, duration)
    if not np.all(np.isfinite(out["r"])):
        raise FloatingPointError(f"{spec.name}: the co-simulated swim diverged")
    return metrics, out
