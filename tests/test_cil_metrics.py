"""CIL metrics against analytic step responses, and the PASS/FAIL evaluation of a scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raybot_fmu.cil import Scenario, Thresholds
from raybot_fmu.cil import metrics as mt
from raybot_fmu.cil.runner import evaluate

TAU = 2.0
T = np.linspace(0.0, 30.0, 300001)  # 0.1 ms samples: sample error << 1e-3 s


def test_first_order_step_rise_settling_overshoot():
    y = 1.0 - np.exp(-T / TAU)
    assert mt.rise_time(T, y, 0.0, 1.0) == pytest.approx(TAU * math.log(9.0), abs=2e-4)  # ln(0.9/0.1)
    assert mt.settling_time(T, y, 1.0, 0.02) == pytest.approx(TAU * math.log(50.0), abs=2e-4)
    assert mt.overshoot(T, y, 0.0, 1.0) == 0.0


def test_second_order_overshoot_and_late_step():
    zeta, wn, t_s = 0.3, 2.0, 5.0
    tt = np.clip(T - t_s, 0.0, None)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 2.0 - 3.0 * np.exp(-zeta * wn * tt) * (np.cos(wd * tt) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * tt))
    assert mt.overshoot(T, y, -1.0, 2.0, t_s) == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)),
                                                               rel=1e-6)
    # a downward step is measured the same way
    assert mt.overshoot(T, -y, 1.0, -2.0, t_s) == pytest.approx(mt.overshoot(T, y, -1.0, 2.0, t_s))
    assert mt.settling_time(T, y, 2.0, 1e-9, t_s) == math.inf  # envelope 3 e^(-0.6 * 25) = 9e-7 > 1e-9 at the end
    settle = mt.settling_time(T, y, 2.0, 0.03, t_s)  # the envelope 3 e^(-zeta wn t) bounds it from above
    assert 0 < settle <= math.log(3.0 / 0.03 / math.sqrt(1 - zeta ** 2)) / (zeta * wn) + 1e-3
    assert mt.rise_time(T, np.zeros_like(T), 0.0, 1.0) == math.inf


def test_rms_violations_and_moving_average():
    x = 0.5 * np.sin(2 * math.pi * T)
    assert mt.rms(T, x) == pytest.approx(0.5 / math.sqrt(2), rel=1e-6)
    assert mt.violation_fraction(T, x, 0.25) == pytest.approx(2.0 / 3.0, abs=1e-3)  # |sin| > 1/2 two thirds of the time
    avg = mt.moving_average(T, 3.0 + x, 1.0)  # one period: the sine averages out
    assert np.max(np.abs(avg[10000:-10000] - 3.0)) < 1e-4


def test_evaluate_passes_and_fails_on_the_thresholds():
    t = np.linspace(0.0, 20.0, 2001)
    ref = np.where(t >= 5.0, 0.3, 0.0)
    y = np.where(t >= 5.0, 0.3 * (1 - np.exp(-(t - 5.0) / TAU)), 0.0)
    series = {"time": t, "tracked": y, "reference": ref, "command": 0.3 * np.sin(2 * math.pi * t)}
    ok = Scenario("s", "first order", 20.0, "heading", (("heading_ref", 5.0, 0.3),), 5.0, 0.015,
                  Thresholds(rise_time=6.0, settling_time=10.0, overshoot=0.05, rms_error=0.2))
    r = evaluate(ok, series, servo_travel=1.0, servo_rate=5.0)
    assert r.passed, r.failures
    assert r.metrics["effort"] == pytest.approx(2 * math.pi * 0.3 / math.sqrt(2), rel=1e-2)
    strict = Scenario("s", "first order", 20.0, "heading", (("heading_ref", 5.0, 0.3),), 5.0, 0.015,
                      Thresholds(rise_time=1.0, settling_time=10.0))
    r = evaluate(strict, {**series, "command": 2.0 * np.sin(2 * math.pi * t)}, servo_travel=1.0, servo_rate=5.0)
    assert not r.passed
    assert any(f.startswith("rise_time") for f in r.failures) and any(f.startswith("violations") for f in r.failures)


def test_scenario_schedule_and_refusal():
    s = Scenario("s", "d", 10.0, "speed", (("speed_ref", 0.0, 0.1), ("speed_ref", 4.0, 0.2)), 4.0, 0.01)
    assert [s.reference("speed_ref", t, 9.0) for t in (0.0, 3.999, 4.0)] == [0.1, 0.1, 0.2]
    assert s.reference("heading_ref", 5.0, 0.7) == 0.7
    with pytest.raises(ValueError, match="tracked"):
        Scenario("bad", "d", 1.0, "roll", (), 0.0, 0.1)


def test_depth_change_starts_at_the_vehicles_own_depth_and_speed():
    from raybot_fmu.cil import scenario
    s = scenario("depth_change").for_vehicle(0.3, 0.2)
    assert s.initial_speed == 0.2 and not s.from_vehicle
    assert s.reference("depth_ref", 0.0, 9.9) == pytest.approx(0.3) and s.reference("depth_ref", 6.0, 9.9) == pytest.approx(0.5)
    assert s.reference("speed_ref", 0.0, 9.9) == 0.25
    assert scenario("heading_step").for_vehicle(0.3, 0.2) == scenario("heading_step")


def test_current_scenario_is_skipped_with_its_reason_on_a_still_water_plant_and_runs_in_moving_water():
    from raybot_fmu.cil.runner import applicable
    from raybot_fmu.cil.scenarios import scenario
    from raybot_fmu.components import vehicle_file
    from raybot_fmu.control.contract import controller_contract

    path, _ = vehicle_file("raybot_tail")
    contract = controller_contract(path)
    current, saturation = scenario("current"), scenario("saturation")
    runnable, skipped = applicable([current, saturation], contract, moving_water=False)
    assert runnable == [saturation]
    assert skipped == [(current, "n/a: needs the current terms in the plant ([environment] current, or "
                                 "current_terms = true, in the vehicle file; still water has none)")]
    runnable, skipped = applicable([current, saturation], contract, moving_water=True)
    assert runnable == [current, saturation] and skipped == []
