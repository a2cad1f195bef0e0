"""CIL suite of the default TailbeatController (heading and speed loops on) and the LQR and MPC designs.

Usage: python orchestration/compare_controllers.py [VEHICLE] [--out DIR]
Builds the three controller FMUs (the default from a copy of the vehicle file with
[controller.heading] (the vehicle file's gains) and [controller.speed] (default gains) enabled), runs the whole CIL suite
on each and prints the tables (the numbers of docs/control.md); plots under DIR/<controller>/.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from raybot_fmu.cli import main as cli
from raybot_fmu.components import vehicle_file


def default_with_loops(vehicle: str, work: Path) -> Path:
    """A copy of the vehicle file with the tailbeat controller's heading and speed loops switched on
    (the heading loop with the vehicle file's gains, whose sign matches its tail)."""
    path, _ = vehicle_file(vehicle)
    text = path.read_text()
    if "[controller.heading]" in text:
        at = text.index("[controller.heading]")
        text = text[:at] + text[at:].replace("enabled = false", "enabled = true", 1)
    else:
        text += "\n[controller.heading]\nenabled = true\n"
    if "[controller.speed]" not in text:
        text += "\n[controller.speed]\nenabled = true\n"
    copy = work / path.name
    copy.write_text(text)
    return copy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("vehicle", nargs="?", default="raybot_tail")
    parser.add_argument("--out", type=Path, default=Path("out/compare"))
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="raybot_compare_"))
    loops = default_with_loops(args.vehicle, work)
    assert cli(["build", str(loops), "--out", str(work / "default")]) == 0
    for kind in ("lqr", "mpc"):
        assert cli(["build", args.vehicle, "--controller", kind, "--out", str(work / kind)]) == 0
    fmus = {"default": work / "default" / "TailbeatController.fmu", "lqr": work / "lqr" / "CasadiController.fmu",
            "mpc": work / "mpc" / "CasadiController.fmu"}
    for label, fmu in fmus.items():  # `cil` ends its process: one child per controller
        print(f"\n## {label}", flush=True)
        pid = os.fork()
        if pid == 0:  # the child ends here whatever `cil` returns (else it would wait on its own helpers)
            os._exit(cli(["cil", args.vehicle, str(fmu), "--out", str(args.out / label)]))
        _, status = os.waitpid(pid, 0)
        print(f"exit status {os.waitstatus_to_exitcode(status)}", flush=True)
    sys.exit(0)


if __name__ == "__main__":
    main()
