"""The study runner: its design (grid, sample), dotted-key overrides, failed runs as rows (and in the experiment
commands), resuming a killed study from its part files, rows of other sources run again, the plot of a table. Runs
are 0.5 s swims of raybot_tail at dt = 2.5 ms."""

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from raybot_fmu.cli import main
from raybot_fmu.experiments.tailbeat import steady_swim
from raybot_fmu.study.design import DesignError, parse_sample, parse_set, runs
from raybot_fmu.study.engine import Run, connect, package_digest, run_study
from raybot_fmu.study.table import has_table, parts_folder, read_table, write_table
from raybot_fmu.vehicle.overrides import OverrideError, check_keys, read_document, spec_of

SWIM = dict(duration=0.5, window=0.25, step_size=2.5e-3)
SWIM_ARGS = [f"--set={k}={v}" for k, v in SWIM.items()]


def test_grid_ranges_lists_and_their_product():
    assert parse_set("tail_root.stiffness=0.5:2:4") == ("tail_root.stiffness", [0.5, 1.0, 1.5, 2.0])
    assert parse_set("name=straight,turn") == ("name", ["straight", "turn"])
    assert parse_set("controller.speed.enabled=true") == ("controller.speed.enabled", [True])
    points = runs([parse_set("a=1,2,3"), parse_set("b=0:1:2")])
    assert points == [{"a": a, "b": b} for a in (1, 2, 3) for b in (0.0, 1.0)]
    with pytest.raises(DesignError, match="n must be an integer >= 1"):
        parse_set("a=0:1:0")
    with pytest.raises(DesignError, match="given twice"):
        runs([parse_set("a=1"), parse_set("a=2")])


def test_sample_is_reproducible_within_its_bounds_and_crossed_with_the_grid():
    samples = [parse_sample("current=uniform(0, 0.2)"), parse_sample("k=loguniform(0.1,10)")]
    first = runs([parse_set("f=1,2")], samples, n=50, seed=1)
    assert first == runs([parse_set("f=1,2")], samples, n=50, seed=1) != runs([parse_set("f=1,2")], samples, n=50, seed=2)
    assert len(first) == 100 and [p["f"] for p in first[:4]] == [1, 2, 1, 2]
    current = np.array([p["current"] for p in first])
    k = np.array([p["k"] for p in first])
    assert current.min() >= 0 and current.max() < 0.2 and 0.1 <= k.min() and k.max() < 10
    assert np.log10(k).min() < -0.5 and np.log10(k).max() > 0.5  # log-uniform: spread over both decades
    with pytest.raises(DesignError, match="--n"):
        runs([], samples, n=0)
    with pytest.raises(DesignError, match="uniform"):
        parse_sample("k=normal(0,1)")


def test_an_override_changes_the_vehicle_and_a_misspelt_key_is_named_with_the_closest_one():
    document = read_document("raybot_tail")
    joint = lambda spec: next(j for j in spec.joints if j.name == "tail_root")
    assert joint(spec_of(document, {})).stiffness == pytest.approx((1.894,))
    assert joint(spec_of(document, {"tail_root.stiffness": 2.5})).stiffness == pytest.approx((2.5,))
    assert spec_of(document, {"controller.amplitude": 0.3}).controller.amplitude == 0.3
    with pytest.raises(OverrideError, match="'tail_root.stifness'.*did you mean 'stiffness'"):
        check_keys(document, {"tail_root.stifness": 1.0})
    with pytest.raises(OverrideError, match="'tail_rot' is neither.*did you mean 'tail_root'"):
        check_keys(document, {"tail_rot.stiffness": 1.0})
    check_keys(document, {"tail_root.stiffness": -1.0})  # a known key: a bad value fails its run, not the study


def test_the_content_hash_follows_the_content_not_the_path(tmp_path):
    source = Path(read_document("raybot_tail").source)
    copy = tmp_path / "copy.toml"
    shutil.copy(source, copy)
    assert read_document(copy).content_hash == read_document("raybot_tail").content_hash
    copy.write_text(source.read_text().replace("stiffness = 1.894", "stiffness = 1.9"))
    assert read_document(copy).content_hash != read_document("raybot_tail").content_hash


def test_study_refuses_an_unknown_key_in_one_line_before_running(tmp_path, capsys):
    assert main(["study", "raybot_tail", "--set", "tail_root.stifness=1,2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("raybot-fmu: error:") and "did you mean 'stiffness'" in err
    assert main(["study", "raybot_tail", "--set", "frequncy=1,2", "--out", str(tmp_path)]) == 2
    assert "did you mean 'frequency'" in capsys.readouterr().err
    assert main(["study", "raybot_tail", "--set", "frequency=1", "--metric", "strouhall", "--out", str(tmp_path)]) == 2
    assert "did you mean 'strouhal'" in capsys.readouterr().err
    for args, message in ((["--sample", "k.x=uniform(0,1)", "--n", "2", "--seed", "-1"], "--seed must be >= 0"),
                          (["--workers", "0"], "--workers must be at least 1"),
                          (["--set", "frequency=1:2"], "a range is start:stop:n"),
                          (["--kind", "glide", "--set", "frequency=1"], "not a setting of this kind")):
        assert main(["study", "raybot_tail", *args, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    assert main(["plot", str(tmp_path / "nothing.parquet"), "--x", "a", "--y", "b"]) == 2
    assert "nothing.parquet: no such study table" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_failing_run_is_a_row_with_its_error_and_the_others_complete_with_their_trajectories(tmp_path):
    document = read_document("raybot_tail")
    study = [Run(steady_swim, document, {"tail_root.stiffness": k}, {**SWIM, "frequency": 2.0, "amplitude": None})
             for k in (1.894, -1.0, 1.0)]
    with connect(workers=2) as client:
        result = run_study(study, client, tmp_path / "study.parquet", keep_trajectories=True)
    ok, bad, soft = result.rows
    assert (ok["status"], bad["status"], soft["status"]) == ("ok", "failed", "ok")
    assert "tail_root" in bad["error"] and "stiffness" in bad["error"] and "non-negative" in bad["error"]
    assert all(math.isfinite(r[m]) for r in (ok, soft) for m in ("tail_amplitude_m", "cruise_speed_m_s"))
    assert ok["tail_amplitude_m"] != soft["tail_amplitude_m"]  # the stiffness reached the physics
    table = read_table(tmp_path / "study.parquet")
    assert not parts_folder(tmp_path / "study.parquet").exists()  # compacted into the one table
    assert [r["run_id"] for r in table] == [r.run_id for r in study]
    assert table[1]["error"] == bad["error"] and table[1]["cruise_speed_m_s"] is None
    assert table[1]["trajectory"] is None and set(result.trajectories) == {ok["run_id"], soft["run_id"]}
    kept = np.load(tmp_path / ok["trajectory"])
    assert kept["time"][-1] == pytest.approx(SWIM["duration"]) and kept["r"].shape == (kept["time"].size, 3, 3)


# the killed study's swims: long enough (about a second each with the steps from the trace cache) that the kill
# lands while runs are still to do; with 0.5 s swims the whole study could end between two polls of the table
KILLED_SWIM_ARGS = ["--set=duration=8", "--set=window=4", "--set=step_size=0.0025"]


def _study(out: Path) -> list[str]:
    return [sys.executable, "-m", "raybot_fmu.cli", "study", "raybot_tail", "--set", "frequency=1.5,2,2.5,3",
            *KILLED_SWIM_ARGS, "--workers", "1", "--no-progress", "--out", str(out)]


def test_a_killed_study_resumes_and_runs_only_the_missing_runs(tmp_path):
    table = tmp_path / "study.parquet"
    scratch = tmp_path / "tmp"  # the killed study's temporary folders (its workers' scratch space) stay in here
    scratch.mkdir()
    first = subprocess.Popen(_study(tmp_path), start_new_session=True, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env={**os.environ, "TMPDIR": str(scratch)})
    try:
        deadline = time.monotonic() + 600
        while not has_table(table) and first.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # the study, its local cluster and its workers
        first.wait()
    parts = sorted(parts_folder(table).glob("*.json"))
    assert not table.is_file() and 1 <= len(parts) < 4  # killed before the compaction: one part per finished run
    before = read_table(table)
    assert len(before) == len(parts) and all(r["status"] == "ok" for r in before)
    assert main(["plot", str(tmp_path), "--x", "frequency", "--y", "cruise_speed_m_s", "--out", str(tmp_path)]) == 0
    second = subprocess.run(_study(tmp_path), capture_output=True, text=True, timeout=900)
    assert second.returncode == 0, second.stderr
    assert f"4 swim runs on an embedded local cluster: {len(before)} already in {table}, ran {4 - len(before)}" \
        in second.stdout
    after = read_table(table)
    assert not parts_folder(table).exists()
    assert sorted(r["frequency"] for r in after) == [1.5, 2, 2.5, 3] and all(r["status"] == "ok" for r in after)
    kept = {r["run_id"]: r for r in after}
    assert all(kept[r["run_id"]] == r for r in before)  # the same rows (wall times too): not run again


def test_a_row_made_by_other_package_sources_is_run_again_and_replaced(tmp_path):
    document = read_document("raybot_tail")
    study = [Run(steady_swim, document, settings={**SWIM, "frequency": f, "amplitude": None}) for f in (1.5, 2.0)]
    table = tmp_path / "study.parquet"
    with connect(workers=1) as client:
        first = run_study(study, client, table)
        assert [r["package_digest"] for r in first.rows] == [package_digest()] * 2
        old = [{**first.rows[0], "package_digest": "0123456789abcdef", "cruise_speed_m_s": -1.0}, first.rows[1]]
        write_table(old, table)
        second = run_study(study, client, table)
    assert (second.skipped, second.executed, second.stale) == (1, 1, 1)
    rows = read_table(table)
    assert len(rows) == 2 and rows[1] == first.rows[1]  # the row of these sources kept as it was
    assert rows[0]["package_digest"] == package_digest()
    assert rows[0]["cruise_speed_m_s"] == pytest.approx(first.rows[0]["cruise_speed_m_s"], rel=1e-12)


def test_an_experiment_command_makes_its_figure_from_the_runs_that_succeeded_and_exits_1_naming_the_failed(
        tmp_path, capsys):
    # a ballast 2e9 m forward: refused by the vehicle file's bound on any number, in its run only
    status = main(["glide", "raybot_full", "--ballast-x", "0,2e9", "--stop-time", "1", "--window", "0.5",
                   "--step-size", "0.005", "--jobs", "1", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert status == 1
    assert "raybot-fmu: failed: ballast_x=2000000000.0: VehicleFileError:" in err and "[payload 'ballast']" in err
    assert "1 of 2 glides failed" in err
    lines = (tmp_path / "glide.csv").read_text().splitlines()
    assert len(lines) == 2 and lines[1].startswith("0,")  # the header and the centred ballast's glide
    assert (tmp_path / "glide.png").read_bytes()[:4] == b"\x89PNG"


def test_an_ssv_key_reaches_the_fmus_of_the_co_simulation(tmp_path, capsys):
    # raybot_tail's controller commands 1.5 Hz; its FMU's max_frequency saturates the commanded frequency, so the
    # tail beats at min(1.5 Hz, max_frequency): measured from the tail's lateral swing, 1.006 and 1.515 Hz
    assert main(["study", "raybot_tail", "--kind", "cosim", "--set", "duration=4", "--set",
                 "ssv:controller.max_frequency=1,5", "--workers", "2", "--out", str(tmp_path)]) == 0
    assert "2 cosim runs" in capsys.readouterr().out
    slow, free = read_table(tmp_path / "study.parquet")
    assert (slow["ssv:controller.max_frequency"], free["ssv:controller.max_frequency"]) == (1, 5)
    assert slow["frequency_hz"] == pytest.approx(1.0, rel=0.02) and free["frequency_hz"] == pytest.approx(1.5, rel=0.02)
    assert slow["status"] == free["status"] == "ok" and slow["plant_hash"] == free["plant_hash"]


def test_ssv_keys_are_refused_in_one_line_where_they_name_nothing_or_cannot_apply(tmp_path, capsys):
    cases = ((["--kind", "cosim", "--set", "ssv:controller.max_frequncy=1"],
              "'ssv:controller.max_frequncy': not a parameter of the FMUs of raybot_tail.ssp"),
             (["--kind", "cosim", "--set", "ssv:controller.max_frequency=fast"], "the value 'fast' is not a number"),
             (["--set", "ssv:controller.max_frequency=1"], "only --kind cosim co-simulates"),
             (["--kind", "cosim", "--set", "tail_root.stiffness=1"], "vary their parameters as ssv:ELEMENT.VARIABLE"))
    for args, message in cases:
        assert main(["study", "raybot_tail", *args, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    assert main(["study", "raybot_tail", "--kind", "cosim", "--set", "ssv:controller.max_frequncy=1", "--out",
                 str(tmp_path)]) == 2
    assert "did you mean 'controller.max_frequency'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_plot_draws_a_metric_against_an_input_and_names_an_unknown_column(tmp_path, capsys):
    rows = [{"run_id": str(i), "vehicle": "v", "frequency": f, "k": k, "strouhal": f * k, "status": "ok"}
            for i, (f, k) in enumerate([(1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (2.0, 2.0)])]
    import pyarrow as pa
    import pyarrow.parquet as pq
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "study.parquet")
    assert main(["plot", str(tmp_path), "--x", "frequency", "--y", "strouhal", "--hue", "k", "--out", str(tmp_path)]) == 0
    png = tmp_path / "plot_strouhal_vs_frequency_by_k.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(tmp_path), "--x", "frequencyy", "--y", "strouhal"]) == 2
    assert "--x 'frequencyy': not a column" in capsys.readouterr().err
