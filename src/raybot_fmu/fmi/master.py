"""Our co-simulation master for an .ssp of FMI 2.0 co-simulation FMUs (fmpy loads the binaries).

Algorithm (fixed communication step H, t_k = t0 + k H):
  instantiate -> setupExperiment -> setReal(parameters: the .ssp's system-level .ssv, then the
  user's .ssv) -> enterInitializationMode -> exitInitializationMode -> exchange: getReal all
  outputs, setReal all connected inputs (so the first step sees consistent inputs) -> loop:
  Gauss-Seidel (default): for each component in `order`: setReal its inputs from the latest
  outputs, doStep(t_k, H), getReal its outputs — later components see this step's outputs.
  Jacobi: setReal every component's inputs from the outputs at t_k, doStep all, getReal all.
  Between the steps that record a row (every `output_interval`; every step with `observe`), getReal
  reads only the outputs that some input reads. Unconnected inputs given by `inputs(t)` are set
  before each step.
  -> terminate -> freeInstance.
Every getReal/setReal is one call per component with all its value references. A Discard,
Error or Fatal from any FMU, or a non-finite output, stops the run with a `CosimError` naming the
component, the time and the FMU's own log lines.

The steps between two recorded rows run in C (fmi/cosim_loop.py: fmi/native/cosim_loop.c, the same
calls and arithmetic, so the same bits) where a C compiler is found, else in Python (`python_steps`);
Python keeps everything around them (rows, `observe` and `inputs`: then one step at a time, signals,
progress). A stretch of steps lasts about CHUNK_SECONDS of wall time, so a signal ends the run promptly.

Hostile input: the .ssp is read and checked (`ssp.read_ssp`: sources confined to the archive, elements,
connections) and the run's times bounded (finite, at most MAX_STEPS communication steps) before anything
is written; each FMU is copied out of the archive under a folder named by its index (never by its
element name) inside one temporary raybot_master_* folder, removed on return, on an exception and on
SIGTERM or SIGINT (noted, then SystemExit(128 + signal) after the FMI call or the stretch of C steps
under way). With `csv`, rows go to the file as they are computed (the Result then keeps only the times).
"""

from __future__ import annotations

import contextlib
import math
import shutil
import signal
import sys
import tempfile
import threading
import time as clock
import zipfile
import zlib
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks

from ..errors import RaybotError
from .cosim_loop import CSteps, c_loop
from .ssp import SspError, read_parameter_set, read_ssp

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
MAX_STEPS = 10_000_000  # communication steps of one run (about a day of wall time at 10 ms per step)
CHUNK_SECONDS = 0.05  # wall time of the steps run between two checks for a signal (and the progress bar)
MAX_CHUNK = 100_000  # communication steps at most between two such checks
FMUS_LOADED = [0]  # FMU binaries loaded into this process (the CLI ends such a process with os._exit)


def status_label(status: int) -> str:
    """'ok', 'warning', ... for an fmi2Status; the number itself when it is none of them."""
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


class CosimError(RaybotError):
    """An FMU refused a call: names the component, the simulation time, the call and its log."""

    def __init__(self, component: str, time: float, call: str, status: str, log: Sequence[str]):
        self.component, self.time, self.call, self.status, self.log = component, time, call, status, list(log)
        lines = "".join(f"\n  {line}" for line in log) or "\n  (the FMU logged nothing)"
        super().__init__(f"component '{component}' returned {status} from {call} at t = {time:.6g} s; "
                         f"its log:{lines}")


@dataclass
class Result:
    """Recorded outputs: `time` (n,), `values` (n, len(names)), names 'component.variable'."""

    names: list[str]
    time: np.ndarray
    values: np.ndarray  # no rows when the run streamed them to `csv`
    wall_time: float = 0.0
    info: dict = field(default_factory=dict)
    csv: Path | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return (self.time[-1] - self.time[0]) / self.wall_time if self.wall_time > 0 else float("inf")

    def write_csv(self, path: Path) -> Path:
        with _CsvRows(Path(path), self.names) as rows:
            for t, y in zip(self.time, self.values):
                rows.write(t, y)
        return Path(path)


class _CsvRows:
    """Rows 'time,<names>' written to `path` as they come (%.15g); the file appears complete or not at all
    (written to <path>.part, renamed on a clean exit, removed otherwise)."""

    def __init__(self, path: Path, names: Sequence[str]):
        self.path, self.part = path, path.with_name(path.name + ".part")
        self.file = open(self.part, "w")
        self.file.write(",".join(["time", *names]) + "\n")

    def write(self, t: float, y: np.ndarray) -> None:
        self.file.write(",".join(f"{v:.15g}" for v in (t, *y.tolist())) + "\n")

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        self.file.close()
        if kind is None:
            self.part.replace(self.path)
        else:
            self.part.unlink(missing_ok=True)


class _Log:
    """One FMI logger callback for all instances; lines kept per instance name."""

    def __init__(self):
        self.lines: dict[str, list[str]] = {}
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._record)
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(self.callbacks))  # formats the variadic message in C

    def _record(self, env, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        label = status_label(status)
        self.lines.setdefault(instance.decode(), []).append(f"[{label}] {message.decode(errors='replace')}")


@dataclass
class _Unit:
    """One instantiated FMU and its batched value references."""

    name: str
    fmu: FMU2Slave | None  # None until open()
    vr: dict[str, int]
    causality: dict[str, str]  # Real variable name -> causality
    out_vr: list[int] = field(default_factory=list)
    out_names: list[str] = field(default_factory=list)
    out_slice: slice = field(default_factory=lambda: slice(0))
    in_vr: list[int] = field(default_factory=list)
    in_src: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    fed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # outputs some input reads (indices)
    fed_vr: list[int] = field(default_factory=list)  # and their value references
    binary: tuple = ()  # (guid, unzip directory, model identifier)

    def open(self) -> None:
        """Load the FMU's binary (fmpy's FMU2Slave)."""
        FMUS_LOADED[0] += 1
        guid, unzipped, identifier = self.binary
        self.fmu = FMU2Slave(guid=guid, unzipDirectory=unzipped, modelIdentifier=identifier, instanceName=self.name)


def _load(work: Path, index: int, name: str, fmu_file: Path, ssp: Path, source: str) -> _Unit:
    """The FMU `fmu_file` of element `name`, extracted to work/<index> (a folder named by the index only);
    its binary is not loaded yet (`_Unit.open`)."""
    where = f"{ssp}: component '{name}'"
    try:
        md = read_model_description(str(fmu_file), validate=False)
        unzipped = extract(str(fmu_file), str(work / str(index)))
    except Exception as error:  # a corrupt zip, a bad modelDescription, an illegal member path
        raise SspError(f"{where}: source '{source}' is not a usable FMU ({type(error).__name__}: {error})") from None
    if md.coSimulation is None:
        raise SspError(f"{where}: source '{source}' is not a co-simulation FMU")
    reals = [v for v in md.modelVariables if v.type == "Real"]
    outputs = [v.name for v in reals if v.causality == "output"]
    vr = {v.name: v.valueReference for v in reals}
    return _Unit(name, None, vr, {v.name: v.causality for v in reals}, [vr[n] for n in outputs], outputs,
                 binary=(md.guid, unzipped, md.coSimulation.modelIdentifier))


def _checked_times(ssp: Path, t0: float, t_end, h, output_interval) -> int:
    """The number of communication steps of the run; SspError naming the setting that is unusable."""
    for label, value in (("start time", t0), ("stop time", t_end), ("step size", h)):
        if value is None:
            raise SspError(f"{ssp}: {label}: not given and not in the SSD's DefaultExperiment")
        if not math.isfinite(value):
            raise SspError(f"{ssp}: {label}: must be finite, got {value}")
    if not h > 0:
        raise SspError(f"{ssp}: step size: must be positive, got {h:g}")
    if not t_end > t0:
        raise SspError(f"{ssp}: stop time: must be after the start time {t0:g} s, got {t_end:g}")
    if output_interval is not None and not (math.isfinite(output_interval) and output_interval > 0):
        raise SspError(f"{ssp}: output interval: must be positive and finite, got {output_interval}")
    steps = (t_end - t0) / h
    if steps > MAX_STEPS:
        raise SspError(f"{ssp}: step size: {h:g} s makes {steps:.3g} communication steps over {t_end - t0:g} s, "
                       f"more than the bound {MAX_STEPS}")
    return int(np.ceil(steps - 1e-9))


def _wire(ssp: Path, system, units: dict[str, _Unit]) -> int:
    """Index every unit's outputs into one array and its connected inputs into it; returns its size.
    SspError for a connection whose ends are not an output and an input of those FMUs."""
    offset = 0
    for u in units.values():
        u.out_slice = slice(offset, offset + len(u.out_vr))
        offset += len(u.out_vr)
    position = {(u.name, n): u.out_slice.start + i for u in units.values() for i, n in enumerate(u.out_names)}
    for c in system.connections:
        where = f"{ssp}: connection {c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
        if (c.start_element, c.start_connector) not in position:
            raise SspError(f"{where}: '{c.start_connector}' is not an output of {c.start_element}'s FMU")
        end = units[c.end_element]
        if end.causality.get(c.end_connector) != "input":
            raise SspError(f"{where}: '{c.end_connector}' is not an input of {c.end_element}'s FMU")
        end.in_vr.append(end.vr[c.end_connector])
        end.in_src = np.append(end.in_src, position[(c.start_element, c.start_connector)])
    fed = set(np.concatenate([np.zeros(0, dtype=int), *(u.in_src for u in units.values())]).tolist())
    for u in units.values():
        u.fed = np.array([i for i in range(u.out_slice.start, u.out_slice.stop) if i in fed], dtype=int)
        u.fed_vr = [u.out_vr[i - u.out_slice.start] for i in u.fed]
    return offset


@contextlib.contextmanager
def _signals_end_the_run():
    """While inside, SIGTERM and SIGINT only set the returned flag [signal number or 0] (main thread only):
    raised at once they would surface inside an FMU's own Python code (pythonfmu runs it in this
    interpreter) as its fmi2Fatal. The master checks the flag after every FMI call and raises
    SystemExit(128 + signal), so the `finally` clauses that remove the temporary folder run."""
    caught = [0]
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return

    def note(signum, frame):
        caught[0] = signum

    previous = {sig: signal.signal(sig, note) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield caught
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _stop_if_signalled(caught: list[int]) -> None:
    if caught[0]:
        raise SystemExit(128 + caught[0])


def simulate(ssp: Path, stop_time: float | None = None, step_size: float | None = None, *,
             order: Sequence[str] | None = None, jacobi: bool = False, parameters: Path | None = None,
             output_interval: float | None = None, start_time: float | None = None,
             progress: bool | None = None, replace: Mapping[str, Path] | None = None,
             inputs: Callable[[float], Mapping[str, float]] | None = None, csv: Path | None = None,
             observe: Callable[[Sequence[str], float, np.ndarray], None] | None = None,
             loop: str | None = None) -> Result:
    """Run the .ssp; returns the outputs of every component at each output interval.

    stop_time/step_size/start_time default to the SSD's DefaultExperiment; `order` is the
    Gauss-Seidel order (component names; default: SSD order); `parameters` a user .ssv with
    hierarchical names 'component.variable' applied after the .ssp's own; `output_interval`
    a multiple of step_size (default step_size); `progress` a progress bar on stderr (default:
    when stderr is a terminal and the run takes longer than 2 s). `replace` maps element names to
    FMU files used instead of the .ssp's (the .ssp's parameters of a replaced element are dropped:
    the new FMU brings its own defaults; `parameters` still apply). `inputs(t)` returns values of
    unconnected inputs, {'component.variable': value}, set before each step (and the initial exchange).
    `csv` streams the rows to that file instead of keeping them (Result.values then has no rows).
    `observe(names, t, y)` is called with all outputs y (names as in the Result) at the start and after every step
    (the live viewer). `loop`: "c" the step loop in C (fmi/cosim_loop.py; RaybotError where it cannot be compiled),
    "python" the master's own Python loop, None (default) C where a C compiler is found (or the loop is in the
    build cache), else Python; Result.info["loop"] says which ran ("C" or "Python"), info["loop_note"] why not C.
    """
    if loop not in (None, "c", "python"):
        raise RaybotError(f"loop: must be 'c', 'python' or None, got {loop!r}")
    ssp = Path(ssp)
    system = read_ssp(ssp)
    t0 = system.start_time if start_time is None else float(start_time)
    t_end = stop_time if stop_time is not None else system.stop_time
    h = step_size if step_size is not None else system.step_size
    n_steps = _checked_times(ssp, t0, t_end, h, output_interval)
    every = 1 if output_interval is None else max(1, int(round(output_interval / h)))
    names = [n for n, _ in system.components]
    order = list(names if order is None else order)
    if sorted(order) != sorted(names):
        raise SspError(f"{ssp}: order: the Gauss-Seidel order {order} must list each component once: {names}")
    replace = {k: Path(v).resolve() for k, v in (replace or {}).items()}
    unknown = sorted(set(replace) - set(names))
    if unknown:
        raise SspError(f"{ssp}: replace: cannot replace {', '.join(unknown)}; the components are {', '.join(names)}")
    values = {k: v for k, v in system.parameters.items() if k.partition(".")[0] not in replace}
    if parameters is not None:
        values.update(read_parameter_set(Path(parameters).read_bytes(), str(parameters)))

    log = _Log()
    units: dict[str, _Unit] = {}
    t = t0
    with contextlib.ExitStack() as stack:
        caught = stack.enter_context(_signals_end_the_run())
        work = Path(tempfile.mkdtemp(prefix="raybot_master_"))
        stack.callback(shutil.rmtree, work, ignore_errors=True)
        stack.callback(_free, units)
        with zipfile.ZipFile(ssp) as z:
            for index, (name, source) in enumerate(system.components):
                fmu_file = work / f"{index}.fmu"
                if name in replace:
                    shutil.copy2(replace[name], fmu_file)
                else:
                    try:
                        fmu_file.write_bytes(z.read(source))
                    except (zipfile.BadZipFile, zlib.error, EOFError) as error:
                        raise SspError(f"{ssp}: component '{name}': source '{source}' is unreadable in the "
                                       f"archive ({error})") from None
                units[name] = _load(work, index, name, fmu_file, ssp, str(replace.get(name, source)))
                _stop_if_signalled(caught)
        y = np.zeros(_wire(ssp, system, units))
        out_names = [f"{u.name}.{n}" for u in units.values() for n in u.out_names]
        rows_out = stack.enter_context(_CsvRows(Path(csv), out_names)) if csv is not None else None

        def call(unit: _Unit, what: str, f, *args):
            try:
                result = f(*args)
            except FMICallException as error:
                raise CosimError(unit.name, t, what, status_label(error.status), log.lines.get(unit.name, [])) from None
            except Exception:  # fmpy raises a plain Exception when fmi2Instantiate returns NULL
                raise CosimError(unit.name, t, what, "failure", log.lines.get(unit.name, [])) from None
            _stop_if_signalled(caught)
            return result

        for key in values:
            element, _, variable = key.partition(".")
            if element not in units or variable not in units[element].vr:
                raise SspError(f"{parameters or ssp}: parameter '{key}': matches no variable of the system's "
                               "components")
        for u in units.values():
            u.open()
            call(u, "fmi2Instantiate", u.fmu.instantiate, False, log.callbacks, True)
            call(u, "fmi2SetupExperiment", u.fmu.setupExperiment, None, t0, t_end)
        for u in units.values():
            mine = [(u.vr[k.partition(".")[2]], v) for k, v in values.items() if k.partition(".")[0] == u.name]
            if mine:
                call(u, "fmi2SetReal", u.fmu.setReal, [vr for vr, _ in mine], [v for _, v in mine])
            call(u, "fmi2EnterInitializationMode", u.fmu.enterInitializationMode)
            call(u, "fmi2ExitInitializationMode", u.fmu.exitInitializationMode)

        def get(u: _Unit, every_output: bool = True):
            """Read the unit's outputs into y: all of them, or only those an input reads (between records)."""
            if every_output:
                y[u.out_slice] = call(u, "fmi2GetReal", u.fmu.getReal, u.out_vr)
            elif u.fed_vr:
                y[u.fed] = call(u, "fmi2GetReal", u.fmu.getReal, u.fed_vr)

        driven: dict[str, list[str]] = {}  # component -> variables set by `inputs`
        for key in (inputs(t0) if inputs is not None else {}):
            element, _, variable = key.partition(".")
            if element not in units or variable not in units[element].vr:
                raise SspError(f"input '{key}' matches no variable of the system's components")
            driven.setdefault(element, []).append(variable)

        def put(u: _Unit):
            if u.in_vr:
                call(u, "fmi2SetReal", u.fmu.setReal, u.in_vr, y[u.in_src].tolist())

        def drive(now: float):
            """setReal of the inputs that `inputs(now)` gives (before a step: no FMU sets them in between)."""
            given = inputs(now)
            for name, variables in driven.items():
                u = units[name]
                call(u, "fmi2SetReal", u.fmu.setReal, [u.vr[v] for v in variables],
                     [float(given[f"{name}.{v}"]) for v in variables])

        for u in units.values():
            get(u)
        for u in units.values():
            put(u)
        if driven:
            drive(t0)

        rows, times = [], []

        def record(now: float):
            times.append(now)
            if rows_out is not None:
                rows_out.write(now, y)
            else:
                rows.append(y.copy())

        record(t0)
        if observe is not None:
            observe(out_names, t0, y)
        sequence = [units[n] for n in order]

        def end_of(k: int) -> float:
            """The time at the end of step k: t_k + min(H, t_end - t_k), t_k = t0 + k H."""
            t_k = t0 + k * h
            return t_k + min(h, t_end - t_k)

        def python_steps(k_begin: int, k_end: int, full_last: bool) -> int | None:
            """Steps k_begin <= k < k_end in Python (where the C loop is not there; the same calls and arithmetic):
            every output read on the last step when full_last, else those an input reads. The step whose outputs
            are not all finite, or None."""
            nonlocal t
            for k in range(k_begin, k_end):
                t = t0 + k * h
                dt = min(h, t_end - t)
                full = full_last and k + 1 == k_end
                if jacobi:
                    for u in sequence:
                        put(u)
                    for u in sequence:
                        call(u, "fmi2DoStep", u.fmu.doStep, t, dt)
                    for u in sequence:
                        get(u, full)
                else:
                    for u in sequence:
                        put(u)
                        call(u, "fmi2DoStep", u.fmu.doStep, t, dt)
                        get(u, full)
                if not np.all(np.isfinite(y)):
                    return k
            return None

        function, loop_note = c_loop() if loop != "python" else (None, "asked for (loop='python')")
        if function is None and loop == "c":
            raise RaybotError(f"{ssp}: loop: the C step loop is not available: {loop_note}")
        stepper = CSteps(function, sequence, y, jacobi, t0, h, t_end) if function is not None else None

        def c_steps(k_begin: int, k_end: int, full_last: bool) -> int | None:
            """The same steps in C (fmi/cosim_loop.py); a refused call raises the CosimError python_steps raises."""
            stopped = stepper.run(k_begin, k_end, full_last)
            if stopped is None:
                return None
            index, what, k, status = stopped
            if what is None:
                return k
            name = sequence[index].name
            raise CosimError(name, t0 + k * h, what, status_label(status), log.lines.get(name, []))

        steps = python_steps if stepper is None else c_steps
        stepwise = observe is not None or bool(driven)  # observe sees every step; inputs(t) are set before each
        show = sys.stderr.isatty() if progress is None else progress
        start, shown = clock.perf_counter(), 0.0
        k, chunk = 0, 1
        while k < n_steps:
            end = k + 1 if stepwise else min(n_steps, (k // every + 1) * every, k + chunk)  # up to the next row
            recorded = end % every == 0 or end == n_steps
            if driven:
                t = t0 + k * h
                drive(t)
            begun = clock.perf_counter()
            bad = steps(k, end, recorded or observe is not None)  # every output read: a row is recorded, or observed
            if bad is not None:
                unit = next(u for u in units.values() if not np.all(np.isfinite(y[u.out_slice])))
                raise CosimError(unit.name, end_of(bad), "fmi2GetReal", "non-finite outputs",
                                 log.lines.get(unit.name, []))
            _stop_if_signalled(caught)
            now = end_of(end - 1)
            if recorded:
                record(now)
            if observe is not None:
                observe(out_names, now, y)
            finished = clock.perf_counter()
            chunk = max(1, min(MAX_CHUNK, int(CHUNK_SECONDS * (end - k) / max(finished - begun, 1e-9))))
            k = end
            elapsed = finished - start
            if show is not False and elapsed > 2.0 and elapsed - shown > 0.25:
                shown = elapsed
                done = k / n_steps
                sys.stderr.write(f"\r[{'#' * int(30 * done):<30}] {100 * done:5.1f}%  t = {now:.4g} s")
        wall = clock.perf_counter() - start
        if show is not False and shown:
            sys.stderr.write("\n")
        t = t_end
        for u in units.values():
            call(u, "fmi2Terminate", u.fmu.terminate)
    return Result(out_names, np.array(times), np.array(rows).reshape(len(rows), len(out_names)), wall,
                  {"steps": n_steps, "step_size": h, "order": order, "jacobi": jacobi,
                   "loop": "Python" if stepper is None else "C", "loop_note": loop_note},
                  None if csv is None else Path(csv))


def _free(units: dict[str, _Unit]) -> None:
    for u in units.values():
        if u.fmu is not None and getattr(u.fmu, "component", None) is not None:
            u.fmu.freeInstance()


def main_simulate(ssp: Path, stop_time: float | None, step_size: float | None, out: Path, *,
                  order: Sequence[str] | None = None, jacobi: bool = False, parameters: Path | None = None,
                  output_interval: float | None = None, progress: bool | None = None, observe=None) -> Result:
    """`raybot-fmu simulate SSP --stop-time T --step-size H --out DIR` (out: DIR/simulate.csv): run, stream the CSV,
    print RTF; `observe` as in simulate (the live viewer)."""
    result = simulate(ssp, stop_time, step_size, order=order, jacobi=jacobi, parameters=parameters,
                      output_interval=output_interval, progress=progress, csv=Path(out), observe=observe)
    print(f"{result.info['steps']} steps of {result.info['step_size']:g} s in {result.wall_time:.3f} s wall: "
          f"real-time factor {result.real_time_factor:.3g} ({result.info['loop']} step loop); wrote {out}")
    return result
