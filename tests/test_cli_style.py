"""One command-line style (issue 12): the vehicle positional, `--out DIR` a folder whose files the command names,
`--stop-time`, progress only on a terminal, `--version`, a top-level help that is a user's guide; the old
spellings (`--vehicle`, `--duration`, `--out FILE`, cil's CONTROLLER --vehicle V) still work with one note each.
Parsing only, except the `run` and `design` tests, which run the command."""

import re
import shlex
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from raybot_fmu import cli


def parsed(argv: list[str]):
    """The arguments as a handler receives them (parse, then cli._settle)."""
    args = cli.build_parser().parse_args(argv)
    cli._settle(args)
    return args


# every command on one vehicle: (argv prefix, the command's default vehicle or None when it must be given)
VEHICLE_COMMANDS = [(["run"], None), (["build"], None), (["design", "lqr"], None), (["swim"], "raybot_full"),
                    (["sweep", "tailbeat"], "raybot_tail"), (["glide"], "raybot_full"), (["maneuvers"], None)]


@pytest.mark.parametrize("prefix, default", VEHICLE_COMMANDS, ids=[" ".join(p) for p, _ in VEHICLE_COMMANDS])
def test_vehicle_is_positional_and_out_a_folder_defaulting_to_out(prefix, default):
    args = parsed([*prefix, "raybot_tail"])
    assert args.vehicle == "raybot_tail" and args.out == Path("out")
    assert parsed([*prefix, "raybot_tail", "--out", "results/x"]).out == Path("results/x")
    if default is not None:
        assert parsed(prefix).vehicle == default


def test_cil_takes_vehicle_then_controller(tmp_path):
    fmu = tmp_path / "C.fmu"
    fmu.write_bytes(b"")
    args = parsed(["cil", "raybot_tail", str(fmu)])
    assert (args.vehicle, args.controller, args.out) == ("raybot_tail", str(fmu), Path("out"))


@pytest.mark.parametrize("argv, attribute, value", [
    (["sweep", "tailbeat", "--vehicle", "raybot_full"], "vehicle", "raybot_full"),
    (["glide", "--vehicle", "raybot_tail"], "vehicle", "raybot_tail"),
    (["maneuvers", "--vehicle", "raybot_dive"], "vehicle", "raybot_dive"),
    (["design", "mpc", "--vehicle", "raybot_tail"], "vehicle", "raybot_tail"),
    (["sweep", "tailbeat", "--duration", "12"], "stop_time", 12.0),
    (["glide", "--duration", "7"], "stop_time", 7.0),
    (["maneuvers", "--duration", "3"], "stop_time", 3.0),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_deprecated_option_sets_the_new_one_with_a_note(argv, attribute, value):
    args = parsed(argv)
    assert getattr(args, attribute) == value
    old = next(a for a in argv if a.startswith("--"))
    assert args.notes == [f"{old} is deprecated: " + ("use --stop-time" if old == "--duration"
                                                      else "give the vehicle positionally")]


def test_deprecated_cil_order_controller_then_vehicle_option(tmp_path):
    fmu = tmp_path / "C.fmu"
    fmu.write_bytes(b"")
    args = parsed(["cil", str(fmu), "--vehicle", "raybot_tail"])
    assert (args.vehicle, args.controller) == ("raybot_tail", str(fmu)) and len(args.notes) == 1


@pytest.mark.parametrize("argv, name", [(["simulate", "x.ssp"], "simulate.csv"), (["design", "lqr", "raybot_tail"],
                                                                                  "lqr.casadi")])
def test_out_names_the_file_inside_the_folder_or_deprecated_file_name(tmp_path, argv, name):
    args = parsed([*argv, "--out", str(tmp_path / "o")])
    assert cli._out_file(args, name) == tmp_path / "o" / name and (tmp_path / "o").is_dir()
    assert "notes" not in args
    legacy = tmp_path / f"mine{Path(name).suffix}"
    args = parsed([*argv, "--out", str(legacy)])
    assert cli._out_file(args, name) == legacy
    assert args.notes == [f"--out {legacy}: a file name is deprecated, --out names a folder (the file is named by "
                          f"the command)"]


@pytest.mark.parametrize("argv", [["simulate", "x.ssp"], ["swim"], ["sweep", "tailbeat"], ["glide"], ["maneuvers"]],
                         ids=" ".join)
@pytest.mark.parametrize("terminal", [True, False])
def test_progress_defaults_to_stdout_being_a_terminal_and_can_be_forced(monkeypatch, argv, terminal):
    monkeypatch.setattr(sys.stdout, "isatty", lambda: terminal)
    assert parsed(argv).progress is terminal
    assert parsed([*argv, "--progress"]).progress is True
    assert parsed([*argv, "--no-progress"]).progress is False


def test_version_prints_the_installed_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"raybot-fmu {version('raybot_fmu')}"


def test_top_level_help_is_a_guide_whose_examples_parse(capsys):
    assert cli.main(["--help"]) == 0
    text = capsys.readouterr().out
    workflow = text[text.index("typical workflow:"):].splitlines()[1:]
    commands = [shlex.split(line.split("#")[0])[1:] for line in workflow if line.strip()]
    assert [c[0] for c in commands] == ["run", "build", "simulate", "swim", "sweep"]
    for argv in commands:
        cli.build_parser().parse_args(argv)  # a bad example would exit 2
    assert "raybot_full" in text and "--out DIR" in text


def test_every_raybot_fmu_command_of_the_readme_parses():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    commands = [shlex.split(line.split("  #")[0])[1:] for block in blocks for line in block.splitlines()
                if line.startswith("raybot-fmu ")]
    assert len(commands) >= 8 and {c[0] for c in commands} >= {"sweep", "glide", "build", "simulate", "cil"}
    for argv in commands:
        args = cli.build_parser().parse_args(argv)  # a bad example would exit 2
        if args.command != "cil":  # cil's controller FMU exists only after the build above it
            cli._settle(args)
        assert "notes" not in args, argv  # no deprecated spelling


def test_run_writes_run_csv_and_png_into_the_out_folder(tmp_path, capsys):
    assert cli.main(["run", "pendulum", "--stop-time", "0.05", "--out", str(tmp_path / "o")]) == 0
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["run.csv", "run.png"]
    assert f"wrote {tmp_path / 'o' / 'run.csv'} and {tmp_path / 'o' / 'run.png'}" in capsys.readouterr().out


def test_design_with_the_old_spellings_writes_the_named_file_and_two_notes(tmp_path, capsys):
    target = tmp_path / "mine.casadi"
    assert cli.main(["design", "lqr", "--vehicle", "raybot_tail", "--out", str(target)]) == 0
    assert target.stat().st_size > 0 and list(tmp_path.iterdir()) == [target]
    notes = capsys.readouterr().err.strip().splitlines()
    assert len(notes) == 2 and all(n.startswith("raybot-fmu: note: ") for n in notes)
