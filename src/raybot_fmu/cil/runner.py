"""Controller-in-the-loop runner: a controller FMU in the vehicle's plant SSP, scenario by scenario.

The plant is the vehicle's own .ssp (built on demand, cached); our master runs it with the
`controller` element replaced by the given FMU and the scenario's references set on its inputs; its
current (hydro.current[1..3]) and initial speed (dynamics.initial.v[1]) go in as a parameter set (.ssv).
The FMU is checked against the vehicle's controller contract first (refused before any simulation).
Each scenario is a run of the study engine (`scenario_run`, on a local or remote Dask worker, `jobs` local
workers at a time) that runs it in a child process (`child.py`: pythonfmu FMUs can abort at process exit),
the plant .ssp and the controller FMU shipped to it as bytes, and evaluates it there; with a `table`, one
row per scenario x controller (its metrics, PASS/FAIL, status, error) goes into that study table, and a
scenario already there (same scenario, vehicle, plant and controller) is not run again. A scenario whose
co-simulation fails is a result with its error; the others finish. With a live stream (`cil --live`) the
scenarios run one after another in this process instead, each child writing the bodies' poses through a pipe
to the stream (viewer/live.py), so one viewer page shows every scenario in turn. Signals: heading = yaw of the
root body (unwrapped), speed = its forward velocity, depth = -z; averaged over `AVERAGE` s (the tailbeat's
oscillation) before the metrics.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..components import components_for, vehicle_file
from ..control.contract import controller_contract, require_fmu
from ..errors import RaybotError
from ..fmi.build import ensure_system
from ..fmi.ssp import Element, ssv_xml
from ..hydro.parameters import moving_water
from ..multibody.fmu import initial_ports
from ..spatial import quat_to_euler
from ..study.engine import Run, connect, run_study
from ..vehicle.overrides import read_document
from . import metrics as mt
from .scenarios import SUITE, Scenario

AVERAGE = 1.0  # s, moving-average window of the tracked signals
OUTPUT_INTERVAL = 0.01  # s


class CilError(RaybotError):
    """A scenario could not be run (the co-simulation failed): names the scenario and the master's message."""


METRICS = ("rise_time", "settling_time", "overshoot", "rms_error", "effort", "violations")


@dataclass
class ScenarioResult:
    scenario: Scenario
    metrics: dict[str, float]
    failures: list[str]
    series: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    wall_time: float = 0.0
    error: str | None = None  # the co-simulation failed: why (no metrics, no series)
    from_table: bool = False  # found in the study table, not run again (its series from its kept trajectory)

    @property
    def passed(self) -> bool:
        return not self.failures and self.error is None


def why_not(scenario: Scenario, contract, moving_water: bool) -> str | None:
    """Why the scenario cannot run on this plant and controller (None: it can): a depth scenario needs depth-loop
    commands in the contract; a current needs the current terms, built only when the vehicle file sets a current
    or keeps it as a parameter ([environment] current_terms = true)."""
    if scenario.needs_depth and len(contract.commands) <= 1:
        return "n/a: needs depth-loop commands in the contract"
    if any(scenario.current) and not moving_water:
        return ("n/a: needs the current terms in the plant ([environment] current, or current_terms = true, in the "
                "vehicle file; still water has none)")
    return None


def applicable(scenarios: Sequence[Scenario], contract, moving_water: bool) -> tuple[list[Scenario], list[tuple]]:
    """(runnable, skipped as (scenario, reason)) for this plant and controller (`why_not`)."""
    reasons = [(s, why_not(s, contract, moving_water)) for s in scenarios]
    return [s for s, r in reasons if r is None], [(s, r) for s, r in reasons if r is not None]


def evaluate(scenario: Scenario, series: dict[str, np.ndarray], servo_travel: float, servo_rate: float) -> ScenarioResult:
    """Metrics and PASS/FAIL of one scenario from its recorded series (pure: testable without FMUs)."""
    t, y, ref, c = series["time"], series["tracked"], series["reference"], series["command"]
    y_avg = mt.moving_average(t, y, AVERAGE)
    t_s = scenario.step_time
    before = ref[np.searchsorted(t, t_s) - 1] if np.searchsorted(t, t_s) > 0 else ref[0]
    after = ref[-1]
    m: dict[str, float] = {"rms_error": mt.rms(t, y_avg - ref, t_s)}
    if abs(after - before) > 0:
        m["rise_time"] = mt.rise_time(t, y_avg, before, after, t_s)
        m["settling_time"] = mt.settling_time(t, y_avg, after, scenario.band, t_s)
        m["overshoot"] = mt.overshoot(t, y_avg, before, after, t_s)
    rate = np.gradient(c, t)
    m["effort"] = mt.rms(t, rate)  # RMS servo command rate [rad/s]
    m["violations"] = max(mt.violation_fraction(t, c, servo_travel * (1 + 1e-9)),
                          mt.violation_fraction(t, rate, servo_rate))
    failures = []
    for key, limit in vars(scenario.thresholds).items():
        if limit is not None and key in m and not m[key] <= limit:
            failures.append(f"{key} {m[key]:.3g} > {limit:g}")
    return ScenarioResult(scenario, m, failures, {**series, "tracked_average": y_avg})


def _parameter_elements(scenario: Scenario, hydro_ports, dynamics_ports) -> list[Element]:
    """The scenario's parameter overrides: the current on the hydro FMU, the initial speed on the dynamics."""
    elements = []
    if any(scenario.current):
        elements.append(Element("hydro", "", tuple(replace(p, start=scenario.current[int(p.name[-2]) - 1])
                                                   for p in hydro_ports if p.name.startswith("current["))))
    if scenario.initial_speed:
        speed = [replace(p, start=scenario.initial_speed) for p in dynamics_ports if p.name == "initial.v[1]"]
        if not speed:
            raise CilError(f"scenario '{scenario.name}': initial_speed needs a free vehicle (this one is attached "
                           "to world: its dynamics have no initial.v[1])")
        elements.append(Element("dynamics", "", tuple(speed)))
    return elements


def _config(scenario: Scenario, contract, root: str, hydro_ports, dynamics_ports, step_size: float | None) -> dict:
    """The child's configuration of one scenario (without the files: co_simulate places them)."""
    defaults = {p.name: p.start for p in contract.references}
    times = sorted({0.0} | {start for _, start, _ in scenario.references})
    schedule = {f"controller.{n}": [[tt, scenario.reference(n, tt, defaults[n])] for tt in times] for n in defaults}
    elements = _parameter_elements(scenario, hydro_ports, dynamics_ports)
    names = [f"dynamics.{root}.q[{k}]" for k in range(1, 5)] + [f"dynamics.{root}.v[1]", f"dynamics.{root}.r[3]"] + \
        [f"controller.{p.name}" for p in contract.commands]
    return {"scenario": scenario.name, "duration": scenario.duration, "schedule": schedule, "names": names,
            "parameters": ssv_xml(scenario.name, elements).decode() if elements else None,
            "output_interval": OUTPUT_INTERVAL, "step_size": step_size}


def co_simulate(cfg: dict, ssp: bytes, controller_name: str, controller: bytes, stream=None) -> dict[str, np.ndarray]:
    """One scenario's co-simulation (on any Dask worker): the child's config, the plant .ssp's bytes, the controller
    FMU's file name and bytes; child.py runs it in a fresh process in a temporary folder. With a viewer/live.py
    LiveStream `stream` (here, not on a worker), the child streams the bodies' poses to it while it runs. Returns
    the recorded arrays; raises CilError naming the scenario."""
    if stream is not None:
        print(f"{stream.spec.name}: streaming scenario '{cfg['scenario']}' to {stream.url}", flush=True)
    with tempfile.TemporaryDirectory(prefix="raybot_cil_") as tmp:
        work = Path(tmp)
        (work / "plant.ssp").write_bytes(ssp)
        (work / controller_name).write_bytes(controller)
        cfg = {**cfg, "ssp": str(work / "plant.ssp"), "controller": str(work / controller_name)}
        if cfg["parameters"] is not None:
            (work / "scenario.ssv").write_text(cfg["parameters"])
            cfg["parameters"] = str(work / "scenario.ssv")
        out, command = work / "out.npz", [sys.executable, "-m", "raybot_fmu.cil.child", str(work / "config.json")]
        if stream is None:
            (work / "config.json").write_text(json.dumps(cfg))
            stderr = subprocess.run([*command, str(out)], capture_output=True, text=True).stderr
        else:
            stderr = _streamed(command + [str(out)], cfg, work, stream)
        if not out.is_file():
            error = Path(str(out) + ".error")
            message = error.read_text() if error.is_file() else stderr[-2000:]
            raise CilError(f"scenario '{cfg['scenario']}': the co-simulation failed: {message}")
        return dict(np.load(out))


def _streamed(command: list[str], cfg: dict, work: Path, stream) -> str:
    """Run the child with a pipe for its poses (child.live_writer), handing each sample to `stream`; its stderr."""
    columns = [c for b in stream.spec.bodies for c in
               [f"dynamics.{b.name}.r[{k}]" for k in (1, 2, 3)] + [f"dynamics.{b.name}.q[{k}]" for k in (1, 2, 3, 4)]]
    read_end, write_end = os.pipe()
    (work / "config.json").write_text(json.dumps({**cfg, "live": {"fd": write_end, "rate": 1.0 / stream.period,
                                                                  "columns": columns}}))
    with open(work / "stderr.txt", "w+") as stderr:  # a file: a full stderr pipe would stall the child
        child = subprocess.Popen(command, pass_fds=(write_end,), stdout=subprocess.DEVNULL, stderr=stderr)
        os.close(write_end)
        with os.fdopen(read_end) as samples:
            for line in samples:
                values = np.array(line.split(), dtype=float)
                pose = values[1:].reshape(len(stream.spec.bodies), 7)
                stream.poses(values[0], pose[:, :3], pose[:, 3:])
        child.wait()
        stream.flush()
        stderr.seek(0)
        return stderr.read()


def _signals(raw, scenario: Scenario, cfg: dict, root: str) -> dict[str, np.ndarray]:
    t = raw["time"]
    q = np.column_stack([raw[f"dynamics.{root}.q[{k}]"] for k in range(1, 5)])
    q[np.all(q == 0, axis=1), 0] = 1.0
    tracked = {"heading": lambda: np.unwrap(quat_to_euler(q)[2]), "speed": lambda: raw[f"dynamics.{root}.v[1]"],
               "depth": lambda: -raw[f"dynamics.{root}.r[3]"]}[scenario.tracked]()
    schedule = np.array(cfg["schedule"][f"controller.{scenario.tracked}_ref"])
    reference = schedule[np.searchsorted(schedule[:, 0], t + 1e-12, side="right") - 1, 1]
    joints = [raw[k] for k in cfg["names"][7:]]  # the depth-loop joints' commands, after servo_command
    return {"time": t, "tracked": tracked, "reference": reference, "command": raw["controller.servo_command"],
            "joint_commands": np.array(joints).reshape(len(joints), t.size)}


def scenario_run(spec, plant: bytes, controller_fmu: bytes, definition: Scenario, config: dict, scenario: str,
                 controller: str, stream=None) -> tuple[dict, dict]:
    """One scenario as a study run (on a worker): co-simulated (`co_simulate`) and evaluated (`evaluate`, the
    servo limits of `spec`); returns the metrics with `passed` and the failed thresholds, and the series."""
    raw = co_simulate(config, plant, controller, controller_fmu, stream)
    servo = spec.actuator.servo
    result = evaluate(definition, _signals(raw, definition, config, spec.root), servo.travel, servo.no_load_speed)
    return ({**{m: result.metrics.get(m) for m in METRICS}, "passed": result.passed,
             "failures": "; ".join(result.failures), "cosim_wall_time_s": float(raw["wall_time"])}, result.series)


def _result(scenario: Scenario, row: dict, series: dict | None, table: Path | None) -> ScenarioResult:
    """The ScenarioResult of a scenario's study row: its series as run by this call, else (a row found in the
    table) from its trajectory file beside the table."""
    if row["status"] != "ok":
        return ScenarioResult(scenario, {}, [], error=row["error"])
    from_table = series is None
    if from_table:
        with np.load(table.parent / row["trajectory"]) as kept:
            series = dict(kept)
    metrics = {m: row[m] for m in METRICS if row.get(m) is not None}
    return ScenarioResult(scenario, metrics, row["failures"].split("; ") if row["failures"] else [], series,
                          row["cosim_wall_time_s"], from_table=from_table)


def run_suite(controller_fmu: Path, vehicle: str, scenarios: Sequence[Scenario] = SUITE, *, jobs: int = 2,
              step_size: float | None = None, cache_dir: Path | None = None,
              build: str | None = None, scheduler: str | None = None, table: Path | None = None,
              progress: bool | None = None, stream=None) -> tuple[list[ScenarioResult], list[Scenario]]:
    """Check the FMU against the contract, then run the scenarios in the plant SSP of the `build` (default
    fmi.build.default_build()), each a run of the study engine (`jobs` local workers, or the `scheduler`'s
    cluster; with a live `stream`, one after another here, streamed to it), its row in the study `table` when
    given (scenarios already there not run again: their series read from their kept trajectories); returns
    (results, skipped as (scenario, reason))."""
    if stream is not None and scheduler is not None:
        raise RaybotError("cil: --live streams scenarios run on this machine: drop --scheduler, or --live")
    path, spec = vehicle_file(vehicle)
    contract = controller_contract(path)
    require_fmu(Path(controller_fmu), contract)
    runnable, skipped = applicable(scenarios, contract, moving_water(spec.environment))
    runnable = [s.for_vehicle(-float(spec.initial.position[2]), float(spec.initial.velocity[0])) for s in runnable]
    ssp = ensure_system(path, components_for(spec), cache_dir=cache_dir, build=build)
    hydro = next(c for c in components_for(spec) if c.name == "hydro").create(path).ports
    dynamics = initial_ports(spec)
    configs = [_config(s, contract, spec.root, hydro, dynamics, step_size) for s in runnable]
    files = {"plant": ssp.read_bytes(), "controller_fmu": Path(controller_fmu).read_bytes()}
    document = read_document(vehicle)
    runs = [Run(scenario_run, document, settings={"scenario": s.name, "controller": Path(controller_fmu).name},
                files=files, arguments={"definition": s, "config": cfg, "stream": stream})
            for s, cfg in zip(runnable, configs)]
    if not runs:
        return [], skipped
    with connect(scheduler, min(len(runs), jobs)) if stream is None else nullcontext() as client:
        study = run_study(runs, client, table, keep_trajectories=True, show_progress=progress, label="CIL scenarios")
    return [_result(s, row, study.trajectories.get(row["run_id"]), table) for s, row in zip(runnable, study.rows)], \
        skipped


def table(results: Sequence[ScenarioResult], skipped: Sequence[tuple] = ()) -> str:
    """The PASS/FAIL table (metrics, then the failed thresholds)."""
    head = f"{'scenario':<14s} {'rise [s]':>9s} {'settle [s]':>10s} {'overshoot':>9s} {'RMS err':>9s} " \
           f"{'effort':>8s} {'violation':>9s}  result"
    lines = [head, "-" * len(head)]
    for r in results:
        cells = [f"{r.metrics[c]:.3g}" if c in r.metrics and math.isfinite(r.metrics[c]) else
                 ("inf" if c in r.metrics else "-") for c in METRICS]
        verdict = f"ERROR: {r.error}" if r.error else "PASS" if r.passed else "FAIL: " + "; ".join(r.failures)
        lines.append(f"{r.scenario.name:<14s} {cells[0]:>9s} {cells[1]:>10s} {cells[2]:>9s} {cells[3]:>9s} "
                     f"{cells[4]:>8s} {cells[5]:>9s}  {verdict}")
    lines += [f"{s.name:<14s} {reason}" for s, reason in skipped]
    return "\n".join(lines)


def plot(results: Sequence[ScenarioResult], out: Path, label: str) -> list[Path]:
    """One PNG per scenario with a series (not those whose co-simulation failed): tracked signal (raw, averaged,
    reference) and the servo command."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .scenarios import TRACKED
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for r in (r for r in results if r.series):
        s = r.series
        fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
        a.plot(s["time"], s["tracked"], lw=0.5, color="0.6", label="measured")
        a.plot(s["time"], s["tracked_average"], label=f"{AVERAGE:g} s average")
        a.plot(s["time"], s["reference"], "k--", label="reference")
        a.set_ylabel(f"{r.scenario.tracked} [{TRACKED[r.scenario.tracked]}]")
        a.set_title(f"{label}: {r.scenario.name} ({'PASS' if r.passed else 'FAIL'})")
        a.legend(fontsize=7)
        b.plot(s["time"], s["command"], lw=0.6, label="servo_command")
        for k, c in enumerate(s.get("joint_commands", ())):
            b.plot(s["time"], c, lw=1.0, label=f"depth joint command {k + 1}")
        b.set_ylabel("command [rad]")
        b.legend(fontsize=7)
        b.set_xlabel("time [s]")
        fig.tight_layout()
        paths.append(out / f"cil_{r.scenario.name}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
