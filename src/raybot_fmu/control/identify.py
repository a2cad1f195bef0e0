"""Identification of the reduced averaged model from the monolithic simulator (no FMI).

The vehicle's own tailbeat controller runs open loop (heading and speed loops off) with constant frequency f and
amplitude A and a bias b that may step once; the root body's forward speed u, yaw rate r, heading psi
and the bias are averaged over one tailbeat period (a moving average of width 1/f removes the beat).

  surge  u_dot = a (f A)^2 - d u|u|       from runs started at rest, zero bias: linear least squares
                                           on the differentiated averaged u -> (a, d)
  yaw    r_dot = (u (k_b (b - b_0) - k_psi psi) - r) / tau_r
         from bias steps applied at cruise (the run starts at its cruising speed, the step comes
         after the speed has settled): output-error least squares, the yaw equations integrated
         (RK4) with the measured averaged u(t), b(t) and the fitted heading trajectories matched
         to the measured ones -> (k_b, b_0, k_psi, tau_r).
  depth  q_dot = k_beta u^2 (beta - beta_0) + m_0 - k_theta theta - c_q q,  depth_dot = u sin(theta - theta_0) + w_0
         (vehicles with a depth loop) from open-loop bend steps around the trim bend at cruise: output error
         on the pitch and depth trajectories under the measured u(t), beta(t) -> DEPTH_KEYS.
The yaw law is fitted on trajectories, not on the differentiated yaw rate: the beat residue of the
averaged r_dot is as large as its signal (equation-error R^2 ~ 0, measured), the heading is not.
psi is the heading relative to the start (the course, which the disc's lift along its normal cannot
turn: a biased beat sets a heading offset, a crab angle, not a steady turn; measured).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares as nonlinear_least_squares

from ..controller import REFERENCE_NAMES
from ..spatial import quat_to_euler
from ..system import compile_system, default_references, simulate_system
from ..vehicle import load_vehicle
from . import reduced

REF = {name: i for i, name in enumerate(REFERENCE_NAMES)}


def open_loop_run(vehicle: str, frequency: float, amplitude: float, bias: float, duration: float,
                  dt: float, initial_speed: float = 0.0, bias_time: float = 0.0,
                  bend: float | None = None, initial_depth: float | None = None) -> dict[str, np.ndarray]:
    """Monolithic run, heading and speed loops off, constant (f, A), bias 0 before `bias_time` and `bias` from
    it on, the root body starting at forward speed `initial_speed` (body x; 0: the vehicle file's) and at
    `initial_depth` [m] (None: the vehicle file's). The depth loop stays as the vehicle file has it (an enabled
    one holds the start depth), unless `bend` is given: then every depth-loop joint starts at and is commanded
    s_j bend (its sign s_j; bend > 0 pitches nose down) from t = 0 on, open loop (a bend step from the trim bend,
    if the run starts in that trim). Returns time, u [m/s] (body x), r [rad/s] (yaw rate), psi [rad] (yaw),
    b [rad] (the bias reference), theta [rad] (pitch, + nose down), depth [m] (-z) and beta [rad] (the depth
    joints' mean s_j eta_j: the actual bend; 0 without a depth loop)."""
    spec = load_vehicle(vehicle)
    c = spec.controller
    if bend is not None and not c.depth.enabled:
        raise ValueError(f"vehicle '{vehicle}' has no enabled [controller.depth]: no joints to bend")
    off = dict(heading=dataclasses.replace(c.heading, enabled=False), speed=dataclasses.replace(c.speed, enabled=False))
    velocity = np.array(spec.initial.velocity, dtype=float)
    if initial_speed:
        velocity[0] = initial_speed
    position = np.array(spec.initial.position, dtype=float)
    if initial_depth is not None:
        position[2] = -initial_depth
    joints = spec.joints
    if bend is not None:
        start = {name: sign * bend for name, sign in zip(c.depth.joints, c.depth.signs)}
        joints = tuple(dataclasses.replace(j, initial=tuple(start.get(n, (j.initial or (0.0,) * j.dofs)[k])
                                                            for k, n in enumerate(j.coordinate_names)))
                       for j in spec.joints)
    spec = dataclasses.replace(spec, controller=dataclasses.replace(c, **off), joints=joints,
                               initial=dataclasses.replace(spec.initial, velocity=velocity, position=position))
    model = compile_system(spec)
    refs = default_references(model).copy()
    refs[[REF["frequency_ref"], REF["amplitude_ref"], REF["bias_ref"]]] = frequency, amplitude, 0.0
    stepped = refs.copy()
    stepped[REF["bias_ref"]] = bias
    signs = np.asarray(c.depth.signs if c.depth.enabled else (), dtype=float)
    held = None if bend is None else (lambda t: signs * bend)
    out = simulate_system(model, duration, dt, references=lambda t: stepped if t >= bias_time - 1e-12 else refs,
                          joint_commands=held)
    q, w = out["q"][:, model.root], out["nu"][:, model.root, 3:]
    roll, pitch, yaw = quat_to_euler(q)
    r = (w[:, 1] * np.sin(roll) + w[:, 2] * np.cos(roll)) / np.cos(pitch)
    beta = (out["eta"][:, model.commanded] * signs).mean(axis=1) if signs.size else np.zeros(out["time"].size)
    return {"time": out["time"], "u": out["nu"][:, model.root, 0], "r": r, "psi": np.unwrap(yaw),
            "b": np.where(out["time"] >= bias_time - 1e-12, bias, 0.0), "theta": pitch,
            "depth": -out["r"][:, model.root, 2], "beta": beta}


def beat_average(t: np.ndarray, x: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving average of x over one period (uniform samples); returns the valid (t, x_bar)."""
    n = max(1, int(round(period / (t[1] - t[0]))))
    kernel = np.ones(n) / n
    xs = np.convolve(x, kernel, mode="valid")
    ts = np.convolve(t, kernel, mode="valid")
    return ts, xs


def averaged_rates(run: dict, frequency: float, skip_beats: float = 1.0) -> dict[str, np.ndarray]:
    """Beat-averaged signals of an open_loop_run (u, r, psi, b, and theta, depth, beta where recorded) and the
    rates of u and r, after `skip_beats` tailbeats of start-up."""
    period = 1.0 / frequency
    t, u = beat_average(run["time"], run["u"], period)
    avg = {key: beat_average(run["time"], run[key], period)[1]
           for key in ("r", "psi", "b", "theta", "depth", "beta") if key in run}
    keep = t > skip_beats * period
    return {"t": t[keep], "u": u[keep], **{key: x[keep] for key, x in avg.items()},
            "u_dot": np.gradient(u, t)[keep], "r_dot": np.gradient(avg["r"], t)[keep]}


def least_squares(columns: list[np.ndarray], target: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    """theta minimizing |X theta - y|; residual RMS and R^2 of the fit."""
    X = np.column_stack(columns)
    theta, *_ = np.linalg.lstsq(X, target, rcond=None)
    residual = target - X @ theta
    total = float(np.sum((target - target.mean()) ** 2))
    return theta, {"rms": float(np.sqrt(np.mean(residual ** 2))),
                   "r2": 1.0 - float(np.sum(residual ** 2)) / total if total > 0 else math.nan,
                   "samples": int(target.size)}


def fit_surge(points: list[tuple[float, float, dict]]) -> tuple[dict[str, float], dict[str, float]]:
    """(a, d) of u_dot = a (f A)^2 - d u|u| from [(f, A, averaged_rates)]."""
    fa2 = np.concatenate([np.full(p["u"].size, (f * A) ** 2) for f, A, p in points])
    u = np.concatenate([p["u"] for _, _, p in points])
    u_dot = np.concatenate([p["u_dot"] for _, _, p in points])
    (a, d), stats = least_squares([fa2, -u * np.abs(u)], u_dot)
    return {"thrust_gain": float(a), "drag_coefficient": float(d)}, stats


YAW_KEYS = ("yaw_gain", "bias_offset", "heading_stiffness", "yaw_time_constant")


def yaw_rate_equation(theta, u, b, psi, r):
    """r_dot = (u (k_b (b - b_0) - k_psi psi) - r) / tau_r, theta = (k_b, b_0, k_psi, tau_r) (reduced.py)."""
    k_b, b_0, k_psi, tau_r = theta
    return (u * (k_b * (b - b_0) - k_psi * psi) - r) / tau_r


def simulate_yaw(theta, t, u, b, r0, psi0) -> np.ndarray:
    """psi (runs, samples) of the yaw law under measured u, b (runs, samples), held over each sample (RK4)."""
    rates = lambda y, k: np.array([yaw_rate_equation(theta, u[:, k], b[:, k], y[1], y[0]), y[0]])
    return reduced.integrate(rates, [r0, psi0], t)[1]


def fit_yaw(runs: list[dict], tau_min: float) -> tuple[dict[str, float], dict[str, float]]:
    """(k_b, b_0, k_psi, tau_r) of the yaw law by output error from averaged runs (t, u, b, r, psi, r_dot,
    uniform and equal sampling; cut to the shortest): minimizes sum |psi_model - psi|^2, tau_r >= tau_min
    (the beat average cannot resolve a faster lag). Returns the coefficients and the fit statistics: heading
    trajectory RMS and R^2, and the R^2 of the yaw-rate equation on the differentiated data."""
    n = min(run["t"].size for run in runs)
    t = runs[0]["t"][:n] - runs[0]["t"][0]
    u, b, psi, r = (np.array([run[key][:n] for run in runs]) for key in ("u", "b", "psi", "r"))
    residual = lambda theta: (simulate_yaw(theta, t, u, b, r[:, 0], psi[:, 0]) - psi).ravel()
    fit = nonlinear_least_squares(residual, [1.0, 0.0, 1.0, max(tau_min, 0.5)],
                                  bounds=([-np.inf, -0.5, 0.0, tau_min], [np.inf, 0.5, np.inf, np.inf]))
    error = residual(fit.x)
    r_dot = np.array([run["r_dot"][:n] for run in runs])
    equation = r_dot - yaw_rate_equation(fit.x, u, b, psi, r)
    r2 = lambda e, y: 1.0 - float(np.sum(e ** 2) / np.sum((y - y.mean()) ** 2))
    return dict(zip(YAW_KEYS, map(float, fit.x))), {
        "psi_rms": float(np.sqrt(np.mean(error ** 2))), "psi_r2": r2(error, psi),
        "equation_rms": float(np.sqrt(np.mean(equation ** 2))), "equation_r2": r2(equation, r_dot),
        "samples": int(psi.size), "tau_at_bound": bool(fit.x[3] <= tau_min * (1 + 1e-6))}


DEPTH_KEYS = ("pitch_gain", "bend_offset", "pitch_moment", "pitch_stiffness", "pitch_damping", "glide_offset",
              "heave_rate")


def depth_rates(coef, u, beta, x):
    """(q_dot, theta_dot, depth_dot) of the pitch/depth law (reduced.py), x = (q, theta, depth), coef = DEPTH_KEYS:
    q_dot = k_beta u^2 (beta - beta_0) + m_0 - k_theta theta - c_q q, theta_dot = q,
    depth_dot = u sin(theta - theta_0) + w_0 (theta + nose down, depth = -z, beta + nose down)."""
    k_beta, beta_0, m_0, k_theta, c_q, theta_0, w_0 = coef
    q, theta = x[0], x[1]
    return np.array([k_beta * u * u * (beta - beta_0) + m_0 - k_theta * theta - c_q * q, q,
                     u * np.sin(theta - theta_0) + w_0])


def simulate_depth(coef, t, u, beta, x0) -> np.ndarray:
    """(q, theta, depth) (3, runs, samples) of the depth law under measured u, beta (runs, samples) from x0 (RK4)."""
    return reduced.integrate(lambda x, k: depth_rates(coef, u[:, k], beta[:, k], x), x0, t)


def depth_trajectory(coefficients: dict[str, float], run: dict) -> np.ndarray:
    """(q, theta, depth) (3, samples) of the depth law re-simulated against one averaged run, from its start."""
    q0 = np.gradient(run["theta"], run["t"])[0]
    x = simulate_depth([coefficients[k] for k in DEPTH_KEYS], run["t"], run["u"][None], run["beta"][None],
                       [[q0], [run["theta"][0]], [run["depth"][0]]])
    return x[:, 0]


def fit_depth(runs: list[dict], sample: float = 0.05) -> tuple[dict[str, float], dict[str, float]]:
    """DEPTH_KEYS of the pitch/depth law by output error from averaged runs (t, u, beta, theta, depth, uniform and
    equal sampling; cut to the shortest, taken every `sample` s: the averaged signals are smooth on that scale):
    the law integrated (RK4) under the measured u(t), beta(t) from each run's measured start (q from the averaged
    pitch's slope), minimizing sum |theta_model - theta|^2 + |depth_model - depth|^2 [rad, m]. Returns the
    coefficients and the pitch and depth trajectory RMS and R^2."""
    n = min(run["t"].size for run in runs)
    every = max(1, int(round(sample / (runs[0]["t"][1] - runs[0]["t"][0]))))
    t = runs[0]["t"][:n:every] - runs[0]["t"][0]
    u, beta, theta, depth = (np.array([run[key][:n:every] for run in runs]) for key in ("u", "beta", "theta", "depth"))
    x0 = [[np.gradient(run["theta"][:n], run["t"][:n])[0] for run in runs], theta[:, 0], depth[:, 0]]
    simulated = lambda coef: simulate_depth(coef, t, u, beta, x0)
    residual = lambda coef: np.concatenate([(x - y).ravel() for x, y in zip(simulated(coef)[1:], (theta, depth))])
    fit = nonlinear_least_squares(residual, [30.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    x = simulated(fit.x)
    r2 = lambda e, y: 1.0 - float(np.sum(e ** 2) / np.sum((y - y.mean()) ** 2))
    stats = {}
    for name, model, measured in (("theta", x[1], theta), ("depth", x[2], depth)):
        stats |= {f"{name}_rms": float(np.sqrt(np.mean((model - measured) ** 2))), f"{name}_r2": r2(model - measured, measured)}
    return dict(zip(DEPTH_KEYS, map(float, fit.x))), {**stats, "samples": int(theta.size)}
