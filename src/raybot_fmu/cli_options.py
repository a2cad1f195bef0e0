"""The options every `raybot-fmu` command declares alike (issue 12's one style), defined once: the vehicle
positional, `--out DIR` (a folder), `--stop-time`, `--progress/--no-progress`, `--scheduler` (Dask), and the
argparse types they use.
cli.py, study/ and viewer/ declare their options with these; `cli._settle` resolves the vehicle's default and
the progress default after parsing."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

REQUIRED = object()  # the vehicle default of a command whose vehicle must be given


class Deprecated(argparse.Action):
    """An old spelling of an option: stores its value into the new option's `dest`; cli.main prints a note."""

    def __init__(self, option_strings, dest, instead: str, **kwargs):
        super().__init__(option_strings, dest, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kwargs)
        self.instead = instead

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.notes = [*getattr(namespace, "notes", []), f"{option_string} is deprecated: {self.instead}"]


def finite(text: str) -> float:
    """A finite number (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got '{text}'")
    return value


def positive(text: str) -> float:
    """A finite number > 0 (argparse type): times, steps, masses."""
    value = finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got '{text}'")
    return value


def out_folder(text: str) -> Path:
    """An output folder (argparse type): absent (created) or a folder, not a file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' exists and is not a folder")
    return path


def out_folder_or(suffix: str):
    """argparse type of --out: a folder (as out_folder), or (deprecated) a file name ending in `suffix`, which
    must not be a folder and must be in a folder that exists (checked before any run)."""
    def check(text: str) -> Path:
        path = Path(text)
        if path.suffix != suffix:
            return out_folder(text)
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"'{text}' is a folder, not a file name")
        if not path.parent.is_dir():
            raise argparse.ArgumentTypeError(f"the folder '{path.parent}' of '{text}' does not exist")
        return path
    return check


def vehicle(p: argparse.ArgumentParser, default=REQUIRED, shown: str | None = None, deprecated: bool = True) -> None:
    """The vehicle, positional; `--vehicle V` its deprecated spelling where a command took that before."""
    if default is REQUIRED and not deprecated:
        p.add_argument("vehicle", metavar="VEHICLE", help="a shipped vehicle's name or a vehicle file (.toml)")
        return
    p.add_argument("vehicle", nargs="?", default=None, metavar="VEHICLE",
                   help="a shipped vehicle's name or a vehicle file (.toml)"
                        + ("" if default is REQUIRED else f"; default {shown or default}"))
    p.add_argument("--vehicle", dest="vehicle_option", action=Deprecated, instead="give the vehicle positionally")
    p.set_defaults(vehicle_default=default)


def out(p: argparse.ArgumentParser, writes: str, legacy: str | None = None, default: Path | None = Path("out")) -> None:
    """--out DIR: the output folder (created), default out/; `legacy` the suffix of a deprecated --out FILE."""
    p.add_argument("--out", type=out_folder if legacy is None else out_folder_or(legacy), default=default,
                   metavar="DIR", help="output folder, created" + (f" (default {default}/)" if default else "")
                                       + f"; writes {writes}")
    if legacy is not None:
        p.set_defaults(out_legacy=legacy)


def stop_time(p: argparse.ArgumentParser, default: float, what: str = "simulated time",
              deprecated: bool = False) -> None:
    """--stop-time S (and, where a command took it before, its deprecated spelling --duration)."""
    p.add_argument("--stop-time", type=positive, default=default, help=f"{what} [s] (default {default:g})")
    if deprecated:
        p.add_argument("--duration", dest="stop_time", type=positive, action=Deprecated, instead="use --stop-time")


def progress(p: argparse.ArgumentParser, what: str = "a progress bar on stderr") -> None:
    """--progress/--no-progress (default: when stdout is a terminal)."""
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help=f"{what} (default: when stdout is a terminal)")


def scheduler(p: argparse.ArgumentParser, what: str = "") -> None:
    """--scheduler tcp://HOST:PORT: the Dask cluster to run on (default $RAYBOT_FMU_SCHEDULER, else embedded)."""
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler's cluster (default $RAYBOT_FMU_SCHEDULER, else an embedded local "
                        "cluster)" + (f"; {what}" if what else ""))
