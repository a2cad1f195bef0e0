"""Real-time factor of the co-simulated vehicle with three FMI masters, beside the monolithic run; profile.

Run:  .venv/bin/python benchmarks/bench_cosim.py [VEHICLE ...] [--stop-time T] [--step-size H] [--repeat N]
                                                 [--output-interval S] [--builds native,pythonfmu]
                                                 [--masters ours,ours-python,fmpy,libcosim,libcosim-pool]
                                                 [--profile]

VEHICLE: shipped names or .toml paths (default: raybot_tail and raybot_full, when shipped, else the
test vehicle tests/data/tail_test.toml). For each vehicle and build of its FMUs (--builds: "native", the
plain C FMUs, and "pythonfmu", the same compiled steps called from the host's Python), at the
communication step H (default 1 ms; every FMU makes one internal step per communication step when its
internal step is >= H), with the masters of --masters:
  monolithic   system.simulate_system at dt = H (no FMI)
  ours (GS)    raybot_fmu.fmi.master.simulate, Gauss-Seidel, step loop only, a row of every output recorded at
               every step (--output-interval S: every S seconds, as `swim` does at 0.01; between rows only the
               outputs that inputs read are read); its step loop in C where a C compiler is found (the cell
               says which loop ran)
  ours-python  the same with loop="python" (the master's Python step loop)
  fmpy         fmpy.ssp.simulation.simulate_ssp (Jacobi; including instantiation and extraction)
  libcosim     libcosimpy CosimExecution.from_ssp_file, simulate_until (step loop only), with the SSD's algorithm
               (its osp:FixedStepAlgorithm: the step H and numWorkerThreads 0, the components stepped in the
               calling thread)
  libcosim-pool  the same with the step size given to libcosim, which then makes its own fixed-step algorithm:
               a pool of one worker thread per core steps the components
RTF = simulated time / wall time (> 1: faster than real time), the best of --repeat runs and their median (the
machine is shared: the best run is the least disturbed one; the masters take turns, one run each per round,
so a load that comes and goes disturbs them alike). Under the table, per row: our master's time per step
against libcosim's and the Python loop's. Each FMI run is in a child process
(FMUs loaded there; the process ends with os._exit, see docs/fmi.md); libcosim's child has libpython
preloaded for the pythonfmu build. --profile adds a cProfile breakdown of our master's run by component: the FMUs' Python
code runs in the master's interpreter, so the profile sees the physics and the FMI layers together.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import statistics
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GROUPS = (("multibody engine", "raybot_fmu/multibody/"), ("hydrodynamic loads", "raybot_fmu/hydro/"),
          ("actuator", "raybot_fmu/actuator/"), ("controller", "raybot_fmu/controller/"),
          ("spatial helpers", "raybot_fmu/spatial.py"), ("FMI adapter (pythonfmu side)", "raybot_fmu/fmi/adapter.py"),
          ("our master", "raybot_fmu/fmi/master.py"), ("fmpy ctypes calls", "fmpy/"), ("numpy", "numpy/"))


def _ssp(vehicle: str, build: str) -> str:
    from raybot_fmu.components import components_for, vehicle_file
    from raybot_fmu.fmi.build import ensure_system
    path, spec = vehicle_file(vehicle)
    return str(ensure_system(path, components_for(spec), build=build))


def child(mode: str, vehicle: str, build: str, stop: float, h: float, profile: bool, every: float | None) -> dict:
    ssp = _ssp(vehicle, build)
    if mode in ("ours", "ours-python"):
        from raybot_fmu.fmi.master import simulate
        profiler = cProfile.Profile() if profile else None
        if profiler:
            profiler.enable()
        loop = "python" if mode == "ours-python" else None
        r = simulate(ssp, stop, h, progress=False, output_interval=every, loop=loop)
        out = {"wall": r.wall_time, "loop": r.info["loop"]}
        if profiler:
            profiler.disable()
            out["profile"] = _groups(pstats.Stats(profiler))
        return out
    if mode == "fmpy":
        from fmpy.ssp.simulation import simulate_ssp
        start = time.perf_counter()
        simulate_ssp(ssp, stop_time=stop, step_size=h)
        return {"wall": time.perf_counter() - start}
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.ERROR)
    if mode == "libcosim":  # the SSD's algorithm: its baseStepSize and numWorkerThreads
        from raybot_fmu.fmi.ssp import read_ssp
        step = read_ssp(Path(ssp)).step_size
        if step != h:
            raise SystemExit(f"libcosim runs the SSD's step {step:g} s, not --step-size {h:g}")
        execution = CosimExecution.from_ssp_file(ssp)
    else:  # libcosim-pool: a step size given, so libcosim's own fixed-step algorithm with a thread per core
        execution = CosimExecution.from_ssp_file(ssp, step_size=int(round(h * 1e9)))
    start = time.perf_counter()
    execution.simulate_until(int(round(stop * 1e9)))
    return {"wall": time.perf_counter() - start}


def _group(filename: str, function: str) -> str:
    """The code group of a profile entry; C functions (filename "~") go by their name."""
    if filename == "~":
        return "numpy" if "numpy" in function else "Python builtins (C)"
    if "importlib" in filename or filename.startswith("<frozen"):
        return "imports (instantiation)"
    return next((g for g, key in GROUPS if key in filename.replace("\\", "/")), "other Python (stdlib)")


def _groups(stats: pstats.Stats) -> dict[str, float]:
    """Own time (s) per code group, from a profile."""
    own: dict[str, float] = {}
    for (filename, _, function), (_, _, tottime, _, _) in stats.stats.items():
        group = _group(filename, function)
        own[group] = own.get(group, 0.0) + tottime
    return own


def _run_child(mode: str, vehicle: str, build: str, stop: float, h: float, profile: bool, every: float | None) -> dict:
    env = dict(os.environ)
    if mode.startswith("libcosim") and build == "pythonfmu":
        env["LD_PRELOAD"] = str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))
    done = subprocess.run([sys.executable, __file__, "--child", mode, vehicle, "--builds", build, "--stop-time",
                           str(stop), "--step-size", str(h)] + (["--profile"] if profile else [])
                          + (["--output-interval", repr(every)] if every else []),
                          env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{mode} run of {vehicle} ({build} build) failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def monolithic(vehicle: str, stop: float, h: float) -> float:
    from raybot_fmu.components import vehicle_file
    from raybot_fmu.system import compile_system, simulate_system
    model = compile_system(vehicle_file(vehicle)[1])
    start = time.perf_counter()
    simulate_system(model, stop, h, record_every=10)
    return time.perf_counter() - start


def default_vehicles() -> list[str]:
    from raybot_fmu.vehicle import vehicle_names
    shipped = [v for v in ("raybot_tail", "raybot_full") if v in vehicle_names()]
    return shipped or [str(ROOT / "tests" / "data" / "tail_test.toml")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("vehicles", nargs="*")
    parser.add_argument("--stop-time", type=float, default=1.0)
    parser.add_argument("--output-interval", type=float, default=None)
    parser.add_argument("--step-size", type=float, default=1e-3)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--builds", default="native,pythonfmu")
    parser.add_argument("--masters", default="ours,fmpy,libcosim")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        result = child(args.child, args.vehicles[0], args.builds, args.stop_time, args.step_size, args.profile,
                       args.output_interval)
        sys.stdout.write(json.dumps(result) + "\n")
        sys.stdout.flush()
        os._exit(0)
    stop, h = args.stop_time, args.step_size
    vehicles = args.vehicles or default_vehicles()
    builds, masters = args.builds.split(","), args.masters.split(",")
    titles = {"ours": "ours (Gauss-Seidel)", "ours-python": "ours, Python loop", "fmpy": "fmpy simulate_ssp",
              "libcosim": "libcosim", "libcosim-pool": "libcosim, its thread pool"}
    for v in vehicles:
        for b in builds:
            _ssp(v, b)  # build (cached) before timing anything
    rows = f"a row every {args.output_interval:g} s" if args.output_interval else "a row every step"
    print(f"real-time factor (simulated / wall time), T = {stop:g} s, H = {h:g} s, our master: {rows}; "
          f"load average {os.getloadavg()[0]:.1f} at the start\n")
    print("| vehicle | build | monolithic | " + " | ".join(titles[m] for m in masters) + " |")
    print("|---|---|---|" + "---|" * len(masters))
    profiles = {}

    def cell(w: float, loop: str | None = None, median: float | None = None) -> str:
        spread = f"; median of the runs {stop / median:.3g}" if median is not None else ""
        return f"{stop / w:.3g} ({1e3 * w / round(stop / h):.3f} ms/step{f', {loop} loop' if loop else ''}{spread})"

    ratios = []
    for v in vehicles:
        mono = cell(min(monolithic(v, stop, h) for _ in range(args.repeat)))
        for b in builds:
            runs = {m: [] for m in masters}
            for _ in range(args.repeat):  # the masters take turns
                for m in masters:
                    runs[m].append(_run_child(m, v, b, stop, h, False, args.output_interval))
            walls = {m: min(r["wall"] for r in rs) for m, rs in runs.items()}
            if args.profile:
                profiles[(v, b)] = _run_child("ours", v, b, stop, h, True, args.output_interval)["profile"]
            print(f"| {Path(v).stem} | {b} | {mono} | " + " | ".join(
                cell(walls[m], runs[m][0].get("loop"), statistics.median(r["wall"] for r in runs[m])) for m in masters)
                + " |", flush=True)
            if "ours" in walls:
                ratios.append(f"{Path(v).stem}, {b}: ours ({runs['ours'][0]['loop']} loop) takes " + ", ".join(
                    f"{walls['ours'] / walls[m]:.2f}x the time per step of {titles[m]}"
                    for m in masters if m != "ours"))
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")
    for line in ratios:
        print(line)
    for (v, b), groups in profiles.items():
        total = sum(groups.values())
        print(f"\nwhere the time goes, ours (GS), {Path(v).stem}, {b} build (cProfile own time, {total:.2f} s "
              "profiled):")
        for g, t in sorted(groups.items(), key=lambda kv: -kv[1]):
            print(f"  {g:<32s} {100 * t / total:5.1f} %")


if __name__ == "__main__":
    main()
