"""fluid_wrenches pinned on recorded states of the shipped vehicles (surface-piercing poses included).

tests/data/hydro_regression.npz holds poses and velocities from a short simulate_system swim of
raybot_tail and raybot_full, some of them lifted so that the bodies straddle z = 0, and the wrenches
and lag states that `loads` evaluated with plain numpy computed for them (first before the loads were
compiled into a CasADi kernel; recomputed so when the centre of pressure began to travel with the attack
angle, again when the shipped caudal fin got its reactive thrust and the disc its post-stall normal
force, and when the shipped lifting surfaces placed their normal force net of C_A's Munk moment
(`cp_net_of_munk`), and when the tails' lateral added mass became the 3-D plate's
(orchestration/tail_added_mass.py) — intended changes of the physics). Variants switch on the terms the shipped files leave off: unsteady lift, leading-edge
suction, a constant plus oscillating current, and a lifting-area scale.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from raybot_fmu.hydro import EnvironmentSpec, FilterState, compile_hydro, fluid_wrenches
from raybot_fmu.vehicle.loader import load_vehicle

DATA = Path(__file__).parent / "data" / "hydro_regression.npz"
VARIANTS = ("raybot_tail", "raybot_full", "raybot_full_unsteady_current")
T, DT = 0.37, 2e-3


def vehicle(variant):
    """The VehicleSpec of a variant: a shipped file, or raybot_full with unsteady lift, suction and a current."""
    spec = load_vehicle(variant.removesuffix("_unsteady_current"))
    if variant.endswith("_unsteady_current"):
        bodies = tuple(b if b.hydro is None or b.hydro.lift_area == 0 else
                       replace(b, hydro=replace(b.hydro, unsteady_lift=True, leading_edge_suction=True))
                       for b in spec.bodies)
        env = EnvironmentSpec(current=np.array([0.05, -0.02, 0.01]), current_amplitude=np.array([0.03, 0.0, 0.02]),
                              current_frequency=np.array([1.5, 0.0, 0.7]), current_phase=np.array([0.2, 0.0, -1.0]))
        spec = replace(spec, bodies=bodies, environment=env)
    return spec


def evaluate(model, r, q, nu, lag, area_scale):
    """(wrenches, lag after DT) at T for one state, the lifting areas scaled by area_scale (None: 1)."""
    out, state = fluid_wrenches(model, T, r, q, nu[:, :3], nu[:, 3:], FilterState(lag), DT, area_scale=area_scale)
    return out, state.lag


@pytest.mark.parametrize("variant", VARIANTS)
def test_fluid_wrenches_match_the_recorded_values(variant):
    data = np.load(DATA)
    model = compile_hydro(vehicle(variant))
    n = len(model.names)
    states = data[f"{variant}/r"], data[f"{variant}/q"], data[f"{variant}/nu"], data[f"{variant}/lag"]
    wrench, lag_out = data[f"{variant}/wrench"], data[f"{variant}/lag_out"]
    piercing = 0
    for k, (r, q, nu, lag) in enumerate(zip(*states)):
        for j, scale in enumerate((None, np.linspace(0.5, 1.5, n))):
            out, lag_new = evaluate(model, r, q, nu, lag, scale)
            scale_of = max(1.0, np.max(np.abs(wrench[k, j])))
            assert np.max(np.abs(out - wrench[k, j])) <= 1e-12 * scale_of, (variant, k, j)
            assert np.max(np.abs(lag_new - lag_out[k, j])) <= 1e-12 * max(1.0, np.max(np.abs(lag_out[k, j])))
        piercing += bool(np.any(r[:, 2] > -0.02))
    assert piercing >= 2  # the surface cut's piercing cases are among the pinned states


def test_pickled_model_drops_its_compiled_step_and_computes_the_same():
    import pickle

    data = np.load(DATA)
    model = compile_hydro(vehicle("raybot_full"))
    state = data["raybot_full/r"][1], data["raybot_full/q"][1], data["raybot_full/nu"][1], data["raybot_full/lag"][1]
    first = evaluate(model, *state, None)  # traces, compiles and keeps the whole step
    clone = pickle.loads(pickle.dumps(model))
    assert "_compiled_step" in model.__dict__ and "_compiled_step" not in clone.__dict__
    for a, b in zip(first, evaluate(clone, *state, None)):
        np.testing.assert_array_equal(a, b)
