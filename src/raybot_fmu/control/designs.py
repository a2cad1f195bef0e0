"""CasADi controller designs from the averaged model: LQR (gain-scheduled in speed) and linear MPC.

Both are one CasADi Function of the controller contract (`contract.py`) with the same structure:

  estimate  yaw, pitch, roll from the quaternion (scale-free atan2 forms: a zero quaternion reads as
            identity); yaw rate psi_dot = (wy sin(roll) + wz cos(roll)) / cos(pitch); u and psi_dot
            low-passed over tau_m from the first measurement on (the beat's oscillation is not what the
            averaged model predicts);
  error     x = (u_f - u_ref, r_f, wrap(psi - psi_ref), I_u, I_psi), I_u = int (u - u_ref) dt,
            I_psi = int wrap(psi - psi_ref) dt (frozen while the input they act through is at a bound);
  law       (delta f, delta b) = -K(u_f) x (LQR) or the first move of the MPC plan;
            f = f_trim(u_ref) + delta f in [0, f_max], b = b_0 + bias_ref + delta b in [-b_max, b_max];
  beat      f low-passed over tau_c; b low-passed over tau_c with its rate clipped to the servo's spare
            rate 0.9 no_load_speed - 2 pi f A (so the command never outruns the servo);
            phi += 2 pi f dt, servo_command = clip(b + A sin(phi), +-travel).

With depth-loop joints in the contract (and the depth law in the model) both designs add the same depth block,
a gain-scheduled LQR on the bend beta (+ nose down; joint j is commanded s_j beta, the rest angle of its spring):

  estimate  pitch theta (+ nose down), pitch rate q = wy cos(roll) - wz sin(roll), depth = -z, low-passed over
            tau_m from the first measurement on;
  error     x_d = (q_f, theta_f - theta_trim(u_ref), depth_f - depth_ref, I_d), I_d = int (depth - depth_ref) dt
            (frozen while the bend is at its limit);
  law       beta = clip(beta_trim(u_ref) - K_d(u_ref) x_d, +-bend_limit) (the vehicle's depth-loop fin_limit),
            scheduled on the speed reference, not on the filtered speed (whose swings move the trim ~ 1 / u^2).

Measurements are read by position: the contract's first nine are (qw, qx, qy, qz, z, forward_speed,
wx, wy, wz) of the root body (then the depth joints' angles and rates, unused); references are (frequency_ref
[unused: speed is closed], amplitude_ref, bias_ref [feed-forward], speed_ref, heading_ref, depth_ref).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from .contract import Contract, ContractError
from .reduced import AveragedModel, ModelDataError, linearize, linearize_depth


@dataclass(frozen=True)
class Tuning:
    """Bryson-rule scales of the quadratic costs and the filter time constants of both designs."""

    speed_error: float = 0.02  # m/s
    yaw_rate: float = 0.5  # rad/s
    heading_error: float = 0.07  # rad
    speed_integral: float = 0.1  # m
    heading_integral: float = 0.2  # rad s
    frequency: float = 0.5  # Hz
    bias: float = 0.3  # rad (a 0.3 rad heading step needs b ~ 0.36 at the crab gain 0.83 rad/rad)
    measurement_time_constant: float = 0.3  # s, tau_m
    command_time_constant: float = 0.15  # s, tau_c
    schedule: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.25)  # m/s, LQR trim speeds
    design_speed: float = 0.15  # m/s, MPC trim speed
    mpc_period: float = 0.1  # s, Ts (re-planned every Ts, the plan's first move held in between)
    mpc_horizon: int = 20  # N steps
    rate_weight: float = 0.5  # weight of (Delta v / v_scale)^2 between plan steps
    # depth block (contracts with depth-loop joints); tuned in the CIL depth_change scenario on raybot_dive (0.3 ->
    # 0.5 m at 0.25 m/s; candidates measured: docs/control.md)
    pitch_rate: float = 0.3  # rad/s
    pitch: float = 0.05  # rad
    depth_error: float = 0.05  # m
    depth_integral: float = 0.3  # m s
    bend: float = 0.3  # rad


@dataclass(frozen=True)
class BendServo:
    """The depth-loop joints a design commands: joint j gets s_j beta [rad, rest angle], |beta| <= limit."""

    signs: tuple[float, ...]
    limit: float  # rad, the vehicle's [controller.depth] fin_limit


def augmented(model: AveragedModel, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear error model x_dot = A x + B dv, x = (du, r, dpsi, I_u, I_psi), from `linearize` at `speed`."""
    A3, B3 = linearize(model, speed)
    A = np.zeros((5, 5))
    A[:3, :3] = A3
    A[3, 0] = A[4, 2] = 1.0
    B = np.zeros((5, 2))
    B[:3] = B3
    return A, B


def weights(t: Tuning) -> tuple[np.ndarray, np.ndarray]:
    Q = np.diag(1.0 / np.array([t.speed_error, t.yaw_rate, t.heading_error, t.speed_integral, t.heading_integral]) ** 2)
    R = np.diag(1.0 / np.array([t.frequency, t.bias]) ** 2)
    return Q, R


def scheduled_lqr(linear_model, schedule, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K (len(schedule), m, n) of the continuous LQR at each trim speed: K = R^-1 B^T P, P from the CARE
    of (A, B) = linear_model(speed)."""
    gains = []
    for speed in schedule:
        A, B = linear_model(speed)
        P = solve_continuous_are(A, B, Q, R)
        gains.append(np.linalg.solve(R, B.T @ P))
    return np.array(gains)


def lqr_gains(model: AveragedModel, tuning: Tuning = Tuning()) -> np.ndarray:
    """K (len(schedule), 2, 5) of the speed-and-heading LQR at each trim speed."""
    return scheduled_lqr(lambda speed: augmented(model, speed), tuning.schedule, *weights(tuning))


def depth_augmented(model: AveragedModel, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear depth error model x_d_dot = A x_d + B dbeta, x_d = (q, dtheta, e_depth, I_d), from `linearize_depth`."""
    A3, B3 = linearize_depth(model, speed)
    A = np.zeros((4, 4))
    A[:3, :3] = A3
    A[3, 2] = 1.0
    B = np.zeros((4, 1))
    B[:3] = B3
    return A, B


def depth_gains(model: AveragedModel, tuning: Tuning = Tuning()) -> np.ndarray:
    """K_d (len(schedule), 1, 4) of the depth block's LQR at each trim speed."""
    Q = np.diag(1.0 / np.array([tuning.pitch_rate, tuning.pitch, tuning.depth_error, tuning.depth_integral]) ** 2)
    R = np.array([[1.0 / tuning.bend ** 2]])
    return scheduled_lqr(lambda speed: depth_augmented(model, speed), tuning.schedule, Q, R)


def _scheduled(gains: np.ndarray, grid, speed):
    """sum_i hat_i(speed) K_i: piecewise-linear interpolation of the gains on a uniform grid (speed clipped)."""
    h = grid[1] - grid[0]
    s = ca.fmin(ca.fmax(speed, grid[0]), grid[-1])
    K = 0
    for g, Ki in zip(grid, gains):
        K = K + ca.fmax(0, 1 - ca.fabs(s - g) / h) * ca.DM(Ki)
    return K


def _euler(q):
    """(roll, pitch, yaw) of a (possibly unnormalized) quaternion (w, x, y, z), zyx convention."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n2 = ca.fmax(w * w + x * x + y * y + z * z, 1e-12)
    roll = ca.atan2(2 * (w * x + y * z), w * w - x * x - y * y + z * z + 1e-300)
    pitch = ca.asin(ca.fmin(ca.fmax(2 * (w * y - z * x) / n2, -1), 1))
    yaw = ca.atan2(2 * (w * z + x * y), w * w + x * x - y * y - z * z + 1e-300)
    return roll, pitch, yaw


COMMON_STATE = 8  # phase, f_s, b_s, u_f, r_f, I_u, I_psi, started (0 before the first step, then 1)
DEPTH_STATE = 4  # theta_f, q_f, depth_f, I_d (after the law's state; contracts with depth-loop joints)


def _depth_block(model: AveragedModel, tuning: Tuning, bend: BendServo, m, ref, state, alpha, roll, pitch, dt):
    """(joint commands, next depth state) of the scheduled depth LQR (module docstring)."""
    speed = ref[3]  # trim and gains at the speed reference: the filtered speed's swings (the beat, the speed loop's
    #                 transients) would move the trim bend (~ 1 / u^2) with them
    theta_f, q_f, depth_f, i_d = (state[k] for k in range(DEPTH_STATE))
    pitch_rate = m[7] * ca.cos(roll) - m[8] * ca.sin(roll)
    theta_f, q_f, depth_f = (y + alpha * (x - y) for x, y in ((pitch, theta_f), (pitch_rate, q_f), (-m[4], depth_f)))
    u = ca.fmin(ca.fmax(speed, tuning.schedule[0]), tuning.schedule[-1])
    theta_trim, beta_trim = model.depth_trim(u)
    e_d = depth_f - ref[5]
    x_d = ca.vertcat(q_f, theta_f - theta_trim, e_d, i_d)
    raw = beta_trim - ca.mtimes(_scheduled(depth_gains(model, tuning), tuning.schedule, speed), x_d)
    beta = ca.fmin(ca.fmax(raw, -bend.limit), bend.limit)
    i_d = i_d + ca.if_else((raw > -bend.limit) * (raw < bend.limit), e_d * dt, 0)
    return ca.DM(bend.signs) * beta, ca.vertcat(theta_f, q_f, depth_f, i_d)


def controller_function(name: str, contract: Contract, model: AveragedModel, tuning: Tuning, law,
                        law_state: int, servo_travel: float, servo_rate: float,
                        bend: BendServo | None = None) -> ca.Function:
    """The contract's Function around `law(x, v_trim, v_lo, v_hi, u_f, law_state, dt) -> (dv, next_law_state)`,
    with the depth block on the contract's depth-loop joints (`bend`, needed when the contract has them)."""
    n_m, n_r, n_c = len(contract.measurements), len(contract.references), len(contract.commands)
    if n_c > 1 and (bend is None or len(bend.signs) != n_c - 1):
        raise ContractError(f"vehicle '{contract.vehicle}'", [f"the design needs a bend servo for its {n_c - 1} "
                                                              "depth-loop joint command(s)"])
    if n_c > 1 and not model.has_depth:
        raise ModelDataError(f"the averaged model of '{model.vehicle}' has no depth law but its contract has depth-loop "
                             "commands; run orchestration/identify_averaged.py to fit one")
    n_depth = DEPTH_STATE if n_c > 1 else 0
    m, ref = ca.MX.sym("measurements", n_m), ca.MX.sym("references", n_r)
    s, dt = ca.MX.sym("state", COMMON_STATE + law_state + n_depth), ca.MX.sym("dt")
    phase, f_s, b_s, u_f, r_f, i_u, i_psi, started = (s[k] for k in range(COMMON_STATE))
    amplitude = ca.fmin(ca.fmax(ref[1], 0.05), servo_travel)
    bias_ref, speed_ref, heading_ref = ref[2], ca.fmax(ref[3], 0), ref[4]
    roll, pitch, yaw = _euler(m[0:4])
    yaw_rate = (m[7] * ca.sin(roll) + m[8] * ca.cos(roll)) / ca.fmax(ca.cos(pitch), 1e-6)
    # the filters start at the first measurement (the state starts at zero, the vehicle may already cruise)
    alpha = ca.if_else(started > 0, 1 - ca.exp(-dt / tuning.measurement_time_constant), 1)
    u_f, r_f = u_f + alpha * (m[5] - u_f), r_f + alpha * (yaw_rate - r_f)
    e_psi = ca.atan2(ca.sin(yaw - heading_ref), ca.cos(yaw - heading_ref))
    x = ca.vertcat(u_f - speed_ref, r_f, e_psi, i_u, i_psi)
    f_max = model.max_frequency * model.amplitude / amplitude  # peak shaft rate 2 pi f A <= no_load_speed
    b_max = servo_travel - amplitude
    f_trim = model.trim_frequency(speed_ref, amplitude)
    v_trim = ca.vertcat(f_trim, model.bias_offset + bias_ref)
    v_lo, v_hi = ca.vertcat(0, -b_max), ca.vertcat(f_max, b_max)
    dv, law_next = law(x, v_trim, v_lo, v_hi, u_f, s[COMMON_STATE:COMMON_STATE + law_state], dt)
    raw = v_trim + dv
    v = ca.fmin(ca.fmax(raw, v_lo), v_hi)
    # conditional integration: freeze while the input is at a bound (the LQR's raw law beyond it, or the MPC's
    # plan on it: the plan respects the bounds, so "beyond" alone would never freeze the MPC's integrators)
    free = (raw > v_lo + 1e-9) * (raw < v_hi - 1e-9)
    i_u = i_u + ca.if_else(free[0], (u_f - speed_ref) * dt, 0)
    i_psi = i_psi + ca.if_else(free[1], e_psi * dt, 0)
    beta = 1 - ca.exp(-dt / tuning.command_time_constant)
    spare = ca.fmax(0.9 * servo_rate - 2 * math.pi * f_s * amplitude, 0) * dt
    f_s, b_s = f_s + beta * (v[0] - f_s), b_s + ca.fmin(ca.fmax(beta * (v[1] - b_s), -spare), spare)
    phase = ca.fmod(phase + 2 * math.pi * f_s * dt, 2 * math.pi)
    servo = ca.fmin(ca.fmax(b_s + amplitude * ca.sin(phase), -servo_travel), servo_travel)
    commands, next_state = servo, ca.vertcat(phase, f_s, b_s, u_f, r_f, i_u, i_psi, 1, law_next)
    if n_depth:
        joints, depth_next = _depth_block(model, tuning, bend, m, ref, s[COMMON_STATE + law_state:], alpha, roll,
                                          pitch, dt)
        commands, next_state = ca.vertcat(servo, joints), ca.vertcat(next_state, depth_next)
    return ca.Function(name, [m, ref, s, dt], [commands, next_state],
                       ["measurements", "references", "state", "dt"], ["commands", "next_state"])


def lqr_controller(contract: Contract, model: AveragedModel, servo_travel: float, servo_rate: float,
                   tuning: Tuning = Tuning(), bend: BendServo | None = None) -> ca.Function:
    """The gain-scheduled LQR heading-and-speed (and depth, with `bend`) controller as a contract Function."""
    gains, grid = lqr_gains(model, tuning), tuning.schedule

    def law(x, v_trim, v_lo, v_hi, u_f, state, dt):
        return -ca.mtimes(_scheduled(gains, grid, u_f), x), ca.MX.zeros(0)
    return controller_function("lqr", contract, model, tuning, law, 0, servo_travel, servo_rate, bend)


def mpc_problem(model: AveragedModel, tuning: Tuning = Tuning()) -> ca.Function:
    """The linear MPC as a Function (x0, v_trim, v_lo, v_hi, v_prev, V0, X0) -> (dv_first, V, X), qrqp.

    min sum_k x_k' Q x_k + dv_k' R dv_k + rate_weight |(dv_k - dv_{k-1}) / v_scale|^2 + x_N' P x_N
    s.t. x_{k+1} = Ad x_k + Bd dv_k (zero-order hold of the linearized augmented model over Ts),
         v_lo <= v_trim + dv_k <= v_hi (servo: frequency and bias limits); P from the discrete ARE.
    """
    N, Ts = tuning.mpc_horizon, tuning.mpc_period
    A, B = augmented(model, tuning.design_speed)
    M = expm(np.block([[A, B], [np.zeros((2, 7))]]) * Ts)
    Ad, Bd = M[:5, :5], M[:5, 5:]
    Q, R = weights(tuning)
    Qd, Rd = Q * Ts, R * Ts
    P = solve_discrete_are(Ad, Bd, Qd, Rd)
    S = tuning.rate_weight * np.diag(1.0 / np.array([tuning.frequency, tuning.bias]) ** 2)
    opti = ca.Opti("conic")
    X, V = opti.variable(5, N + 1), opti.variable(2, N)
    x0, v_trim, v_lo, v_hi, v_prev = (opti.parameter(n) for n in (5, 2, 2, 2, 2))
    opti.subject_to(X[:, 0] == x0)
    cost = 0
    for k in range(N):
        opti.subject_to(X[:, k + 1] == ca.mtimes(ca.DM(Ad), X[:, k]) + ca.mtimes(ca.DM(Bd), V[:, k]))
        opti.subject_to(opti.bounded(v_lo, v_trim + V[:, k], v_hi))
        dvk = V[:, k] - (v_prev if k == 0 else V[:, k - 1])
        cost += ca.bilin(ca.DM(Qd), X[:, k]) + ca.bilin(ca.DM(Rd), V[:, k]) + ca.bilin(ca.DM(S), dvk)
    opti.minimize(cost + ca.bilin(ca.DM(P), X[:, N]))
    opti.solver("qrqp", {"print_time": False, "error_on_fail": False, "print_iter": False, "print_header": False,
                         "print_info": False})
    return opti.to_function("mpc_plan", [x0, v_trim, v_lo, v_hi, v_prev, V, X], [V[:, 0], V, X],
                            ["x0", "v_trim", "v_lo", "v_hi", "v_prev", "V0", "X0"], ["dv", "V", "X"])


def mpc_controller(contract: Contract, model: AveragedModel, servo_travel: float, servo_rate: float,
                   tuning: Tuning = Tuning(), bend: BendServo | None = None) -> ca.Function:
    """The MPC speed-and-heading controller as a contract Function: re-plans every Ts, warm-started from the
    previous plan (kept in the state with the held move and the time since the last plan); depth (with `bend`)
    by the LQR depth block."""
    N, Ts = tuning.mpc_horizon, tuning.mpc_period
    plan = mpc_problem(model, tuning)
    n_plan = 2 * N + 5 * (N + 1)

    def law(x, v_trim, v_lo, v_hi, u_f, state, dt):
        clock, held, guess = state[0], state[1:3], state[3:]
        V0, X0 = ca.reshape(guess[:2 * N], 2, N), ca.reshape(guess[2 * N:], 5, N + 1)
        inputs = ca.MX.sym("in", 5 + 2 + 2 + 2 + 2 + n_plan)
        dv, V, X = plan(inputs[:5], inputs[5:7], inputs[7:9], inputs[9:11], inputs[11:13],
                        ca.reshape(inputs[13:13 + 2 * N], 2, N), ca.reshape(inputs[13 + 2 * N:], 5, N + 1))
        # shift the plan one step for the next warm start
        V_next = ca.horzcat(V[:, 1:], V[:, -1:])
        X_next = ca.horzcat(X[:, 1:], X[:, -1:])
        solve = ca.Function("solve", [inputs], [ca.vertcat(dv, ca.vec(V_next), ca.vec(X_next))])
        hold = ca.Function("hold", [inputs], [ca.vertcat(inputs[11:13], inputs[13:])])
        step = ca.Function.conditional("plan_or_hold", [hold], solve)  # index 0: hold, else plan
        due = clock <= 0
        out = step(due, ca.vertcat(x, v_trim, v_lo, v_hi, held, ca.vec(V0), ca.vec(X0)))
        new_held = out[:2]
        clock_next = ca.if_else(due, Ts, clock) - dt
        return new_held, ca.vertcat(clock_next, new_held, out[2:])
    return controller_function("mpc", contract, model, tuning, law, 3 + n_plan, servo_travel, servo_rate, bend)
