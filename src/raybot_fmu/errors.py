"""The project's error types: every user mistake is reported with where it happened."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np


class RaybotError(Exception):
    """Base of all errors raised for a user's input (not for programming errors)."""


def finite_number(text, refuse: Callable[[str], RaybotError]) -> float:
    """float(text) when it reads as a finite number; else raise refuse(why), why = "is not a number" or
    "is not finite" (the caller's error names where the text came from)."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise refuse("is not a number") from None
    if not math.isfinite(value):
        raise refuse("is not finite")
    return value


class VehicleFileError(RaybotError):
    """A vehicle description is invalid: names the file, the section and the key."""

    def __init__(self, source: str, section: str, key: str | None, message: str):
        self.source, self.section, self.key, self.message = source, section, key, message
        where = f"{source}: [{section}]" + (f" key '{key}'" if key else "")
        super().__init__(f"{where}: {message}")


class DivergedError(RaybotError):
    """The integration blew up: a body's state, or the loads of a finite state, are no longer finite after a
    step; names the body, the time and the step."""

    def __init__(self, body: str, time: float, time_step: float):
        self.body, self.time, self.time_step = body, time, time_step
        super().__init__(f"body '{body}' at t = {time:.6g} s: its state or loads are no longer finite after a step of "
                         f"{time_step:g} s; the integration diverged (a time step too large for the stiffest "
                         f"load: lower [solver] time_step or --step-size)")


class InputValueError(RaybotError):
    """A run-time input is unusable (NaN, infinite): names the variable and the simulation time."""

    def __init__(self, variable: str, time: float, message: str):
        self.variable, self.time, self.message = variable, time, message
        super().__init__(f"input '{variable}' at t = {time:.6g} s: {message}")


def refuse_non_finite(names, time: float, arrays: dict) -> None:
    """Raise InputValueError for the first NaN/inf entry of arrays {name: (rows, k)}, row i called names[i]:
    '<names[i]>.<name>[j]' (j from 1; no index when k = 1). Returns when every entry is finite."""
    for name, value in arrays.items():
        bad = np.argwhere(~np.isfinite(value))
        if bad.size:
            row, k = bad[0]
            index = f"[{k + 1}]" if value.shape[1] > 1 else ""
            raise InputValueError(f"{names[row]}.{name}{index}", float(time), f"must be finite, got {value[row, k]}")
