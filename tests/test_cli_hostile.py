"""Bad input to the command line and to our master (issues 11 and 12): every subcommand's mistakes end in one
line 'raybot-fmu: error: ...' and exit status 2, in-process through cli.main (nothing runs, no FMU binary
is loaded); a corpus of malformed SSPs generated from a good one; a killed master leaves no temp folder."""

import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from raybot_fmu import cli
from raybot_fmu.components import components_for, vehicle_file
from raybot_fmu.fmi import master
from raybot_fmu.fmi.build import ensure_system
from raybot_fmu.fmi.ssp import SSD_NAME, SspError, read_ssp


@pytest.fixture(scope="module")
def ssp(tmp_path_factory) -> Path:
    """The pendulum's SSP (hydro + dynamics FMUs), built into a cache of this module."""
    path, spec = vehicle_file("pendulum")
    return ensure_system(path, components_for(spec), cache_dir=tmp_path_factory.mktemp("fmu_cache"))


def one_error_line(capsys, status) -> str:
    out = capsys.readouterr()
    assert status == 2, out
    assert "Traceback" not in out.err
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("raybot-fmu: error: "), out.err
    return lines[0]


BAD_ARGUMENTS = [
    (["run", "pendulum", "--stop-time", "0"], "run: argument --stop-time: must be positive, got '0'"),
    (["run", "pendulum", "--stop-time", "-1"], "must be positive, got '-1'"),
    (["run", "pendulum", "--stop-time", "inf"], "must be finite, got 'inf'"),
    (["run", "pendulum", "--stop-time", "nan"], "must be finite, got 'nan'"),
    (["run", "pendulum", "--step-size", "0"], "argument --step-size: must be positive, got '0'"),
    (["run", "pendulum", "--stop-time", "1e-5"], "--stop-time 1e-05 s is shorter than one step of 0.001 s"),
    (["run", "pendulum", "--stop-time", "0.005"], "shorter than one output interval of 0.01 s"),
    (["run", "pendulum", "--stop-time", "10", "--step-size", "1e-300"], "more than the bound 10000000"),
    (["run", "pendulum", "--out", "{file}"], "exists and is not a folder"),
    (["run", "pendulm"], "did you mean 'pendulum'?"),
    (["run", "{tmp}/missing.toml"], "missing.toml: [file]: no such file"),
    (["build", "pendulum", "--out", "{file}"], "exists and is not a folder"),
    (["build", "pendulum", "--out", "{tmp}/b", "--step-size", "-0.1"], "must be positive, got '-0.1'"),
    (["build", "pendulum", "--out", "{tmp}/b", "--step-size", "100"], "more than 10000 internal steps of 0.001 s"),
    (["design", "lqr", "raybot_tail", "--out", "{file}"], "exists and is not a folder"),
    (["design", "lqr"], "design: the following arguments are required: vehicle"),
    (["design", "pid", "raybot_tail"], "invalid choice: 'pid'"),
    (["design", "lqr", "raybot_tail", "--vehicle", "raybot_full"], "two vehicles, 'raybot_tail' and --vehicle"),
    (["design", "lqr", "--vehicle", "raybot_tail", "--out", "{tmp}/no/x.casadi"], "the folder '{tmp}/no' of"),
    (["cil", "raybot_tail", "{tmp}/missing.fmu"], "cil: '{tmp}/missing.fmu': no such file"),
    (["cil", "raybot_tail"], "cil: the controller FMU is missing"),
    (["cil", "raybot_tail", "{file}", "--out", "{file}"], "exists and is not a folder"),
    (["cil", "{tmp}/missing.fmu", "--vehicle", "raybot_tail"], "missing.fmu': no such file"),
    (["cil", "raybot_tail", "{file}", "--jobs", "0"], "must be at least 1, got '0'"),
    (["simulate", "{tmp}/missing.ssp"], "missing.ssp: no such file"),
    (["simulate", "{ssp}", "--out", "{file}"], "exists and is not a folder"),
    (["simulate", "{ssp}", "--out", "{tmp}/no/x.csv"], "the folder '{tmp}/no' of"),
    (["simulate", "{ssp}", "--step-size", "0"], "must be positive, got '0'"),
    (["simulate", "{ssp}", "--stop-time", "inf"], "must be finite, got 'inf'"),
    (["simulate", "{ssp}", "--stop-time", "10", "--step-size", "1e-300", "--out", "{tmp}/o"],
     "step size: 1e-300 s makes 1e+301 communication steps over 10 s, more than the bound 10000000"),
    (["simulate", "{ssp}", "--order", "dynamics", "--out", "{tmp}/o"], "must list each component once"),
    (["simulate", "{ssp}", "--parameters", "{tmp}/missing.ssv"], "missing.ssv': no such file"),
    (["simulate", "{ssp}", "--parameters", "{file}", "--out", "{tmp}/o"], "not well-formed XML"),
    (["swim", "pendulum"], "pendulum: has no tail ([actuator]) to swim with"),
    (["swim", "raybot_tail", "--stop-time", "0"], "must be positive, got '0'"),
    (["swim", "raybot_tail", "--out", "{file}"], "exists and is not a folder"),
    (["swim", "raybot_tail", "--stop-time", "1", "--step-size", "20"], "holds fewer than 10 communication steps"),
    (["sweep", "tailbeat", "--freqs", "0,1"], "argument --freqs: must be positive, got '0'"),
    (["sweep", "tailbeat", "--freqs", "a,1"], "expected a number, got 'a'"),
    (["sweep", "tailbeat", "--window", "40"], "--window 40 s is longer than --stop-time 30 s"),
    (["sweep", "tailbeat", "--stop-time", "5"], "--window 10 s is longer than --stop-time 5 s"),
    (["sweep", "tailbeat", "raybot_tail", "--out", "{file}"], "exists and is not a folder"),
    (["sweep", "tailbeat", "--jobs", "0"], "must be at least 1"),
    (["glide", "--ballast-x", "nan"], "must be finite, got 'nan'"),
    (["glide", "--stop-time", "-1"], "must be positive, got '-1'"),
    (["glide", "--duration", "-1"], "must be positive, got '-1'"),
    (["maneuvers", "--names", "loop"], "--names: unknown manoeuvre 'loop' (known: straight, turn, dive)"),
    (["study", "raybot_tail", "--out", "{file}"], "study: argument --out: '{file}' exists and is not a folder"),
    (["plot", "{file}", "--x", "a", "--y", "b", "--out", "{file}"], "plot: argument --out: '{file}' exists and is not"),
    (["movie", "{file}", "--out", "{file}"], "movie: argument --out: '{file}' exists and is not a folder"),
    (["docs", "nothing"], "invalid choice: 'nothing'"),
    (["fly"], "invalid choice: 'fly'"),
    ([], "the following arguments are required: COMMAND"),
]


@pytest.mark.parametrize("args, fragment", BAD_ARGUMENTS, ids=[" ".join(a)[:60] or "nothing" for a, _ in BAD_ARGUMENTS])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, ssp, args, fragment):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("not xml <")
    fill = {"tmp": str(tmp_path), "file": str(tmp_path / "file"), "ssp": str(ssp)}
    loaded = master.FMUS_LOADED[0]
    status = cli.main([a.format(**fill) for a in args])
    assert fragment.format(**fill) in one_error_line(capsys, status)
    assert master.FMUS_LOADED[0] == loaded  # refused before any FMU binary was loaded
    assert not list(tmp_path.glob("b")) and not list(tmp_path.rglob("*.csv*"))  # nothing written


# ---- a corpus of malformed SSPs, generated from the good one ---------------------------------------------

def _rewrite(good: Path, bad: Path, ssd=lambda text: text, members=lambda m: m) -> Path:
    with zipfile.ZipFile(good) as z:
        files = {n: z.read(n) for n in z.namelist()}
    files[SSD_NAME] = ssd(files[SSD_NAME].decode()).encode()
    with zipfile.ZipFile(bad, "w") as z:
        for name, data in members(files).items():
            z.writestr(name, data)
    return bad


def _sub(old, new, count=1):
    def edit(text):
        assert old in text, old
        return text.replace(old, new, count)
    return edit


HYDRO = 'name="hydro" type="application/x-fmu-sharedlibrary" source="resources/HydrodynamicLoads.fmu"'
WIRE = 'startElement="dynamics" startConnector="bob.r[1]" endElement="hydro" endConnector="bob.r[1]"'
CORPUS = {
    "traversing element name": (dict(ssd=_sub('name="hydro"', 'name="../../../../x"')),
                                "component '../../../../x': not an element name"),
    "absolute source": (dict(ssd=_sub('source="resources/HydrodynamicLoads.fmu"', 'source="/etc/hostname"')),
                        "component 'hydro': source '/etc/hostname' is not a relative path inside the archive"),
    "climbing source": (dict(ssd=_sub('source="resources/HydrodynamicLoads.fmu"', 'source="resources/../../x.fmu"')),
                        "source 'resources/../../x.fmu' is not a relative path inside the archive"),
    "URI source": (dict(ssd=_sub('source="resources/HydrodynamicLoads.fmu"', 'source="file:///tmp/x.fmu"')),
                   "is not a relative path inside the archive"),
    "no source": (dict(ssd=_sub(HYDRO, 'name="hydro" type="application/x-fmu-sharedlibrary"')),
                  "component 'hydro': no source"),
    "source not in archive": (dict(ssd=_sub("resources/HydrodynamicLoads.fmu", "resources/Nope.fmu")),
                              "component 'hydro': source 'resources/Nope.fmu' is not in the archive"),
    "duplicate element names": (dict(ssd=_sub('name="dynamics"', 'name="hydro"')),
                                "component 'hydro': duplicate element name"),
    "unnamed element": (dict(ssd=_sub('name="hydro" ', '')), "component #1: no name"),
    "no ssd:System": (dict(ssd=lambda t: re.sub(r"ssd:System\b", "ssd:Systen", t)), "no ssd:System element"),
    "not well-formed XML": (dict(ssd=lambda t: t[: len(t) // 2]), "SystemStructure.ssd: not well-formed XML"),
    "no SystemStructure.ssd": (dict(members=lambda m: {k: v for k, v in m.items() if k != SSD_NAME}),
                               "source 'SystemStructure.ssd' is not in the archive"),
    "corrupt FMU": (dict(members=lambda m: {**m, "resources/HydrodynamicLoads.fmu": b"PK\x03\x04 garbage"}),
                    "component 'hydro': source 'resources/HydrodynamicLoads.fmu' is not a usable FMU"),
    "unknown element in a connection": (dict(ssd=_sub(WIRE, WIRE.replace('endElement="hydro"', 'endElement="hydra"'))),
                                        "connection dynamics.bob.r[1] -> hydra.bob.r[1]: unknown element 'hydra'"),
    "unknown port in a connection": (dict(ssd=_sub(WIRE, WIRE.replace('endConnector="bob.r[1]"', 'endConnector="nope"'))),
                                     "connection dynamics.bob.r[1] -> hydro.nope: 'nope' is not an input of hydro's FMU"),
    "connection from an input": (dict(ssd=_sub(WIRE, WIRE.replace('startConnector="bob.r[1]"', 'startConnector="bob.F[1]"'))),
                                 "'bob.F[1]' is not an output of dynamics's FMU"),
    "two connections into one input": (dict(ssd=_sub(WIRE, WIRE + " />\n<ssd:Connection " + WIRE)),
                                       "input 'hydro.bob.r[1]' is already fed by dynamics.bob.r[1]"),
    "incomplete connection": (dict(ssd=_sub(WIRE, WIRE.replace('endElement="hydro" ', ''))),
                              "startElement, startConnector, endElement and endConnector are required"),
    "infinite stop time": (dict(ssd=lambda t: re.sub(r'stopTime="[^"]*"', 'stopTime="inf"', t)),
                           "ssd:DefaultExperiment: stopTime 'inf' is not finite"),
    "non-numeric step": (dict(ssd=lambda t: re.sub(r'baseStepSize="[^"]*"', 'baseStepSize="fast"', t)),
                         "osp:FixedStepAlgorithm: baseStepSize 'fast' is not a number"),
    "parameter set outside the archive": (dict(ssd=_sub('source="resources/pendulum.ssv"', 'source="../pendulum.ssv"')),
                                          "ssd:System ssd:ParameterBinding: source '../pendulum.ssv' is not a relative path"),
    "non-numeric parameter": (dict(ssd=lambda t: re.sub(r'(<ssv:Real value=")[^"]*', r"\1abc", t, count=1)),
                              "component 'hydro': parameter 'water_density': value 'abc' is not a number"),
    "NaN parameter": (dict(ssd=lambda t: re.sub(r'(<ssv:Real value=")[^"]*', r"\1nan", t, count=1)),
                      "value nan is not finite"),
    "not a zip": (None, "archive: not a readable zip archive"),
}


@pytest.mark.parametrize("case", list(CORPUS))
def test_malformed_ssp_is_one_line_naming_file_element_and_what(tmp_path, capsys, monkeypatch, ssp, case):
    edits, fragment = CORPUS[case]
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(work))  # where the master would make its raybot_master_*
    bad = tmp_path / "bad.ssp"
    if edits is None:
        bad.write_bytes(b"not a zip at all")
    else:
        _rewrite(ssp, bad, **edits)
    before = set(tmp_path.parent.iterdir())
    loaded = master.FMUS_LOADED[0]
    status = cli.main(["simulate", str(bad), "--out", str(tmp_path / "o")])
    line = one_error_line(capsys, status)
    assert line.startswith(f"raybot-fmu: error: {bad}: ") and fragment in line, line
    assert master.FMUS_LOADED[0] == loaded and not list(tmp_path.rglob("*.csv*"))
    assert set(tmp_path.parent.iterdir()) == before  # nothing written beside the work folder
    assert list(work.iterdir()) == []  # the master's temporary folder (if any) is gone


def test_read_ssp_accepts_the_good_one(ssp):
    system = read_ssp(ssp)
    assert [n for n, _ in system.components] == ["hydro", "dynamics"] and system.connections


def test_csv_rows_are_streamed_not_kept(tmp_path):
    """The recorder writes each row at once and holds none (the master's memory does not grow with the run)."""
    path = tmp_path / "rows.csv"
    with master._CsvRows(path, ["a.x", "a.v"]) as rows:
        for k in range(1000):
            rows.write(k * 1e-3, np.array([k, -k], dtype=float))
        rows.file.flush()
        assert (tmp_path / "rows.csv.part").stat().st_size > 1000 * 6 and not path.exists()
        assert not any(isinstance(v, list) for v in vars(rows).values())
    lines = path.read_text().splitlines()
    assert lines[0] == "time,a.x,a.v" and lines[-1] == "0.999,999,-999" and len(lines) == 1001


def test_failed_run_leaves_no_partial_csv(tmp_path):
    path = tmp_path / "rows.csv"
    with pytest.raises(SspError):
        with master._CsvRows(path, ["a"]) as rows:
            rows.write(0.0, np.zeros(1))
            raise SspError("stop")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_killed_master_leaves_no_temp_folder_and_streams_its_csv(tmp_path, ssp, sig):
    """A real run in a child process, stopped by a signal while stepping: the raybot_master_* folder is
    removed, the exit status is 128 + the signal and the partial CSV is not left behind."""
    work = tmp_path / "tmp"
    work.mkdir()
    out = tmp_path / "o" / "simulate.csv"
    env = dict(os.environ, TMPDIR=str(work))
    child = subprocess.Popen([sys.executable, "-m", "raybot_fmu.cli", "simulate", str(ssp), "--stop-time", "600",
                              "--out", str(out.parent), "--no-progress"], env=env, stderr=subprocess.PIPE, text=True)
    part = out.with_name(out.name + ".part")
    deadline = time.monotonic() + 120
    while not (part.exists() and part.stat().st_size > 20_000) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert list(work.glob("raybot_master_*")), "the run did not start"
    child.send_signal(sig)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 128 + sig, err
    assert "Traceback" not in err and "interrupted" in err
    assert list(work.iterdir()) == [] and not part.exists() and not out.exists()


def test_simulate_out_into_a_missing_folder_creates_it(tmp_path, ssp):
    """`--out` names a folder: a missing one (and its parents) is made before the run, so the run's CSV lands
    in it (the command loads FMUs and ends its process: a child process)."""
    out = tmp_path / "new" / "deeper"
    done = subprocess.run([sys.executable, "-m", "raybot_fmu.cli", "simulate", str(ssp), "--stop-time", "0.01",
                           "--out", str(out), "--no-progress"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["simulate.csv"] and f"wrote {out / 'simulate.csv'}" in done.stdout
