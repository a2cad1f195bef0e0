"""orchestration/validation_tables.py: docs/validation.md's tables rewritten from the commands they show (a
tiny sweep really runs; the table makers are checked on CSV files of known content)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from raybot_fmu import cli

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("validation_tables", ROOT / "orchestration" / "validation_tables.py")
vt = sys.modules.setdefault("validation_tables", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(vt)


def write_csv(path: Path, columns: dict) -> None:
    np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns), comments="")


def test_doc_has_one_block_per_table_and_each_command_parses():
    text = (ROOT / "docs" / "validation.md").read_text()
    for name, table in vt.TABLES.items():
        assert text.count(f"<!-- validation_tables.py {name} -->") == 1
        assert text.count(f"<!-- /validation_tables.py {name} -->") == 1
        cli.build_parser().parse_args([*table.command, "--out", "x"])  # a bad option would exit 2


def test_fig10_command_uses_the_cli_defaults_of_the_sweep():
    command = vt.TABLES["fig10"].command
    defaults = cli.build_parser().parse_args(["sweep", "tailbeat"])
    assert float(command[command.index("--stop-time") + 1]) == defaults.stop_time == 30.0
    assert float(command[command.index("--window") + 1]) == defaults.window == 10.0


def test_replace_block_rewrites_only_between_its_markers():
    text = "intro\n<!-- validation_tables.py fig5 -->\nold table\n<!-- /validation_tables.py fig5 -->\nend\n"
    assert vt.replace_block(text, "fig5", "new\n") == \
        "intro\n<!-- validation_tables.py fig5 -->\nnew\n<!-- /validation_tables.py fig5 -->\nend\n"
    with pytest.raises(SystemExit, match="no block '<!-- validation_tables.py fig10 -->'"):
        vt.replace_block(text, "fig10", "new\n")


def test_fig5_table_fits_the_power_law_over_the_steady_level_glides_only(tmp_path):
    angle = np.array([20.0, 40.0, 80.0, 60.0, 70.0])
    speed = 0.3 * angle ** -0.1
    speed[3] = 0.5  # an unsteady glide off the law: not fitted
    speed[4] = 1.1  # a steady nose-down dive (pitch 70 deg) off the law: not fitted
    write_csv(tmp_path / "glide.csv", {"ballast_x_m": [0.1, 0.05, 0.0, 0.12, 0.08], "glide_angle_deg": angle,
                                       "glide_speed_m_s": speed, "pitch_deg": [1, 2, 3, 30, 70],
                                       "steady": [1, 1, 1, 0, 1], "level": [1, 1, 1, 0, 0]})
    table = vt.fig5_table(tmp_path)
    assert f"| 0.05 | 40.0 | {0.3 * 40 ** -0.1:.3f} | 2.0 | glide |" in table
    assert "| 0.12 | 60.0 | 0.500 | 30.0 | not steady |" in table and "| 0.08 | 70.0 | 1.100 | 70.0 | dive |" in table
    assert "over the 3 steady glides with the disc level (|pitch| < 10°; 20–80°): U = 0.300 θ^-0.100" in table
    assert "rms residual 0.0 %" in table


def test_fig11_table_reports_distances_heading_and_ranges(tmp_path):
    t = np.linspace(0, 30, 7)
    write_csv(tmp_path / "maneuver_turn.csv", {"time": t, "x": 0.2 * t + 1, "y": 0.01 * t, "z": -0.3 - 0.01 * t,
                                              "roll_deg": np.sin(t), "pitch_deg": -t / 10, "yaw_deg": -t})
    table = vt.fig11_table(tmp_path)
    assert "| turn | 6.00 | 0.300 | -30.0 | -30.0 … 0.0 | 0.300 … 0.600 | -3.0 … 0.0 | -1.0 … 0.9 |" in table
    assert "straight" not in table and "dive" not in table  # only the manoeuvres that ran


def test_regenerate_runs_the_command_and_writes_its_table_and_figure(tmp_path):
    doc = tmp_path / "validation.md"
    (tmp_path / "img").mkdir()
    doc.write_text("# doc\n<!-- validation_tables.py tiny -->\nstale\n<!-- /validation_tables.py tiny -->\nafter\n")
    tiny = vt.Table("tiny", ("sweep", "tailbeat", "raybot_tail", "--freqs", "2", "--stop-time", "1", "--window",
                             "0.5", "--step-size", "0.005", "--jobs", "1", "--no-progress"), vt.fig10_table,
                    (("tailbeat_sweep.png", "fig_tiny.png"),))
    vt.regenerate(doc, [tiny], tmp_path / "runs")
    text = doc.read_text()
    command = " ".join(tiny.command) + f" --out {tmp_path / 'runs' / 'tiny'}"
    assert text.startswith(f"# doc\n<!-- validation_tables.py tiny -->\n`raybot-fmu {command}` (")
    assert text.endswith("<!-- /validation_tables.py tiny -->\nafter\n") and "stale" not in text
    made = tmp_path / "runs" / "tiny" / "tailbeat_sweep.png"
    assert (tmp_path / "img" / "fig_tiny.png").read_bytes() == made.read_bytes()
    row = vt.read_csv(tmp_path / "runs" / "tiny" / "tailbeat_sweep.csv")
    assert (f"| 2 | {row['tail_amplitude_m'][0]:.3f} | {row['cruise_speed_m_s'][0]:.3f} | "
            f"{row['strouhal'][0]:.2f} |") in text
