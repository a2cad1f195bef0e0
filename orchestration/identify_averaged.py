"""Fit the reduced averaged model (control/reduced.py) of a vehicle from the monolithic simulator.

Usage: python orchestration/identify_averaged.py [VEHICLE] [--dt 0.005] [--duration 25]
Runs a small grid in parallel (surge: f x A at zero bias from the vehicle file's initial state, rest on
raybot_tail/full; yaw: bias steps applied at cruise, at three cruising speeds; depth, for a vehicle with a
depth loop: open-loop bend steps around the trim bend at the same cruises), fits the coefficients
(control/identify.py: linear least squares for the surge law, output error on the heading trajectories for
the yaw law and on the pitch and depth trajectories for the depth law), re-simulates the fitted model
against every averaged run, and writes src/raybot_fmu/control/data/<vehicle>.json with the
coefficients, the equation residuals and the trajectory errors. The grid's amplitude is the vehicle
file's [controller] amplitude (0.3 rad on raybot_tail/full, 0.5 on raybot_dive), each with its surge grid.
While the surge and yaw runs swim, an enabled depth loop holds the start depth (the vehicle file's gains).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from raybot_fmu.cil.metrics import rise_time
from raybot_fmu.control import identify, reduced
from raybot_fmu.study.engine import run_points
from raybot_fmu.vehicle import load_vehicle

# (f [Hz], A [rad]), b = 0, by the vehicle's amplitude A_v. At A_v = 0.3: f A <= 0.3 Hz rad. With the caudal fin's
# reactive thrust and its strip-theory added mass the passive caudal segment swung against the tail root above ~1 Hz
# and the speed stopped rising with f (0.309, 0.321, 0.321 m/s at A = 0.3, 1, 1.25, 1.5 Hz; measured 2026-12-17),
# which u_dot = a (f A)^2 - d u|u| cannot follow (surge R^2 0.27 on the older grid up to f A = 0.45), so the fit and
# the designs stay on the rising branch. With the fin's 3-D added mass the speed rises to 3 Hz but bends over
# (0.297, 0.315, 0.328 m/s at 1, 1.5, 2 Hz: far from (f A)^2); the grid is kept. At A_v = 0.5 (raybot_dive):
# f A <= 0.75, below the servo's no-load 2 pi f A <= 5.24 rad/s, and A <= 0.5: at A = 0.6 the run diverges at
# dt = 5 ms ((1.0, 0.6) within 2.4 s, (1.25, 0.6) later; measured with the quasi-steady model).
SURGE = {0.3: [(0.5, 0.3), (0.75, 0.3), (1.0, 0.3), (0.75, 0.2), (0.5, 0.45)],
         0.5: [(1.0, 0.5), (1.25, 0.5), (1.5, 0.5), (2.0, 1 / 3), (1.5, 0.4)]}
# yaw: each run starts cruising at f (A = A_v, zero bias) at the speed the surge run of that f reached
# from rest, the bias steps to b at BIAS_TIME and the heading is followed for the rest of the run (the yaw
# fit takes the measured u(t) as an input, so the speed need not be exactly steady)
CRUISE = {0.3: (0.5, 0.75, 1.0), 0.5: (1.0, 1.25, 1.5)}  # f [Hz] by A_v, each one of the SURGE points at A = A_v
BIASES = (-0.3, -0.15, 0.15, 0.3)  # rad
BIAS_TIME = 6.0  # s
YAW_DURATION = 22.0  # s
# depth (vehicles with a depth loop): at each surge point whose depth loop held the start depth (its trim bend, the mean
# bend over the last TRIM_WINDOW s, inside 0.9 fin_limit; at 1 Hz / 0.5 rad raybot_dive's bend saturates and the ray
# slows to 0.13 m/s), a run starts cruising at that (f, A) and speed at DEPTH_START, level, its bend starting at and
# held at the trim bend plus one of BENDS (open loop; a bend starting at zero instead snaps to the trim at t = 0 and
# pitches the ray by 0.5-1 rad: measured). +-0.06 rad moves the ray by about 0.2 m in 10 s at 0.3 m/s (measured), so
# the start is deep enough to stay clear of the surface
BENDS = (-0.06, -0.03, 0.03, 0.06)  # rad, + nose down, from the trim bend the run starts in
DEPTH_START = 1.0  # m
DEPTH_DURATION = 10.0  # s
TRIM_WINDOW = 5.0  # s


def _run(point):
    vehicle, f, A, b, duration, dt, speed, bias_time, bend, depth = point
    return identify.open_loop_run(vehicle, f, A, b, duration, dt, initial_speed=speed, bias_time=bias_time,
                                  bend=bend, initial_depth=depth)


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
    amplitude = spec.controller.amplitude
    if amplitude not in SURGE:
        parser.error(f"{args.vehicle}: no surge grid for its [controller] amplitude {amplitude} rad (known: "
                     f"{', '.join(map(str, SURGE))})")
    surge_grid, cruise_f = SURGE[amplitude], CRUISE[amplitude]
    points = [(args.vehicle, f, A, 0.0, args.duration, args.dt, 0.0, 0.0, None, None) for f, A in surge_grid]
    runs = run_points(_run, points, label="surge runs")
    averaged = [identify.averaged_rates(run, p[1]) for run, p in zip(runs, points)]
    surge, surge_fit = identify.fit_surge([(p[1], p[2], a) for p, a in zip(points, averaged)])
    cruise = {f: a for (f, A), a in zip(surge_grid, averaged) if A == amplitude}
    reached = {f: float(a["u"][-1]) for f, a in cruise.items()}
    yaw_points = [(args.vehicle, f, amplitude, b, YAW_DURATION, args.dt, reached[f], BIAS_TIME, None, None)
                  for f in cruise_f for b in BIASES]
    depth_loop = spec.controller.depth.enabled
    trim = {(f, A): float(a["beta"][a["t"] >= a["t"][-1] - TRIM_WINDOW].mean()) for (f, A), a in zip(surge_grid, averaged)}
    held = [(f, A, a) for (f, A), a in zip(surge_grid, averaged)
            if abs(trim[f, A]) < 0.9 * spec.controller.depth.fin_limit] if depth_loop else []
    depth_points = [(args.vehicle, f, A, 0.0, DEPTH_DURATION, args.dt, float(a["u"][-1]), 0.0, trim[f, A] + d,
                     DEPTH_START) for f, A, a in held for d in BENDS]
    runs = run_points(_run, yaw_points + depth_points, label="yaw runs (bias steps at cruise) and depth runs")
    averaged += [identify.averaged_rates(run, p[1]) for run, p in zip(runs, yaw_points + depth_points)]
    depth_runs = averaged[len(surge_grid) + len(yaw_points):]
    averaged = averaged[:len(surge_grid) + len(yaw_points)]
    points += yaw_points
    # the yaw law from 2 s before the step on (the cruise start's own settling excluded)
    yaw_runs = [{k: v[a["t"] >= BIAS_TIME - 2.0] for k, v in a.items()} for a in averaged[len(surge_grid):]]
    yaw, yaw_fit = identify.fit_yaw(yaw_runs, tau_min=0.5 / max(cruise_f))
    depth, depth_fit = identify.fit_depth(depth_runs) if depth_loop else ({}, None)
    servo = spec.actuator.servo
    tip = max(f * A for f, A in surge_grid)
    model = reduced.AveragedModel(args.vehicle, amplitude, **surge, **yaw, max_tip_rate=tip,
                                  max_frequency=min(servo.no_load_speed / (2 * math.pi * amplitude), tip / amplitude),
                                  max_bias=servo.travel - amplitude, **depth)
    trajectories = []
    for p, a in zip(points, averaged[:len(surge_grid)] + yaw_runs):
        _, f, A, b, _, _, speed, _, _, _ = p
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
    depth_trajectories = []
    for p, a in zip(depth_points, depth_runs):
        _, f, A, _, _, _, speed, _, bend, _ = p
        x = identify.depth_trajectory(depth, a)
        depth_trajectories.append({"f": f, "A": A, "bend": bend, "trim_bend": trim[f, A], "initial_speed": speed,
                                   "u_mean": float(a["u"].mean()),
                                   "theta_range": [float(a["theta"].min()), float(a["theta"].max())],
                                   "depth_end": float(a["depth"][-1]), "depth_model_end": float(x[2, -1]),
                                   "theta_rms_error": float(np.sqrt(np.mean((x[1] - a["theta"]) ** 2))),
                                   "depth_rms_error": float(np.sqrt(np.mean((x[2] - a["depth"]) ** 2)))})
    fit = {"surge_equation": surge_fit, "yaw_equation": yaw_fit, "runs": trajectories,
           "grid": {"dt": args.dt, "duration": args.duration, "surge": surge_grid,
                    "yaw": {"cruise": cruise_f, "biases": BIASES, "bias_time": BIAS_TIME, "duration": YAW_DURATION}}}
    if depth_loop:
        fit |= {"depth_equation": depth_fit, "depth_runs": depth_trajectories}
        fit["grid"]["depth"] = {"trim_bend": [[f, A, b] for (f, A), b in trim.items()], "bends": BENDS,
                                "start_depth": DEPTH_START, "duration": DEPTH_DURATION}
    path = reduced.save_model(model, fit, reduced.model_path(args.vehicle))
    print(model)
    for t in trajectories + depth_trajectories:
        print(t)
    print(f"surge fit {surge_fit}\nyaw fit {yaw_fit}\ndepth fit {depth_fit}\nwrote {path}")


if __name__ == "__main__":
    main()
