"""The reduced averaged model of a tail-driven ray: surge, yaw rate and heading over tailbeat cycles.

States x = (u, r, psi): forward speed [m/s] (body x), yaw rate [rad/s] and heading [rad] (inertial,
zyx Euler yaw); inputs v = (f, b): tailbeat frequency [Hz] and servo bias [rad], the amplitude A [rad]
a fixed parameter of the design. Averaged over one tailbeat:

  u_dot   = a (f A)^2 - d u|u|                          thrust ~ (tail tip speed)^2, quadratic drag
  r_dot   = (u (k_b (b - b_0) - k_psi psi) - r) / tau_r  the yaw rate follows the crab rate within tau_r:
  psi_dot = r                                            a biased tail turns the disc at ~ u (b - b_0), the
                                                         weathervane turns it back at ~ u psi

psi is the heading relative to the course: the flat disc makes no side force, so a biased beat sets
a crab angle psi = k_b (b - b_0) / k_psi, reached with the time constant 1 / (k_psi u), rather than a
steady turn (measured from bias steps at cruise, docs/control.md).
With a depth loop (the tail bend beta, + nose down, joint command s_j beta), the depth law, x = (q, theta, depth):

  q_dot     = k_beta u^2 (beta - beta_0) + m_0 - k_theta theta - c_q q   the bend's lift ~ u^2, a steady
  theta_dot = q                                                          moment, hydrostatic restoring
  depth_dot = u sin(theta - theta_0) + w_0                               glide path, buoyancy drift

(a, d, k_b, b_0, k_psi, tau_r) are fitted from the simulator by `identify.py` (orchestration/identify_averaged.py
writes them to control/data/<vehicle>.json with the fit residuals). Servo limits from the vehicle's
[actuator.servo]: the beat's peak shaft rate 2 pi f A <= no_load_speed and |b| + A <= travel; and the fit's validity:
f A <= max_tip_rate (beyond it the loaded servo no longer follows and thrust stops growing; measured).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import RaybotError

DATA = Path(__file__).parent / "data"


@dataclass(frozen=True)
class AveragedModel:
    """Fitted coefficients of the averaged model and the servo limits of the vehicle."""

    vehicle: str
    amplitude: float  # rad, tailbeat amplitude A the design uses
    thrust_gain: float  # a [m/s^2 per (Hz rad)^2]
    drag_coefficient: float  # d [1/m]
    yaw_gain: float  # k_b [1/(m rad)]: crab yaw rate per (bias u)
    bias_offset: float  # b_0 [rad]: bias of zero yaw moment
    heading_stiffness: float  # k_psi [1/m]: weathervane yaw rate per (psi u)
    yaw_time_constant: float  # tau_r [s]: lag of the yaw rate behind the crab rate
    max_tip_rate: float  # f A [Hz rad] up to which the surge fit holds (the largest of the fit grid)
    max_frequency: float  # Hz, min(no_load_speed / (2 pi A), max_tip_rate / A)
    max_bias: float  # rad, travel - A
    # the depth law (vehicles with a depth loop; None otherwise), x = (q, theta, depth), input the bend beta
    pitch_gain: float | None = None  # k_beta [1/m^2 per rad]: pitch acceleration per (u^2 bend)
    bend_offset: float | None = None  # beta_0 [rad]: bend of zero bend moment
    pitch_moment: float | None = None  # m_0 [rad/s^2]: speed-independent pitch acceleration (trim, buoyancy)
    pitch_stiffness: float | None = None  # k_theta [1/s^2]: hydrostatic restoring
    pitch_damping: float | None = None  # c_q [1/s]
    glide_offset: float | None = None  # theta_0 [rad]: pitch of a level path (no depth rate from u)
    heave_rate: float | None = None  # w_0 [m/s]: depth drift (reserve buoyancy), + down

    def trim(self, speed: float) -> tuple[float, float]:
        """(f, b) holding speed u straight: a (f A)^2 = d u^2, b = b_0."""
        return self.trim_frequency(speed), self.bias_offset

    def trim_frequency(self, speed, amplitude=None):
        """f holding speed u at amplitude A (default: the model's): f = sqrt(d / a) u / A; u, A floats or CasADi."""
        return math.sqrt(self.drag_coefficient / self.thrust_gain) * speed / (self.amplitude if amplitude is None
                                                                              else amplitude)

    @property
    def has_depth(self) -> bool:
        return self.pitch_gain is not None

    def depth_trim(self, speed):
        """(theta, beta) holding depth at speed u: u sin(theta - theta_0) + w_0 = 0 and q_dot = 0 (u a float or
        CasADi: the designs' scheduled trim)."""
        theta = self.glide_offset - ca.asin(ca.fmin(ca.fmax(self.heave_rate / speed, -1.0), 1.0))
        beta = self.bend_offset + (self.pitch_stiffness * theta - self.pitch_moment) / (self.pitch_gain * speed ** 2)
        return theta, beta


class ModelDataError(RaybotError):
    """No (or an unusable) identified model for a vehicle."""


def model_path(vehicle: str) -> Path:
    return DATA / f"{vehicle}.json"


def load_model(vehicle: str) -> AveragedModel:
    """The committed averaged model of a vehicle (control/data/<vehicle>.json)."""
    path = model_path(vehicle)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in DATA.glob("*.json"))) or "none"
        raise ModelDataError(f"no identified averaged model for vehicle '{vehicle}' ({path} missing; known: {known});"
                             " run orchestration/identify_averaged.py VEHICLE to fit one")
    data = json.loads(path.read_text())
    return AveragedModel(**data["model"])


def save_model(model: AveragedModel, fit: dict, path: Path) -> Path:
    path.write_text(json.dumps({"model": asdict(model), "fit": fit}, indent=2) + "\n")
    return path


def dynamics(model: AveragedModel) -> ca.Function:
    """x_dot = F(x, v): the averaged model as a CasADi Function (x = (u, r, psi), v = (f, b))."""
    x, v = ca.SX.sym("x", 3), ca.SX.sym("v", 2)
    u, r = x[0], x[1]
    f, b = v[0], v[1]
    rhs = ca.vertcat(model.thrust_gain * (f * model.amplitude) ** 2 - model.drag_coefficient * u * ca.fabs(u),
                     (u * (model.yaw_gain * (b - model.bias_offset) - model.heading_stiffness * x[2]) - r)
                     / model.yaw_time_constant, r)
    return ca.Function("averaged", [x, v], [rhs], ["x", "v"], ["x_dot"])


def linearize(model: AveragedModel, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (dF/dx, dF/dv) at the straight-line trim of `speed`, by CasADi's algorithmic differentiation."""
    x, v = ca.SX.sym("x", 3), ca.SX.sym("v", 2)
    rhs = dynamics(model)(x, v)
    jac = ca.Function("averaged_jacobian", [x, v], [ca.jacobian(rhs, x), ca.jacobian(rhs, v)])
    f0, b0 = model.trim(speed)
    A, B = jac([speed, 0.0, 0.0], [f0, b0])
    return np.array(A), np.array(B)


def depth_dynamics(model: AveragedModel) -> ca.Function:
    """x_dot = G(x, v): the depth law, x = (q, theta, depth) [rad/s, rad (+ nose down), m (-z)], v = (u, beta)
    [m/s, rad (+ nose down)]: q_dot = k_beta u^2 (beta - beta_0) + m_0 - k_theta theta - c_q q, theta_dot = q,
    depth_dot = u sin(theta - theta_0) + w_0."""
    if not model.has_depth:
        raise ModelDataError(f"the averaged model of '{model.vehicle}' has no depth law (no depth loop identified)")
    x, v = ca.SX.sym("x", 3), ca.SX.sym("v", 2)
    q, theta = x[0], x[1]
    u, beta = v[0], v[1]
    rhs = ca.vertcat(model.pitch_gain * u ** 2 * (beta - model.bend_offset) + model.pitch_moment
                     - model.pitch_stiffness * theta - model.pitch_damping * q, q,
                     u * ca.sin(theta - model.glide_offset) + model.heave_rate)
    return ca.Function("depth_law", [x, v], [rhs], ["x", "v"], ["x_dot"])


def linearize_depth(model: AveragedModel, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (dG/dx, dG/dbeta) at the level trim of `speed` (u a parameter), by algorithmic differentiation."""
    x, beta = ca.SX.sym("x", 3), ca.SX.sym("beta")
    rhs = depth_dynamics(model)(x, ca.vertcat(speed, beta))
    jac = ca.Function("depth_jacobian", [x, beta], [ca.jacobian(rhs, x), ca.jacobian(rhs, beta)])
    theta0, beta0 = model.depth_trim(speed)
    A, B = jac([0.0, theta0, 0.0], beta0)
    return np.array(A), np.array(B)


def integrate(rates, x0, t: np.ndarray) -> np.ndarray:
    """States (*x0.shape, samples) of x_dot = rates(x, k) (k: the sample whose inputs are held over
    [t_k, t_k+1]) from x0 at t[0], classical RK4 (x0 e.g. (n_x,) or (n_x, runs): several runs at once)."""
    x = np.array(x0, dtype=float)
    out = np.empty(x.shape + (t.size,))
    out[..., 0] = x
    for k in range(t.size - 1):
        h = t[k + 1] - t[k]
        k1 = rates(x, k)
        k2 = rates(x + h / 2 * k1, k)
        k3 = rates(x + h / 2 * k2, k)
        k4 = rates(x + h * k3, k)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[..., k + 1] = x
    return out


def simulate(model: AveragedModel, x0, inputs, dt: float, F: ca.Function | None = None) -> np.ndarray:
    """States (n+1, n_x) of the averaged model (or of F, e.g. depth_dynamics) under inputs (n, 2) held over dt, RK4."""
    F = dynamics(model) if F is None else F
    inputs = np.asarray(inputs, dtype=float)
    rates = lambda x, k: np.array(F(x, inputs[k])).ravel()
    return integrate(rates, x0, dt * np.arange(len(inputs) + 1)).T
