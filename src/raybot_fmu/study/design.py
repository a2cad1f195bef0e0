"""The runs of a study: a grid over some keys, a random sample over others.

  --set KEY=start:stop:n     n values evenly spaced from start to stop (both included)
  --set KEY=a,b,c            the listed values (numbers; true/false; anything else a string)
  --sample KEY=uniform(a,b)  drawn uniformly in [a, b)          (--n runs, --seed s)
  --sample KEY=loguniform(a,b)  exp of a uniform draw in [ln a, ln b), 0 < a < b
The runs are the Cartesian product of the --set values; with --sample, each of the --n sampled points is
combined with every grid point. A draw is numpy's default_rng(seed): the same seed, the same runs.
"""

from __future__ import annotations

import itertools
import math
import re
from typing import Any

import numpy as np

from ..errors import RaybotError, finite_number

DISTRIBUTIONS = ("uniform", "loguniform")


class DesignError(RaybotError):
    """A --set or --sample option that cannot be read: names the option and what is wrong."""


def _split(option: str, text: str) -> tuple[str, str]:
    key, sep, spec = text.partition("=")
    if not sep or not key.strip() or not spec.strip():
        raise DesignError(f"{option} '{text}': expected KEY=VALUES")
    return key.strip(), spec.strip()


def _number(option: str, text: str, word: str) -> float:
    return finite_number(word, lambda why: DesignError(f"{option} '{text}': '{word}' {why}"))


def scalar(word: str) -> Any:
    """A value as written: an int or a float, true/false, else the string itself."""
    word = word.strip()
    if word in ("true", "false"):
        return word == "true"
    for kind in (int, float):
        try:
            value = kind(word)
        except ValueError:
            continue
        if kind is int or math.isfinite(value):
            return value
    return word


def parse_set(text: str) -> tuple[str, list]:
    """(key, values) of one --set option."""
    key, spec = _split("--set", text)
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise DesignError(f"--set '{text}': a range is start:stop:n")
        start, stop = (_number("--set", text, w) for w in parts[:2])
        try:
            n = int(parts[2])
        except ValueError:
            n = 0
        if n < 1:
            raise DesignError(f"--set '{text}': n must be an integer >= 1, got '{parts[2]}'")
        return key, [float(v) for v in np.linspace(start, stop, n)]
    values = [scalar(w) for w in spec.split(",") if w.strip()]
    if not values:
        raise DesignError(f"--set '{text}': no values")
    return key, values


def parse_sample(text: str) -> tuple[str, str, float, float]:
    """(key, distribution, a, b) of one --sample option."""
    key, spec = _split("--sample", text)
    match = re.fullmatch(r"(\w+)\(([^,()]+),([^,()]+)\)", spec.replace(" ", ""))
    if not match or match[1] not in DISTRIBUTIONS:
        raise DesignError(f"--sample '{text}': expected KEY=uniform(a,b) or KEY=loguniform(a,b)")
    a, b = _number("--sample", text, match[2]), _number("--sample", text, match[3])
    if not a < b or (match[1] == "loguniform" and a <= 0):
        raise DesignError(f"--sample '{text}': need a < b" + (" and a > 0" if match[1] == "loguniform" else ""))
    return key, match[1], a, b


def runs(grid: list[tuple[str, list]], samples: list[tuple[str, str, float, float]] = (), n: int = 0,
         seed: int = 0) -> list[dict[str, Any]]:
    """The inputs of every run, in order: the sampled points (outer) times the grid (inner)."""
    keys = [k for k, _ in grid] + [k for k, *_ in samples]
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        raise DesignError(f"the key '{repeated[0]}' is given twice (--set/--sample)")
    if samples and n < 1:
        raise DesignError("--sample needs --n, the number of sampled points (>= 1)")
    if seed < 0:
        raise DesignError(f"--seed must be >= 0, got {seed}")
    rng = np.random.default_rng(seed)
    drawn = {}
    for key, dist, a, b in samples:
        u = rng.uniform(0.0, 1.0, n)
        drawn[key] = a + (b - a) * u if dist == "uniform" else np.exp(math.log(a) + math.log(b / a) * u)
    points = [{k: float(v[i]) for k, v in drawn.items()} for i in range(n)] if samples else [{}]
    grid_points = [dict(zip([k for k, _ in grid], combo)) for combo in itertools.product(*(v for _, v in grid))]
    return [{**g, **p} for p in points for g in grid_points]
