"""CIL with real FMUs: contract refusal before any simulation, the --controller build check, and one short
scenario with the CasadiController.fmu through the pytest fixture (the FMUs run in child processes)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from raybot_fmu.cil import Scenario, Thresholds
from raybot_fmu.cil.pytest_plugin import cil_cache, cil_run  # noqa: F401  (the plugin's fixtures)
from raybot_fmu.cil.runner import run_suite
from raybot_fmu.cli import main
from raybot_fmu.components import vehicle_file
from raybot_fmu.control import ContractError

VEHICLE = "raybot_tail"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("casadi_build")
    assert main(["build", VEHICLE, "--controller", "lqr", "--out", str(out)]) == 0
    return out


def test_foreign_fmu_breaking_the_contract_is_refused_listing_everything(built):
    with pytest.raises(ContractError) as error:  # only the modelDescription is read: nothing is simulated
        run_suite(built / "RigidBodyDynamics.fmu", VEHICLE)
    text = str(error.value)
    assert "missing output 'servo_command'" in text and "'disc.q[1]' has causality 'output'" in text
    assert "missing input 'heading_ref'" in text and len(error.value.problems) >= 7


def test_build_refuses_a_misfit_casadi_file(tmp_path, capsys):
    x = ca.SX.sym("x", 2)
    ca.Function("f", [x], [x], ["measurements"], ["commands"]).save(str(tmp_path / "f.casadi"))
    assert main(["build", VEHICLE, "--controller", str(tmp_path / "f.casadi"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "inputs are named ['measurements']" in err and "input 0 'measurements' is 2x1, the contract needs 9x1" in err


def test_casadi_controller_in_the_loop(built, cil_run):
    s = Scenario("short", "0.6 s from rest", 0.6, "heading", (("speed_ref", 0.0, 0.12), ("heading_ref", 0.3, 0.3)),
                 0.3, 0.05, Thresholds(rms_error=1.0))
    result = cil_run(built / "CasadiController.fmu", s, VEHICLE)
    assert result.passed, result.failures
    c = result.series["command"]
    assert np.all(np.isfinite(c)) and np.ptp(c) > 0.05  # the tail beats: the Function runs inside the FMU
    assert result.metrics["violations"] == 0.0


def test_build_with_controller_refuses_a_vehicle_without_identified_model_before_writing(tmp_path, capsys):
    source = vehicle_file(VEHICLE)[0]
    text = source.read_text().replace(f'name = "{VEHICLE}"', 'name = "raybot_unidentified"', 1)
    (tmp_path / "raybot_unidentified.toml").write_text(text)
    out = tmp_path / "o"
    assert main(["build", str(tmp_path / "raybot_unidentified.toml"), "--controller", "--out", str(out)]) == 2
    assert "no identified averaged model for vehicle 'raybot_unidentified'" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())  # refused before any FMU was written
