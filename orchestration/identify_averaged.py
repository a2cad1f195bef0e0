"""Fit the reduced averaged model (control/reduced.py) of a vehicle from the monolithic simulator.

Usage: python orchestration/identify_averaged.py [VEHICLE] [--dt 0.005] [--duration 25]
Runs a small grid in parallel (surge: f x A at zero bias from rest; yaw: bias steps applied at cruise,
at three cruising speeds), fits the coefficients (control/identify.py: linear least squares for the
surge law, output error on the heading trajectories for the yaw law), re-simulates the fitted model
against every averaged run, and writes src/raybot_fmu/control/data/<vehicle>.json with the
coefficients, the equation residuals and the trajectory errors.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from raybot_fmu.cil.metrics import rise_time
from raybot_fmu.control import identify, reduced
from raybot_fmu.experiments.runner import run_points
from raybot_fmu.vehicle import load_vehicle

AMPLITUDE = 0.3  # rad, the shipped RayBots' tailbeat amplitude
# f A <= 0.45 Hz rad: beyond it the loaded servo stops following (f = 2, 2.5 Hz at A = 0.3 reach the
# same 0.21 m/s as 1.5 Hz; measured), so the fit and the designs stay below it
SURGE = [(1.0, 0.3), (1.25, 0.3), (1.5, 0.3), (2.0, 0.2), (1.0, 0.45)]  # (f [Hz], A [rad]), b = 0
# yaw: each run starts cruising at f (A = AMPLITUDE, zero bias) at the speed the surge run of that f reached
# from rest, the bias steps to b at BIAS_TIME and the heading is followed for the rest of the run (the yaw
# fit takes the measured u(t) as an input, so the speed need not be exactly steady)
CRUISE = (1.0, 1.25, 1.5)  # f [Hz], each one of the SURGE points at A = AMPLITUDE
BIASES = (-0.3, -0.15, 0.15, 0.3)  # rad
BIAS_TIME = 6.0  # s
YAW_DURATION = 22.0  # s


def _run(point):
    vehicle, f, A, b, duration, dt, speed, bias_time = point
    return identify.open_loop_run(vehicle, f, A, b, duration, dt, initial_speed=speed, bias_time=bias_time)


def open_loop_rise(run: dict) -> float:
    """10-90 % rise time [s] of the averaged heading after the bias step, to its mean over the last 2 s
    (the vehicle's open-loop heading capability at that speed and bias; cil/metrics.py's definition)."""
    t, psi = run["t"], run["psi"]
    final = float(psi[t >= t[-1] - 2.0].mean())
    return rise_time(t, psi, float(np.interp(BIAS_TIME, t, psi)), final, BIAS_TIME)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("vehicle", nargs="?", default="raybot_tail")
    parser.add_argument("--dt", type=float, default=5e-3)
    parser.add_argument("--duration", type=float, default=25.0, help="surge runs (from rest) [s]")
    args = parser.parse_args()
    spec = load_vehicle(args.vehicle)
    points = [(args.vehicle, f, A, 0.0, args.duration, args.dt, 0.0, 0.0) for f, A in SURGE]
    runs = run_points(_run, points, label="surge runs (from rest)")
    averaged = [identify.averaged_rates(run, p[1]) for run, p in zip(runs, points)]
    surge, surge_fit = identify.fit_surge([(p[1], p[2], a) for p, a in zip(points, averaged)])
    reached = {f: float(a["u"][-1]) for (f, A), a in zip(SURGE, averaged) if A == AMPLITUDE}
    yaw_points = [(args.vehicle, f, AMPLITUDE, b, YAW_DURATION, args.dt, reached[f], BIAS_TIME)
                  for f in CRUISE for b in BIASES]
    runs = run_points(_run, yaw_points, label="yaw runs (bias steps at cruise)")
    averaged += [identify.averaged_rates(run, p[1]) for run, p in zip(runs, yaw_points)]
    points += yaw_points
    # the yaw law from 2 s before the step on (the cruise start's own settling excluded)
    yaw_runs = [{k: v[a["t"] >= BIAS_TIME - 2.0] for k, v in a.items()} for a in averaged[len(SURGE):]]
    yaw, yaw_fit = identify.fit_yaw(yaw_runs, tau_min=0.5 / max(CRUISE))
    servo = spec.actuator.servo
    tip = max(f * A for f, A in SURGE)
    model = reduced.AveragedModel(args.vehicle, AMPLITUDE, **surge, **yaw, max_tip_rate=tip,
                                  max_frequency=min(servo.no_load_speed / (2 * math.pi * AMPLITUDE), tip / AMPLITUDE),
                                  max_bias=servo.travel - AMPLITUDE)
    trajectories = []
    for p, a in zip(points, averaged[:len(SURGE)] + yaw_runs):
        _, f, A, b, _, _, speed, _ = p
        dt = float(a["t"][1] - a["t"][0])
        m = reduced.AveragedModel(**{**model.__dict__, "amplitude": A})
        inputs = np.column_stack([np.full(a["t"].size - 1, f), a["b"][:-1]])
        x = reduced.simulate(m, [a["u"][0], a["r"][0], a["psi"][0]], inputs, dt)
        trajectories.append({"f": f, "A": A, "b": b, "initial_speed": speed, "u_end": float(a["u"][-1]),
                             "r_end": float(a["r"][-1]),
                             "u_rms_error": float(np.sqrt(np.mean((x[:, 0] - a["u"]) ** 2))),
                             "r_rms_error": float(np.sqrt(np.mean((x[:, 1] - a["r"]) ** 2))),
                             "psi_end": float(a["psi"][-1]), "psi_model_end": float(x[-1, 2]),
                             "psi_rms_error": float(np.sqrt(np.mean((x[:, 2] - a["psi"]) ** 2))),
                             "open_loop_rise_time": open_loop_rise(a) if b else None})
    fit = {"surge_equation": surge_fit, "yaw_equation": yaw_fit, "runs": trajectories,
           "grid": {"dt": args.dt, "duration": args.duration, "surge": SURGE,
                    "yaw": {"cruise": CRUISE, "biases": BIASES, "bias_time": BIAS_TIME, "duration": YAW_DURATION}}}
    path = reduced.save_model(model, fit, reduced.model_path(args.vehicle))
    print(model)
    for t in trajectories:
        print(t)
    print(f"surge fit {surge_fit}\nyaw fit {yaw_fit}\nwrote {path}")


if __name__ == "__main__":
    main()
