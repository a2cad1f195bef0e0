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

    def trim(self, speed: float) -> tuple[float, float]:
        """(f, b) holding speed u straight: a (f A)^2 = d u^2, b = b_0."""
        return math.sqrt(self.drag_coefficient / self.thrust_gain) * speed / self.amplitude, self.bias_offset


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


def simulate(model: AveragedModel, x0, inputs, dt: float) -> np.ndarray:
    """States (n+1, 3) of the averaged model under inputs (n, 2) held over dt, RK4."""
    F = dynamics(model)
    xs = [np.asarray(x0, dtype=float)]
    for v in np.asarray(inputs, dtype=float):
        x = xs[-1]
        k1 = np.array(F(x, v)).ravel()
        k2 = np.array(F(x + dt / 2 * k1, v)).ravel()
        k3 = np.array(F(x + dt / 2 * k2, v)).ravel()
        k4 = np.array(F(x + dt * k3, v)).ravel()
        xs.append(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(xs)
