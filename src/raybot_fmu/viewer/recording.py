"""A run to replay: body poses and every column (forces where recorded: viewer/forces.py) from any of the project's
CSVs.

Three column namings are understood, one reader for all:
- `run` (monolithic): `<body>.x, .y, .z, .qw, .qx, .qy, .qz`;
- our FMI master (`simulate`, `swim`) and fmpy's `simulate_ssp`: the SSP's `<component>.<connector>` names,
  `dynamics.<body>.r[1..3]`, `dynamics.<body>.q[1..4]`;
- one component's own variable names (a libcosim file observer of the dynamics FMU, one CSV per component,
  `<instance>_<date>.csv`, columns `Time, StepCount, <variable>...`, matrix entries like `bob.I[1,1]` unquoted):
  `<body>.r[1..3]`, ...
Positions are of the body origin in the inertial frame (Z up, surface z = 0); quaternions (w, x, y, z), body to
inertial (docs/fmu-ports.md).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RaybotError

POSE_NAMINGS = (  # (position columns, quaternion columns) of a body b, in the order tried
    (("{b}.x", "{b}.y", "{b}.z"), ("{b}.qw", "{b}.qx", "{b}.qy", "{b}.qz")),
    tuple(tuple(f"dynamics.{{b}}.{v}[{k}]" for k in ks) for v, ks in (("r", (1, 2, 3)), ("q", (1, 2, 3, 4)))),
    tuple(tuple(f"{{b}}.{v}[{k}]" for k in ks) for v, ks in (("r", (1, 2, 3)), ("q", (1, 2, 3, 4)))),
)


TIME_COLUMNS = ("time", "Time")  # ours, fmpy's; libcosim's file observer


@dataclass(frozen=True)
class Recording:
    """Samples of a run: time (n,), r (n, bodies, 3) inertial, q (n, bodies, 4), and every column by name
    (`signals`: the plots, the forces)."""

    source: str
    time: np.ndarray
    bodies: tuple[str, ...]
    r: np.ndarray
    q: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def index_at(self, t: float) -> int:
        """The last sample at or before time t, to 1 ns (the first one before the start)."""
        return int(np.clip(np.searchsorted(self.time, t + 1e-9, side="right") - 1, 0, len(self.time) - 1))


def _header(path: Path) -> list[str]:
    try:
        with open(path, newline="") as f:
            row = next(csv.reader(f), None)
    except (OSError, UnicodeDecodeError) as exc:
        raise RaybotError(f"{path}: cannot read the results file ({exc.__class__.__name__}: {exc})") from None
    if not row:
        raise RaybotError(f"{path}: empty file, expected a CSV with a header row")
    names = []  # libcosim's file observer writes a matrix entry `bob.I[1,1]` unquoted: its comma splits the field
    for name in row:
        if names and names[-1].count("[") > names[-1].count("]"):
            names[-1] += "," + name
        else:
            names.append(name)
    return [name.strip().strip('"') for name in names]


def pose_columns(names: list[str], body: str):
    """The (position, quaternion) column names of `body` in the first naming the header has, else None."""
    present = set(names)
    for position, quaternion in POSE_NAMINGS:
        cols = [c.format(b=body) for c in (*position, *quaternion)]
        if all(c in present for c in cols):
            return cols
    return None


def body_names(names: list[str]) -> list[str]:
    """Bodies with a complete pose in a header, in the order of their first column."""
    bodies = []
    for name in names:
        for suffix in (".x", ".r[1]"):
            if name.endswith(suffix):
                body = name[: -len(suffix)].removeprefix("dynamics.")
                if body not in bodies and pose_columns(names, body) is not None:
                    bodies.append(body)
    return bodies


def read_recording(path: Path) -> Recording:
    """Read a results CSV (see the module docstring); one-line RaybotError for a missing or unusable file."""
    path = Path(path)
    if not path.is_file():
        raise RaybotError(f"{path}: no such results file")
    names = _header(path)
    time = next((n for n in TIME_COLUMNS if n in names), None)
    if time is None:
        raise RaybotError(f"{path}: no 'time' column in the header (nor libcosim's 'Time')")
    bodies = body_names(names)
    if not bodies:
        raise RaybotError(f"{path}: no body pose columns (expected <body>.x .. <body>.qz, "
                          "dynamics.<body>.r[1..3] and .q[1..4], or <body>.r[1..3] and .q[1..4])")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise RaybotError(f"{path}: not a numeric CSV below the header ({exc})") from None
    if data.shape[0] == 0 or data.shape[1] != len(names):
        raise RaybotError(f"{path}: {data.shape[1] if data.size else 0} values per row for {len(names)} columns "
                          "in the header, or no rows")
    if not np.all(np.isfinite(data)):
        row, col = np.argwhere(~np.isfinite(data))[0]
        raise RaybotError(f"{path}: column '{names[col]}' at t = {data[row, names.index(time)]:g} s is not finite")
    column = {n: data[:, k] for k, n in enumerate(names)}
    poses = np.stack([np.column_stack([column[c] for c in pose_columns(names, b)]) for b in bodies], axis=1)
    q = poses[:, :, 3:]
    norm = np.linalg.norm(q, axis=2, keepdims=True)
    q = np.where(norm > 0, q / np.where(norm > 0, norm, 1.0), np.array([1.0, 0.0, 0.0, 0.0]))  # an all-zero start
    return Recording(str(path), column[time], tuple(bodies), poses[:, :, :3], q, column)
