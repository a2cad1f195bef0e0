"""pytest plugin (entry point `pytest11: raybot_fmu_cil`): controller-in-the-loop scenarios as tests.

Fixture `cil_run(controller_fmu, scenario, vehicle="raybot_tail") -> ScenarioResult`: runs one scenario
(a `Scenario` or a suite name) with the controller FMU in the vehicle's plant SSP (in a child process)
and returns its metrics, failures and series; the plant SSP is cached per session under pytest's
temporary directory. Example (docs/cil.md):

    from raybot_fmu.cil import Scenario, Thresholds

    def test_my_controller_holds_heading(cil_run):
        s = Scenario("hold", "0.1 m/s, heading 0", 5.0, "heading", (("speed_ref", 0.0, 0.1),), 1.0, 0.05,
                     Thresholds(rms_error=0.2))
        result = cil_run("build/MyController.fmu", s)
        assert result.passed, result.failures
"""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def cil_cache(tmp_path_factory) -> Path:
    """The session's FMU build cache for the plant SSPs."""
    return tmp_path_factory.getbasetemp() / "raybot_cil_cache"


@pytest.fixture
def cil_run(cil_cache):
    from .runner import run_suite
    from .scenarios import scenario as by_name

    def run(controller_fmu, scenario, vehicle: str = "raybot_tail"):
        s = by_name(scenario) if isinstance(scenario, str) else scenario
        results, skipped = run_suite(Path(controller_fmu), vehicle, [s], jobs=1, cache_dir=cil_cache)
        if skipped:
            pytest.skip(f"scenario '{s.name}' on {vehicle}: {skipped[0][1]}")
        return results[0]
    return run
