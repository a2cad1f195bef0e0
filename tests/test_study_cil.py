"""The CIL suite as a study table: one row per scenario x controller (metrics, PASS/FAIL, status, error), a
scenario whose co-simulation fails recorded without stopping the others, a second run resumed from the table
(series from the kept trajectories), another controller's rows added by the `cil` command, `raybot-fmu plot` on the
table. Controller: raybot_tail's own
TailbeatController.fmu (native, from the build cache); scenario: the 15 s saturation run."""

import shutil
from dataclasses import replace

import numpy as np
import pytest

from raybot_fmu.cil.runner import run_suite
from raybot_fmu.cil.scenarios import scenario
from raybot_fmu.cli import main
from raybot_fmu.study.table import read_table


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    assert main(["build", "raybot_tail", "--out", str(out)]) == 0
    return out / "TailbeatController.fmu"


def test_cil_rows_go_into_a_study_table_a_failed_scenario_stops_nothing_and_a_rerun_resumes(controller, tmp_path):
    # a run of 1e9 s makes more communication steps than our master's bound: its co-simulation fails at once
    forever = replace(scenario("saturation"), name="forever", duration=1e9)
    table = tmp_path / "cil.parquet"
    (ok, bad), skipped = run_suite(controller, "raybot_tail", [scenario("saturation"), forever], jobs=2, table=table)
    assert not skipped and ok.passed and not ok.from_table and ok.series["time"][-1] == pytest.approx(15.0)
    assert bad.error.startswith("CilError: scenario 'forever': the co-simulation failed") and not bad.passed
    rows = read_table(table)
    assert [(r["scenario"], r["controller"], r["status"]) for r in rows] == \
        [("saturation", "TailbeatController.fmu", "ok"), ("forever", "TailbeatController.fmu", "failed")]
    assert rows[0]["passed"] is True and rows[0]["rms_error"] == ok.metrics["rms_error"] and rows[0]["failures"] == ""
    assert rows[1]["error"] == bad.error and rows[1]["rms_error"] is None
    (again, bad_again), _ = run_suite(controller, "raybot_tail", [scenario("saturation"), forever], jobs=2,
                                      table=table)
    assert again.from_table and again.metrics == ok.metrics and again.passed
    assert np.array_equal(again.series["command"], ok.series["command"])  # from its kept trajectory
    assert bad_again.error.startswith("CilError: scenario 'forever'") and not bad_again.from_table  # retried
    assert read_table(table)[0] == rows[0]  # the row found in the table, not run again
    other = shutil.copy(controller, tmp_path / "Other.fmu")  # another controller: rows of its own in the table
    assert main(["cil", "raybot_tail", str(other), "--scenarios", "saturation", "--out", str(tmp_path)]) == 0
    assert [(r["scenario"], r["controller"]) for r in read_table(table)] == \
        [("saturation", "TailbeatController.fmu"), ("forever", "TailbeatController.fmu"), ("saturation", "Other.fmu")]
    assert (tmp_path / "cil_saturation.png").is_file()
    assert main(["plot", str(table), "--x", "scenario", "--y", "rms_error", "--hue", "controller",
                 "--out", str(tmp_path)]) == 0
    assert (tmp_path / "plot_rms_error_vs_scenario_by_controller.png").is_file()
