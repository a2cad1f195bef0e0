"""FMU ports as data: the one place where every FMU variable is declared.

A component (see `component.py`) lists its ports; the FMU adapter registers its variables from
that list, the SSD writer its connectors and parameter set, and the docs their tables — so FMUs,
SSD and docs cannot drift apart. All ports are FMI 2.0 Reals with structured names
(`disc.F[1]`, `tail1.tau`, the matrix entry `disc.I[2,3]`), SI units and a named frame.
"""

from __future__ import annotations

import hashlib
import html
import itertools
import math
import re
from dataclasses import dataclass
from typing import Iterable, Sequence

from ..compiled import Parameter

CAUSALITIES = ("input", "output", "parameter")
VARIABILITY = {"input": "continuous", "output": "continuous", "parameter": "fixed"}

# SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) of the unit symbols ports may use.
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS = {
    "1": (0, 0, 0, 0, 0, 0, 0, 0), "kg": (1, 0, 0, 0, 0, 0, 0, 0), "m": (0, 1, 0, 0, 0, 0, 0, 0),
    "s": (0, 0, 1, 0, 0, 0, 0, 0), "A": (0, 0, 0, 1, 0, 0, 0, 0), "K": (0, 0, 0, 0, 1, 0, 0, 0),
    "mol": (0, 0, 0, 0, 0, 1, 0, 0), "cd": (0, 0, 0, 0, 0, 0, 1, 0), "rad": (0, 0, 0, 0, 0, 0, 0, 1),
    "N": (1, 1, -2, 0, 0, 0, 0, 0), "Pa": (1, -1, -2, 0, 0, 0, 0, 0), "J": (1, 2, -2, 0, 0, 0, 0, 0),
    "W": (1, 2, -3, 0, 0, 0, 0, 0), "V": (1, 2, -3, -1, 0, 0, 0, 0), "Hz": (0, 0, -1, 0, 0, 0, 0, 0),
}
_INDICES = r"(\[[1-9][0-9]*(,[1-9][0-9]*)*\])?"
_NAME = re.compile(rf"^[A-Za-z_][A-Za-z0-9_]*{_INDICES}(\.[A-Za-z_][A-Za-z0-9_]*{_INDICES})*$")
_FACTOR = re.compile(r"^([A-Za-z]+|1)(-?[0-9]+)?$")


def unit_exponents(unit: str) -> dict[str, int]:
    """SI base exponents of a unit written as `a.b2/c.d`, e.g. "N.m" -> {kg: 1, m: 2, s: -2}."""
    total = [0] * len(_BASE)
    numerator, *rest = unit.split("/")
    if len(rest) > 1 or not unit:
        raise ValueError(f"unit '{unit}': write it as 'a.b/c.d' with at most one '/'")
    for sign, part in ((1, numerator), (-1, rest[0] if rest else "")):
        for factor in filter(None, part.split(".")):
            match = _FACTOR.match(factor)
            if not match or match.group(1) not in _SYMBOLS:
                raise ValueError(f"unit '{unit}': unknown factor '{factor}' (known: {', '.join(_SYMBOLS)})")
            power = int(match.group(2) or 1)
            total = [t + sign * power * e for t, e in zip(total, _SYMBOLS[match.group(1)])]
    return {b: e for b, e in zip(_BASE, total) if e}


@dataclass(frozen=True)
class Port:
    """One FMI Real variable: structured name, causality, SI unit, frame, description, start value.

    `frame` names the frame a vector component is expressed in ("inertial", "body:disc",
    "joint:tail1", ...) or "-" for scalars without one. `start` is the FMU's default value: for
    parameters the vehicle's value, for inputs the value assumed before the first exchange.
    """

    name: str
    causality: str
    unit: str
    frame: str
    description: str
    start: float = 0.0
    min: float | None = None  # the FMI min/max attributes: bounds the value must keep (None: unbounded)
    max: float | None = None

    def __post_init__(self):
        if not _NAME.match(self.name):
            raise ValueError(f"port name '{self.name}' is not an FMI structured name like 'disc.F[1]' or 'disc.I[2,3]'")
        if self.causality not in CAUSALITIES:
            raise ValueError(f"port '{self.name}': causality must be one of {CAUSALITIES}, got '{self.causality}'")
        unit_exponents(self.unit)
        if not self.frame or not self.description:
            raise ValueError(f"port '{self.name}': frame and description are required")
        if not math.isfinite(self.start):
            raise ValueError(f"port '{self.name}': start value must be finite, got {self.start}")
        low, high = (-math.inf if self.min is None else self.min), (math.inf if self.max is None else self.max)
        if not low <= self.start <= high:
            raise ValueError(f"port '{self.name}': start value {self.start} is outside [{low}, {high}]")

    @property
    def variability(self) -> str:
        return VARIABILITY[self.causality]


_BOUND = re.compile(r"^(>=?|<=?) (pi/2|pi|-?[0-9.]+(?:e-?[0-9]+)?)$")
_CONSTANTS = {"pi": math.pi, "pi/2": math.pi / 2}


def rule_bounds(rule: str) -> tuple[float | None, float | None]:
    """(min, max) a parameter's rule implies, read from its leading clauses ("must be finite and > 0" ->
    (0, None), "must be finite, > 0, <= pi ..." -> (0, pi), "must stay 0 ..." -> (0, 0)); None: not bounded
    (or bounded in a way min/max cannot say, like "positive definite"). A strict bound gives the same min:
    FMI's min and max are inclusive."""
    if rule.startswith("must stay 0"):
        return 0.0, 0.0
    head = rule.split(" (")[0].removeprefix("must be ").removeprefix("must stay ")
    low = high = None
    for clause in (c.strip() for c in re.split(r",| and ", head)):
        match = _BOUND.match(clause)
        if clause in ("positive", "non-negative"):
            low = 0.0
        elif match:
            value = _CONSTANTS.get(match.group(2)) or float(match.group(2))
            low, high = (value, high) if match.group(1).startswith(">") else (low, value)
    return low, high


def parameter_port(q: Parameter) -> Port:
    """The parameter port of a component's Parameter, with the min/max its rule implies (rule_bounds)."""
    low, high = rule_bounds(q.rule)
    return Port(q.name, "parameter", q.unit, q.frame, q.description, q.value, low, high)


def vector(name: str, causality: str, unit: str, frame: str, description: str,
           start: Sequence[float]) -> tuple[Port, ...]:
    """The ports name[1] .. name[n] of one vector quantity (FMI 1-based indices)."""
    return tuple(Port(f"{name}[{i + 1}]", causality, unit, frame, description, float(s))
                 for i, s in enumerate(start))


def check_ports(ports: Sequence[Port], owner: str) -> None:
    """Refuse duplicate port names."""
    seen: set[str] = set()
    for p in ports:
        if p.name in seen:
            raise ValueError(f"{owner}: port '{p.name}' is declared twice")
        seen.add(p.name)


def fingerprint(ports: Iterable[Port]) -> str:
    """Digest of the variable layout (order, names, causalities, units): equal iff value references agree."""
    text = "\n".join(f"{p.name}|{p.causality}|{p.unit}" for p in ports)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_INDEXED = re.compile(r"^(.*)\[([0-9,]+)\]$")


def _grid(indices: list[tuple[int, ...]]) -> tuple[int, ...] | None:
    """The shape (n,) or (rows, columns) when `indices` are all of name[1..n] / name[1..rows,1..columns] in
    row-major order, else None."""
    shape = tuple(max(dim) for dim in zip(*indices))
    return shape if indices == list(itertools.product(*(range(1, n + 1) for n in shape))) else None


def _rows(ports: Sequence[Port]) -> list[tuple[str, list[Port]]]:
    """Ports as table rows: the elements name[1..n] of a vector, or name[1..r,1..c] of a matrix (row-major),
    consecutive and sharing causality, unit, frame and description, collapse into one row with that label."""
    runs: list[tuple[str | None, list[Port]]] = []
    for p in ports:
        match = _INDEXED.match(p.name)
        base = match.group(1) if match else None
        if runs and base is not None and runs[-1][0] == base:
            head = runs[-1][1][0]
            if (head.causality, head.unit, head.frame, head.description) == (p.causality, p.unit, p.frame, p.description):
                runs[-1][1].append(p)
                continue
        runs.append((base, [p]))
    rows = []
    for base, run in runs:
        shape = None if base is None or len(run) == 1 else \
            _grid([tuple(int(i) for i in _INDEXED.match(p.name).group(2).split(",")) for p in run])
        if shape is None:
            rows += [(p.name, [p]) for p in run]
        else:
            rows.append((f"{base}[{','.join(f'1..{n}' for n in shape)}]", run))
    return rows


_COLUMNS = ("name", "causality", "unit", "frame", "start", "description")


def _cells(ports: Sequence[Port]) -> list[tuple[str, ...]]:
    """One tuple of `_COLUMNS` texts per table row (see `_rows`)."""
    cells = []
    for label, group in _rows(ports):
        p = group[0]
        start = ", ".join(f"{q.start + 0.0:g}" for q in group)  # + 0.0: no "-0" from round-off signs
        cells.append((label, p.causality, p.unit, p.frame, start, p.description))
    return cells


def markdown_table(ports: Sequence[Port]) -> str:
    """A Markdown table of the ports (vectors collapsed to name[1..n]) for docs/."""
    lines = ["| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    lines += [f"| `{row[0]}` | " + " | ".join(row[1:]) + " |" for row in _cells(ports)]
    return "\n".join(lines) + "\n"


def html_table(ports: Sequence[Port]) -> str:
    """The same table as `markdown_table` in HTML (an FMU's documentation/index.html)."""
    head = "".join(f"<th>{c}</th>" for c in _COLUMNS)
    rows = ["<tr>" + f"<td><code>{html.escape(row[0])}</code></td>"
            + "".join(f"<td>{html.escape(c)}</td>" for c in row[1:]) + "</tr>" for row in _cells(ports)]
    return "<table>\n<tr>" + head + "</tr>\n" + "\n".join(rows) + "\n</table>\n"
