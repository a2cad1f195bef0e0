"""Our master's communication steps in C (native/cosim_loop.c, the loop of fmi/master.py), called through ctypes.

`c_loop()` is the compiled loop: compiled at first use with the C compiler the native build finds
(`compiled.find_compiler`), cached by its content (`compiled.cached_library`), loaded once per process; or None
and the reason (no C compiler, or one that fails) — the master then steps in Python.
`CSteps(function, units, y, jacobi, t0, h, t_end)` binds the instantiated units (in stepping order) and the
master's output array `y` once; `run(k_begin, k_end, full_last)` runs those steps and returns None, or where it
stopped: (index of the unit in `units`, the FMI call, the step k, the status), the call None when an output is
not finite.

The units' FMI functions are the symbols of the libraries fmpy has loaded (`FMU2Slave.dll`; fmpy prefixes only
FMI 1.0 names, FMI 2.0 functions go by their standard names) called on fmpy's instances (`FMU2Slave.component`):
each FMU is loaded once, and its log goes through the callbacks it was instantiated with (fmpy's logger proxy)
from inside the C loop as from Python. A pythonfmu FMU runs its Python step from there as from fmpy's calls:
ctypes calls the loop without holding the interpreter lock and the FMU takes it for its step.
"""

from __future__ import annotations

import ctypes
import functools
from ctypes import c_double, c_int, c_longlong, c_void_p
from pathlib import Path
from typing import Sequence

import numpy as np

from ..compiled import CompilerError, cached_library
from .native.builder import fmi_headers

SOURCE = Path(__file__).parent / "native" / "cosim_loop.c"
CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", None)  # the C loop's call codes; None: a non-finite output


class _Unit(ctypes.Structure):
    _fields_ = [("component", c_void_p), ("set_real", c_void_p), ("do_step", c_void_p), ("get_real", c_void_p),
                ("n_in", c_longlong), ("n_out", c_longlong), ("n_fed", c_longlong), ("out_start", c_longlong),
                ("in_vr", c_void_p), ("out_vr", c_void_p), ("fed_vr", c_void_p), ("in_src", c_void_p),
                ("fed", c_void_p), ("in_values", c_void_p), ("fed_values", c_void_p)]


class _Failure(ctypes.Structure):
    _fields_ = [("unit", c_longlong), ("call", c_longlong), ("step", c_longlong), ("status", c_longlong)]


class _Loop(ctypes.Structure):
    _fields_ = [("units", c_void_p), ("n_units", c_longlong), ("jacobi", c_longlong), ("n_y", c_longlong),
                ("y", c_void_p), ("t0", c_double), ("h", c_double), ("t_end", c_double), ("failure", _Failure)]


@functools.cache
def c_loop() -> tuple[ctypes._CFuncPtr | None, str]:
    """(rb_cosim_steps of the compiled loop, ""), or (None, why there is none)."""
    try:
        path = cached_library(SOURCE.read_text(), include=(fmi_headers(),))
    except CompilerError as error:  # a compiler that is there but does not work
        return None, f"the C loop did not compile ({str(error).splitlines()[0]})"
    if path is None:
        return None, "no C compiler found (set CC, or install gcc or clang)"
    function = ctypes.CDLL(str(path)).rb_cosim_steps
    function.argtypes = [c_void_p, c_longlong, c_longlong, c_int]
    function.restype = c_int
    return function, ""


class CSteps:
    """The C loop bound to instantiated units (attributes fmu, in_vr, in_src, out_vr, out_slice, fed_vr, fed, as
    fmi.master's) and the output array y (float64, contiguous, written in place)."""

    def __init__(self, function, units: Sequence, y: np.ndarray, jacobi: bool, t0: float, h: float, t_end: float):
        self._function, self._arrays = function, []  # the arrays the C side points into stay alive with self
        self._units = (_Unit * len(units))()
        for slot, u in zip(self._units, units):
            slot.component = u.fmu.component
            slot.set_real, slot.do_step, slot.get_real = (ctypes.cast(getattr(u.fmu.dll, name), c_void_p).value
                                                          for name in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))
            slot.n_in, slot.n_out, slot.n_fed = len(u.in_vr), len(u.out_vr), len(u.fed_vr)
            slot.out_start = u.out_slice.start
            slot.in_vr, slot.out_vr, slot.fed_vr = (self._array(v, np.uint32) for v in (u.in_vr, u.out_vr, u.fed_vr))
            slot.in_src, slot.fed = self._array(u.in_src, np.int64), self._array(u.fed, np.int64)
            slot.in_values, slot.fed_values = self._array(np.zeros(len(u.in_vr))), self._array(np.zeros(len(u.fed_vr)))
        self._y = y
        self._loop = _Loop(ctypes.addressof(self._units), len(units), int(jacobi), y.size, y.ctypes.data, t0, h, t_end)
        self._address = ctypes.addressof(self._loop)

    def _array(self, values, dtype=np.float64) -> int:
        array = np.ascontiguousarray(values, dtype=dtype)
        self._arrays.append(array)
        return array.ctypes.data

    def run(self, k_begin: int, k_end: int, full_last: bool) -> tuple[int, str | None, int, int] | None:
        """Steps k_begin <= k < k_end (every output read on the last when full_last, else the fed ones); None, or
        (unit index, call, step, status) where the loop stopped."""
        if self._function(self._address, k_begin, k_end, full_last) == 0:
            return None
        f = self._loop.failure
        return f.unit, CALLS[f.call], f.step, f.status
