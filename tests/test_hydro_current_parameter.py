"""A current kept as a parameter (`[environment] current_terms = true`): the plant keeps its current terms with a
zero current, so a run (a CIL scenario, through the hydro FMU's current[1..3]) can set one."""

from pathlib import Path

import numpy as np
import pytest

from raybot_fmu.components import HYDRO
from raybot_fmu.hydro import FilterState, compile_hydro, fluid_wrenches
from raybot_fmu.hydro.parameters import moving_water, parameter_values, parameters, with_parameters
from raybot_fmu.system import compile_system, simulate_system
from raybot_fmu.vehicle import load_vehicle

DRIFTER = Path(__file__).parent / "data" / "drifter.toml"
CURRENT = 0.05  # m/s along inertial y, set as the parameter current[2]


def with_current(spec):
    names = [p.name for p in parameters(spec)]
    values = dict(zip(names, parameter_values(spec)))
    return with_parameters(spec, {**values, "current[2]": CURRENT})


def test_current_terms_keep_the_current_a_settable_parameter_with_zero_current():
    spec = load_vehicle(DRIFTER)
    assert moving_water(spec.environment) and not spec.environment.current.any()
    rule = {p.name: p.rule for p in parameters(spec)}["current[2]"]
    assert rule == "must be finite"  # not "must stay 0": the hydro FMU accepts a current


def test_passive_neutral_sphere_drifts_with_a_uniform_current_at_the_analytic_rate():
    """(m + m_a) dv/dt = -D (v - u_c), m = rho V: v_y = u_c (1 - exp(-t/tau)), tau = (m + m_a)/D, so the body ends
    up drifting at the current's speed; y = u_c (t - tau (1 - exp(-t/tau))). No other motion."""
    spec = with_current(load_vehicle(DRIFTER))
    model = compile_system(spec)
    out = simulate_system(model, 9.0, 1e-3)
    m, m_a, damping = spec.bodies[0].mass, spec.bodies[0].added_mass[1, 1], 2.0
    tau = (m + m_a) / damping
    t = out["time"]
    v_inertial = out["nu"][:, 0, 1]  # body frame = inertial: the sphere does not turn
    np.testing.assert_allclose(v_inertial, CURRENT * (1 - np.exp(-t / tau)), atol=2e-5)
    # position: the first-order step puts it within u_c dt = 5e-5 m of the exact path (0.30 m travelled)
    np.testing.assert_allclose(out["r"][:, 0, 1], CURRENT * (t - tau * (1 - np.exp(-t / tau))), atol=1e-4)
    assert v_inertial[-1] == pytest.approx(CURRENT, rel=0.06)  # 9 s = 2.9 tau: within 6 % of the current
    assert np.abs(out["r"][:, 0, [0, 2]] - out["r"][0, 0, [0, 2]]).max() < 1e-9


def test_hydro_component_takes_the_current_parameter_and_loads_as_the_python_model():
    """The compiled hydro step (what the FMU runs) with current[2] set gives the Python loads in that current."""
    component = HYDRO.create(DRIFTER)
    p = {q.name: q.start for q in component.ports if q.causality == "parameter"}
    component.configure({**p, "current[2]": CURRENT})
    u = np.array([q.start for q in component.ports if q.causality == "input"])
    names = [q.name for q in component.ports if q.causality == "input"]
    u[names.index("ball.r[3]")] = -2.0
    u[names.index("ball.q[1]")] = 1.0
    y = component.step(0.0, 1e-3, u)
    model = compile_hydro(with_current(load_vehicle(DRIFTER)))
    wrench, _ = fluid_wrenches(model, 0.0, [[0, 0, -2.0]], [[1.0, 0, 0, 0]], np.zeros((1, 3)), np.zeros((1, 3)),
                               FilterState.zeros(model), 1e-3)
    assert wrench[0, 1] == pytest.approx(2.0 * CURRENT, rel=1e-12)  # the drag of the water streaming past
    np.testing.assert_allclose(y[:6], wrench[0], rtol=1e-12, atol=1e-12)
