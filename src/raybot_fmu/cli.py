"""The `raybot-fmu` command line: one subcommand per job, one style (the vehicle positional, `--out DIR` a folder,
`--stop-time`, `--step-size`, `--progress/--no-progress`); user mistakes end in one clear line."""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from .cli_options import REQUIRED as _REQUIRED, finite as _finite, out, positive as _positive, progress, scheduler, \
    stop_time, vehicle
from .errors import RaybotError


def _run(args) -> int:
    """Simulate a vehicle monolithically (no FMI), print a summary, write a CSV and a plot."""
    from .system import compile_system, pose_columns, simulate_system
    from .vehicle import load_vehicle
    from .plots import plot_run

    spec = load_vehicle(args.vehicle)
    model = compile_system(spec)
    dt = args.step_size or model.body.time_step
    _check_steps(args.stop_time, dt)
    every = max(1, int(round(args.output_interval / dt)))
    if args.stop_time < every * dt * (1 - 1e-9):
        raise RaybotError(f"--stop-time {args.stop_time:g} s is shorter than one output interval of {every * dt:g} s: "
                          "it would record a single sample")
    from .viewer.live import live_stream
    with live_stream(args, spec) as stream:
        t0 = time.perf_counter()
        out = simulate_system(model, args.stop_time, dt, record_every=every, observe=stream and stream.poses)
        wall = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    csv = args.out / "run.csv"
    columns = pose_columns(model.body.body_names, model.body.coordinate_names, out)
    np.savetxt(csv, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns), comments="")
    png = plot_run(out, model, args.out / "run.png")
    print(f"{spec.name}: {len(model.body.body_names)} bodies, {len(model.body.joint_names)} joints, "
          f"simulated {args.stop_time:g} s at dt = {dt:g} s in {wall:.2f} s "
          f"(real-time factor {args.stop_time / wall:.2f})")
    eta = out["eta"]
    for k, coord in enumerate(model.body.coordinate_names):
        print(f"  {coord:>16s}: min {eta[:, k].min():+.4f}  max {eta[:, k].max():+.4f}")
    print(f"  root body moved {np.linalg.norm(out['r'][-1, model.root] - out['r'][0, model.root]):.4f} m")
    if out["unconverged_steps"]:
        print(f"raybot-fmu: warning: the joint solver stopped at its iteration limit in {out['unconverged_steps']} of "
              f"{int(round(args.stop_time / dt))} steps (largest joint error {out['worst_residual']:.3g} m or rad at "
              f"t = {out['worst_time']:.6g} s; [solver] max_iterations, method or time_step)", file=sys.stderr)
    print(f"wrote {csv} and {png}")
    return 0


def _build(args) -> int:
    """Write the vehicle's FMUs and DIR/<vehicle>.ssp (from the build cache, built on demand); with
    --controller, the controller's Function is made (or checked) first, so a refusal writes nothing."""
    import tempfile
    from .components import components_for, vehicle_file
    from .fmi.build import build_system

    from .fmi.adapter import MAX_SUBSTEPS

    path, spec = vehicle_file(args.vehicle)
    if args.step_size is not None and args.step_size / spec.solver.time_step > MAX_SUBSTEPS:
        raise RaybotError(f"--step-size {args.step_size:g} s is more than {MAX_SUBSTEPS} internal steps of "
                          f"{spec.solver.time_step:g} s: every doStep would be refused")
    from .viewer.fmu import VISUALIZER
    components = components_for(spec) + [VISUALIZER] * args.visualizer
    with tempfile.TemporaryDirectory(prefix="raybot_casadi_") as tmp:
        resource = None if args.controller is None else _casadi_resource(path, args.controller, Path(tmp))
        t0 = time.perf_counter()
        try:
            ssp = build_system(path, args.out, components, stop_time=args.stop_time,
                               step_size=args.step_size, build=args.build, cross=args.cross,
                               container=args.container)
        except OSError as exc:  # an unwritable --out
            print(f"raybot-fmu: error: {exc}", file=sys.stderr)
            return 2
        names = ", ".join(f"{c.model}.fmu" + (" (pythonfmu)" if c.pythonfmu_only and args.build != "pythonfmu" else "")
                          for c in components)
        binaries = "linux64, win64 and darwin64 binaries" if args.cross else "linux64 binaries"
        print(f"{spec.name}: wrote the {args.build} build's {names} and {ssp.name} to {args.out} in "
              f"{time.perf_counter() - t0:.2f} s" + (f" ({binaries})" if args.build == "native" else ""))
        if args.container:
            print(f"{spec.name}: wrote {ssp.stem}.fmu, the container of {ssp.name} (fmpy.container_fmu)")
        if resource is not None:
            casadi_ssp = _build_casadi(path, spec, args, resource)
            print(f"{spec.name}: wrote CasadiController.fmu and {casadi_ssp.name}"
                  + (f" and its container {casadi_ssp.stem}.fmu" if args.container else "") + f" to {args.out}")
    return 0


def _casadi_resource(path: Path, controller: str, tmp: Path) -> Path:
    """tmp/controller.casadi: the shipped design `controller` ("lqr" | "mpc") of the vehicle, or the given
    .casadi file after its contract check (raises ContractError / ModelDataError before anything is built)."""
    from .control import controller_contract, load_function, write_design
    from .control.fmu import FUNCTION_FILE

    resource = tmp / FUNCTION_FILE
    if controller in ("lqr", "mpc"):
        write_design(controller, path, resource)
    else:
        load_function(Path(controller), controller_contract(path))
        resource.write_bytes(Path(controller).read_bytes())
    return resource


def _build_casadi(path: Path, spec, args, resource: Path) -> Path:
    """CasadiController.fmu with the Function file `resource` and DIR/<vehicle>_casadi.ssp using it."""
    from .components import CASADI_CONTROLLER, components_for
    from .fmi.build import build_system

    return build_system(path, args.out, components_for(spec, CASADI_CONTROLLER), extra_files=[resource],
                        stop_time=args.stop_time, step_size=args.step_size, name=f"{path.stem}_casadi",
                        build=args.build, cross=args.cross, container=args.container)


def _design(args) -> int:
    """Write a CasADi controller design (LQR or MPC) of a vehicle as a .casadi file."""
    from .control import write_design

    out = write_design(args.kind, args.vehicle, _out_file(args, f"{args.kind}.casadi"))
    print(f"wrote the {args.kind} design of {args.vehicle} to {out} ({out.stat().st_size} bytes)")
    return 0


def _ends_process(job):
    """Run a command that loads FMUs: job(args) -> exit status. A user mistake prints one line, status 2; an
    interrupt (Ctrl-C, SIGTERM) one line, 128 + the signal. If the job loaded FMU binaries, the process ends
    with os._exit (pythonfmu can abort a Python host at exit, docs/fmi.md); a mistake found before that
    returns normally."""
    import functools
    import os

    @functools.wraps(job)
    def run(args) -> int:
        from .fmi import master

        loaded = master.FMUS_LOADED[0]
        status = 1
        try:
            status = job(args)
        except (RaybotError, OSError) as exc:  # OSError: an unreadable .ssv, an unwritable --out
            print(f"raybot-fmu: error: {exc}", file=sys.stderr)
            status = 2
        except (KeyboardInterrupt, SystemExit) as exc:
            status = 130 if isinstance(exc, KeyboardInterrupt) else exc.code
            print(f"raybot-fmu: interrupted (exit status {status})", file=sys.stderr)
        except BaseException:
            traceback.print_exc()
        finally:
            if master.FMUS_LOADED[0] != loaded:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(status)
        return status
    return run


@_ends_process
def _cil(args) -> int:
    """Controller-in-the-loop suite: table, plots, exit 1 if a scenario fails."""
    from .cil.runner import plot, run_suite, table
    from .cil.scenarios import SUITE, scenario

    try:
        scenarios = [scenario(n) for n in args.scenarios.split(",")] if args.scenarios else list(SUITE)
    except KeyError as exc:
        print(f"raybot-fmu: error: {exc.args[0]}", file=sys.stderr)
        return 2
    print(f"{args.vehicle}: the plant's {args.build} FMUs")
    table_file = args.out / "cil.parquet"
    from .vehicle import load_vehicle
    from .viewer.live import live_stream
    with live_stream(args, load_vehicle(args.vehicle) if args.live else None) as stream:
        results, skipped = run_suite(args.controller, args.vehicle, scenarios, jobs=args.jobs, build=args.build,
                                     scheduler=args.scheduler, table=table_file, progress=args.progress,
                                     stream=stream)
    print(table(results, skipped))
    paths = plot(results, args.out, f"{Path(args.controller).name} on {args.vehicle}")
    kept = sum(r.from_table for r in results)
    print(f"wrote {len(paths)} plots and {table_file} to {args.out}"
          + (f" ({kept} of the scenarios were in the table: not run again)" if kept else ""))
    failed = [(f"scenario={r.scenario.name}", r.error) for r in results if r.error]
    return max(_failed(failed, len(results), "scenarios"), 0 if all(r.passed for r in results) else 1)


def _system_ssp(target: str, build: str) -> Path:
    """An .ssp path as given, or the cached .ssp of a vehicle (a shipped name or a .toml) of the `build`
    ("native" | "pythonfmu"), built on demand."""
    if target.endswith(".ssp"):
        if not Path(target).is_file():
            from .fmi.ssp import SspError
            raise SspError(f"{target}: no such file")
        return Path(target)
    from .components import components_for, vehicle_file
    from .fmi.build import ensure_system

    path, spec = vehicle_file(target)
    return ensure_system(path, components_for(spec), build=build)


@_ends_process
def _simulate(args) -> int:
    """Run an .ssp with our master; CSV out, real-time factor printed."""
    from .fmi.master import main_simulate

    order = args.order.split(",") if args.order else None
    from .viewer.live import live_stream, vehicle_of
    if not args.ssp.endswith(".ssp"):
        print(f"{args.ssp}: the {args.build} build")
    ssp = _system_ssp(args.ssp, args.build)
    csv = _out_file(args, "simulate.csv")
    with live_stream(args, vehicle_of(args.ssp) if args.live else None) as stream:
        main_simulate(ssp, args.stop_time, args.step_size, csv, order=order, jacobi=args.jacobi,
                      parameters=args.parameters, output_interval=args.output_interval,
                      progress=args.progress, observe=stream and stream.outputs)
    return 0


def _docs(args) -> int:
    """Regenerate docs/fmu-ports.md or the committed ssp/<vehicle>/ files from the port declarations."""
    from .components import port_docs, ssp_documents
    from .vehicle import vehicle_names

    if args.what == "ports":
        text = port_docs(vehicle_names())
        if args.out is None:
            sys.stdout.write(text)
        else:
            path = _out_file(args, "fmu-ports.md")
            path.write_text(text)
            print(f"wrote {path}")
        return 0
    root = args.out or Path("ssp")
    for name in vehicle_names():
        (root / name).mkdir(parents=True, exist_ok=True)
        for member, data in ssp_documents(name).items():
            (root / name / member).write_bytes(data)
    print(f"wrote the SSD and SSV of {len(vehicle_names())} vehicles under {root}/")
    return 0


@_ends_process
def _swim(args) -> int:
    """The main job: a steady swim through the vehicle's SSP with our master."""
    from .experiments.swim import swim
    from .vehicle import load_vehicle, vehicle_names

    if load_vehicle(args.vehicle).actuator is None:
        tailed = [n for n in vehicle_names() if load_vehicle(n).actuator is not None]
        raise RaybotError(f"{args.vehicle}: has no tail ([actuator]) to swim with, so no tailbeat or Strouhal "
                          f"number; vehicles with a tail: {', '.join(tailed)}")
    if args.step_size is not None and args.stop_time / 2 < 10 * args.step_size:
        raise RaybotError(f"--stop-time {args.stop_time:g} s: its last half, where the swim is measured, holds fewer "
                          f"than 10 communication steps of {args.step_size:g} s")
    from .viewer.live import live_stream
    with np.errstate(invalid="ignore", divide="ignore"), live_stream(args, load_vehicle(args.vehicle)) as stream:
        s = swim(args.vehicle, args.stop_time, args.step_size, args.out, progress=args.progress, build=args.build,
                 observe=stream and stream.outputs)
    if not math.isfinite(s["cruise_speed_m_s"]):
        raise RaybotError(f"--stop-time {args.stop_time:g} s is too short to measure a swim (no mean speed over "
                          "its last half)")
    strouhal = f"{s['strouhal']:.2f}" if math.isfinite(s["strouhal"]) else "undefined (no forward speed)"
    print(f"{args.vehicle}: swam {args.stop_time:g} s through {Path(s['ssp']).name} ({args.build} FMUs) with our "
          f"master (real-time factor {s['real_time_factor']:.2f})")
    print(f"  over the last {args.stop_time / 2:g} s: mean speed {s['cruise_speed_m_s']:.3f} m/s, "
          f"tailbeat {s['frequency_hz']:.2f} Hz, tail-tip amplitude {s['tail_amplitude_m'] * 100:.1f} cm "
          f"peak to peak, Strouhal number {strouhal}")
    print(f"wrote {s['csv']} and {s['png']}")
    return 0


def _check_steps(stop_time: float, dt: float) -> None:
    """A monolithic run has at least one step and at most as many as a co-simulation (fmi.master.MAX_STEPS)."""
    from .fmi.master import MAX_STEPS

    if stop_time < dt:
        raise RaybotError(f"--stop-time {stop_time:g} s is shorter than one step of {dt:g} s")
    if stop_time / dt > MAX_STEPS:
        raise RaybotError(f"--stop-time {stop_time:g} s at a step of {dt:g} s makes {stop_time / dt:.3g} steps, "
                          f"more than the bound {MAX_STEPS}")


def _count(text: str) -> int:
    """An integer >= 1 (argparse type): --jobs."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got '{text}'")
    return value


def _floats(text: str, check=_finite) -> list[float]:
    values = [check(x) for x in text.split(",") if x.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got '{text}'")
    return values


def _positives(text: str) -> list[float]:
    return _floats(text, _positive)


def _out_file(args, name: str) -> Path:
    """The file a command writes: DIR/<name> of --out DIR (created), or the deprecated --out FILE as given."""
    if args.out.suffix == Path(name).suffix:
        return args.out
    args.out.mkdir(parents=True, exist_ok=True)
    return args.out / name


def _note(text: str) -> None:
    print(f"raybot-fmu: note: {text}", file=sys.stderr)


def _in_file(text: str) -> Path:
    """An input file that exists (argparse type)."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"'{text}': no such file")
    return path


def _check_window(args) -> None:
    if args.window > args.stop_time:
        raise RaybotError(f"--window {args.window:g} s is longer than --stop-time {args.stop_time:g} s")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: 'raybot-fmu: error: <subcommand>: <what>', exit status 2."""

    def error(self, message: str):
        sys.stderr.write(f"raybot-fmu: error: {self.prog.removeprefix('raybot-fmu').strip() or 'usage'}: "
                         f"{message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _failed(failed: list[tuple[str, str]], total: int, what: str) -> int:
    """An experiment's exit status: 1 when runs failed (each named with its error on stderr; the figures were made
    from the others), else 0."""
    for name, error in failed:
        print(f"raybot-fmu: failed: {name}: {error}", file=sys.stderr)
    if failed:
        print(f"raybot-fmu: {len(failed)} of {total} {what} failed: their points are missing from the outputs",
              file=sys.stderr)
    return 1 if failed else 0


def _sweep(args) -> int:
    """Seed Fig. 10: tailbeat frequency sweep -> DIR/tailbeat_sweep.csv and .png."""
    from .experiments.runner import format_rows
    from .experiments.tailbeat import COLUMNS, sweep_tailbeat, write_sweep

    _check_window(args)
    rows, failed = sweep_tailbeat(args.vehicle, args.freqs, args.amplitude, args.stop_time, args.window,
                                  args.step_size, args.jobs, args.scheduler, progress=args.progress)
    if rows:
        csv, png = write_sweep(rows, args.out, args.vehicle, [name for name, _ in failed])
        print(format_rows(rows, COLUMNS))
        print(f"wrote {csv} and {png}")
    return _failed(failed, len(rows) + len(failed), "swims")


def _glide(args) -> int:
    """Seed Fig. 5: passive glides of the ballasted vehicle -> DIR/glide.csv and .png."""
    from .experiments.glide import COLUMNS, sweep_glide, write_glide
    from .experiments.runner import format_rows

    _check_window(args)
    rows, failed = sweep_glide(args.vehicle, args.ballast_x, args.ballast_mass, args.depth, args.stop_time,
                               args.window, args.step_size, args.jobs, args.scheduler, progress=args.progress)
    if rows:
        csv, png = write_glide(rows, args.out, args.vehicle, [name for name, _ in failed])
        print(format_rows(rows, COLUMNS))
        print(f"wrote {csv} and {png}")
    return _failed(failed, len(rows) + len(failed), "glides")


def _maneuvers(args) -> int:
    """Seed Fig. 11: straight swim, turn, dive and surface -> DIR/maneuver_<name>.csv and .png."""
    from .experiments.maneuvers import MANEUVERS, run_maneuvers, write_maneuvers

    args.names = list(MANEUVERS) if args.names is None else args.names
    unknown = [n for n in args.names if n not in MANEUVERS]
    if unknown:
        raise RaybotError(f"--names: unknown manoeuvre '{unknown[0]}' (known: {', '.join(MANEUVERS)})")
    results, failed = run_maneuvers(args.vehicle, args.stop_time, args.step_size, args.names, args.jobs,
                                    args.scheduler, progress=args.progress)
    for path in write_maneuvers(results, args.out):
        print(f"wrote {path}")
    return _failed(failed, len(results) + len(failed), "manoeuvres")


DESCRIPTION = ("Simulate biomimetic underwater vehicles (the electric-ray robot RayBot: rigid bodies, impulse-based "
               "joints, hydrodynamic loads, a tendon-driven tail and its controller) monolithically, or as FMI 2.0 "
               "co-simulation FMUs wired by an SSP.")

GUIDE = """\
a VEHICLE is a shipped vehicle's name or a vehicle file (.toml, docs/vehicle-format.md); shipped:
  {names}.
Every command writes into --out DIR (a folder, created; default out/), files named by the command;
progress bars show when stdout is a terminal (--progress/--no-progress); a mistake ends in one line
'raybot-fmu: error: ...' and exit status 2. Each command's options: raybot-fmu COMMAND --help.

typical workflow:
  raybot-fmu run double_pendulum --stop-time 3       # the physics alone, no FMI: out/run.csv, out/run.png
  raybot-fmu build raybot_tail --out fmus/raybot_tail  # 4 FMUs and raybot_tail.ssp (native C build)
  raybot-fmu simulate fmus/raybot_tail/raybot_tail.ssp --stop-time 5   # our FMI master: out/simulate.csv
  raybot-fmu swim raybot_full --stop-time 10         # the main job, FMUs built on demand: out/swim.csv, .png
  raybot-fmu sweep tailbeat raybot_tail --freqs 1,2,3  # seed Fig. 10: out/tailbeat_sweep.csv, .png
"""

def _settle(args) -> None:
    """After parsing: the deprecated `--vehicle V` (and cil's old order CONTROLLER --vehicle V) into the
    positional vehicle, the vehicle's default, cil's controller file, the progress default (stdout is a terminal).
    Raises RaybotError before any deprecation note is printed."""
    if "vehicle_option" in args:
        if args.command == "cil" and args.controller is None:  # cil CONTROLLER.fmu --vehicle V
            args.controller, args.vehicle = args.vehicle, None
        if args.vehicle is not None and args.vehicle != args.vehicle_option:
            raise RaybotError(f"{args.command}: two vehicles, '{args.vehicle}' and --vehicle {args.vehicle_option}: "
                              f"give the vehicle once, positionally")
        args.vehicle = args.vehicle_option
    if "vehicle_default" in args and args.vehicle is None:
        if args.vehicle_default is _REQUIRED:
            raise RaybotError(f"{args.command}: the following arguments are required: vehicle")
        args.vehicle = args.vehicle_default
    if args.command == "cil":
        if args.controller is None:
            raise RaybotError("cil: the controller FMU is missing (raybot-fmu cil VEHICLE CONTROLLER.fmu)")
        if not Path(args.controller).is_file():
            raise RaybotError(f"cil: '{args.controller}': no such file")
    if getattr(args, "progress", False) is None:
        args.progress = sys.stdout.isatty()
    if "out_legacy" in args and args.out is not None and args.out.suffix == args.out_legacy:
        args.notes = [*getattr(args, "notes", []), f"--out {args.out}: a file name is deprecated, --out names a "
                      f"folder (the file is named by the command)"]


def build_parser() -> argparse.ArgumentParser:
    from importlib.metadata import version
    from .vehicle import vehicle_names

    parser = _Parser(prog="raybot-fmu", description=DESCRIPTION, epilog=GUIDE.format(names=", ".join(vehicle_names())),
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"raybot-fmu {version('raybot_fmu')}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def builds(parser, what="the FMUs"):
        from .fmi.build import BUILDS, default_build
        parser.add_argument("--build", choices=BUILDS, default=default_build(),
                            help=f"which build of {what}: native (C, self-contained; the default where a C compiler "
                                 f"is found) or pythonfmu (the reference build, needs this Python); "
                                 f"default here: {default_build()}")

    run = sub.add_parser("run", help="simulate a vehicle monolithically; summary, CSV and plot")
    vehicle(run, deprecated=False)
    stop_time(run, 5.0)
    run.add_argument("--step-size", type=_positive, default=None, help="time step [s] (default: the vehicle's)")
    run.add_argument("--output-interval", type=_positive, default=0.01, help="sampling of the outputs [s]")
    out(run, "run.csv and run.png")
    run.set_defaults(handler=_run)

    build = sub.add_parser("build", help="write the vehicle's FMI co-simulation FMUs and its .ssp")
    vehicle(build, deprecated=False)
    out(build, "<Model>.fmu for each FMU and <vehicle>.ssp")
    build.add_argument("--stop-time", type=_positive, default=10.0, help="DefaultExperiment stop time [s] (default 10)")
    build.add_argument("--step-size", type=_positive, default=None,
                       help="DefaultExperiment step [s] (default: the largest internal step)")
    build.add_argument("--controller", nargs="?", const="lqr", default=None, metavar="FILE.casadi|lqr|mpc",
                       help="also build CasadiController.fmu from a .casadi file (or a shipped design, default lqr) "
                            "and DIR/<vehicle>_casadi.ssp using it")
    builds(build)
    build.add_argument("--native", dest="build", action="store_const", const="native",
                       help="the native build (same as --build native)")
    build.add_argument("--container", action="store_true",
                       help="also write DIR/<vehicle>.fmu: the native FMUs and their connections in one FMU "
                            "(fmpy's container FMU, Jacobi coupling at the .ssp's step), for tools without SSP")
    build.add_argument("--cross", action="store_true",
                       help="native build: add win64 and darwin64 binaries to every FMU, cross-compiled with "
                            "the zig C compiler of the ziglang package (pip install 'raybot_fmu[cross]')")
    build.add_argument("--visualizer", action="store_true",
                       help="add Visualizer.fmu (the 3D viewer, inputs: the body poses) to the .ssp; always the "
                            "pythonfmu build (it runs the viewer in the host's Python), needs the 'view' extra")
    build.set_defaults(handler=_build)

    design = sub.add_parser("design", help="write a CasADi controller design (lqr | mpc) of a vehicle (.casadi)")
    design.add_argument("kind", choices=("lqr", "mpc"))
    vehicle(design)
    out(design, "lqr.casadi or mpc.casadi", legacy=".casadi")
    design.set_defaults(handler=_design)

    cil = sub.add_parser("cil", help="controller-in-the-loop scenario suite of a controller FMU in the plant SSP")
    vehicle(cil)
    cil.add_argument("controller", nargs="?", default=None, metavar="CONTROLLER.fmu",
                     help="the controller FMU (FMI 2.0 co-simulation, the vehicle's contract)")
    cil.add_argument("--scenarios", default=None, help="comma-separated scenario names (default: the whole suite)")
    out(cil, "cil_<scenario>.png and cil.parquet (a study table: a row per scenario and controller)")
    progress(cil)
    cil.add_argument("--jobs", type=_count, default=2, help="scenarios run in parallel (default 2)")
    scheduler(cil, "the plant .ssp and the controller FMU travel with each scenario")
    builds(cil, "the plant's FMUs")
    cil.set_defaults(handler=_cil)

    simulate = sub.add_parser("simulate", help="co-simulate an .ssp (or a vehicle) with our FMI master")
    simulate.add_argument("ssp", help="an .ssp file, or a vehicle name / .toml (its FMUs are built on demand)")
    simulate.add_argument("--stop-time", type=_positive, default=None, help="[s] (default: the DefaultExperiment's)")
    simulate.add_argument("--step-size", type=_positive, default=None,
                          help="communication step H [s] (default: the DefaultExperiment's)")
    out(simulate, "simulate.csv", legacy=".csv")
    simulate.add_argument("--output-interval", type=_positive, default=None, help="CSV row interval [s] (default H)")
    simulate.add_argument("--jacobi", action="store_true", help="Jacobi instead of Gauss-Seidel exchange")
    simulate.add_argument("--order", default=None,
                          help="Gauss-Seidel order, comma-separated component names (default: the SSD's order)")
    simulate.add_argument("--parameters", type=_in_file, default=None, help="a user .ssv applied after the .ssp's")
    progress(simulate)
    builds(simulate, "a vehicle's FMUs")
    simulate.set_defaults(handler=_simulate)

    swim = sub.add_parser("swim", help="the main job: a steady swim through the vehicle's SSP with our master")
    swim.add_argument("vehicle", nargs="?", default="raybot_full", metavar="VEHICLE",
                      help="a shipped vehicle's name or a vehicle file (.toml); default raybot_full")
    stop_time(swim, 10.0)
    swim.add_argument("--step-size", type=_positive, default=None, help="communication step [s] (default: the SSP's)")
    out(swim, "swim.csv and swim.png")
    progress(swim)
    builds(swim)
    swim.set_defaults(handler=_swim)

    def experiment(parent, name, help_text, handler, default, writes, stop, shown=None):
        p = parent.add_parser(name, help=help_text)
        vehicle(p, default, shown)
        out(p, writes)
        stop_time(p, stop, f"simulated time per {name.removesuffix('s')} run", deprecated=True)
        p.add_argument("--step-size", type=_positive, default=2e-3, help="time step [s] (default 0.002)")
        p.add_argument("--jobs", type=_count, default=None, help="workers of the embedded Dask cluster (default: all cores)")
        scheduler(p)
        progress(p)
        p.set_defaults(handler=handler)
        return p

    sweep = sub.add_parser("sweep", help="parameter sweeps of the seed's experiments")
    sweeps = sweep.add_subparsers(dest="sweep", required=True)
    tail = experiment(sweeps, "tailbeat", "seed Fig. 10: amplitude and cruising speed vs tailbeat frequency",
                      _sweep, "raybot_tail", "tailbeat_sweep.csv and tailbeat_sweep.png", 30.0)
    tail.add_argument("--freqs", type=_positives, default=[0.5, 1.0, 1.5, 2.0, 2.5, 3.0], help="Hz, comma-separated")
    tail.add_argument("--amplitude", type=_positive, default=None, help="commanded servo amplitude [rad]")
    tail.add_argument("--window", type=_positive, default=10.0, help="averaging window at the end [s] (default 10)")

    glide = experiment(sub, "glide", "seed Fig. 5: passive glides of the ballasted ray", _glide, "raybot_full",
                       "glide.csv and glide.png", 24.0)
    glide.add_argument("--ballast-x", type=_floats, default=[0.0, 0.03, 0.06, 0.09],
                       help="ballast positions along body X [m], comma-separated")
    glide.add_argument("--ballast-mass", type=_positive, default=0.6, help="ballast [kg] (default 0.6)")
    glide.add_argument("--depth", type=_finite, default=3.0, help="start depth [m] (default 3)")
    glide.add_argument("--window", type=_positive, default=4.0, help="averaging window at the end [s] (default 4)")

    man = experiment(sub, "maneuvers", "seed Fig. 11: straight swim, turn, dive and surface", _maneuvers, None,
                     "maneuver_<name>.csv and .png", 30.0, "raybot_full for straight and turn, raybot_dive for the dive")
    man.add_argument("--names", type=lambda s: [n.strip() for n in s.split(",")], default=None,
                     help="comma-separated subset of straight,turn,dive")

    from .study import command as study_command, plot as study_plot
    for name, module, text in (("study", study_command, "a parameter study (grid or sample) on Dask, one table"),
                               ("plot", study_plot, "plot a metric of a study against an input")):
        p = sub.add_parser(name, help=text, description=module.__doc__)
        module.add_arguments(p)
        p.set_defaults(handler=module.run)

    docs = sub.add_parser("docs", help="regenerate docs/fmu-ports.md (ports) or ssp/<vehicle>/ (ssp)")
    docs.add_argument("what", choices=("ports", "ssp"))
    out(docs, "ports: DIR/fmu-ports.md (default: stdout); ssp: DIR/<vehicle>/ (default ssp)", legacy=".md",
        default=None)
    docs.set_defaults(handler=_docs)

    from .viewer import live, movie, replay
    for command in (run, simulate, swim, cil):
        live.add_arguments(command)
    for name, module, text in (("view", replay, "replay a results CSV in 3D in the browser (viser)"),
                               ("movie", movie, "render a results CSV to DIR/<name>.mp4 (or .gif, .png), headless")):
        module.add_arguments(sub.add_parser(name, help=text))
        sub.choices[name].set_defaults(handler=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; returns the exit status (2: a user mistake, told in one line on stderr)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, --version (0) or a bad argument (2, told by _Parser.error)
        return stop.code
    try:
        _settle(args)
        for note in getattr(args, "notes", ()):
            _note(note)
        return args.handler(args)
    except (RaybotError, OSError) as exc:  # OSError: a path the user named cannot be read or written
        print(f"raybot-fmu: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("raybot-fmu: interrupted (exit status 130)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
