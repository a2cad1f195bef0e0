"""Our master's step loop in C (fmi/cosim_loop.py, fmi/native/cosim_loop.c) against its Python loop.

On the native raybot_tail SSP (its 1 ms step, 0.3 s), every run made twice in one child process, loop="c" and
loop="python" (tests/fmu_isolated.py, mode loops):
- Gauss-Seidel and Jacobi with a row every 5 steps (between rows only the fed outputs are read): bitwise equal
  times and values;
- with `inputs(t)` (a tailbeat frequency command that changes at 0.1 s) and `observe` (both: one step at a
  time): bitwise equal rows, and `observe` sees bitwise equal arrays at every step;
- a dynamics FMU driven to a non-finite state (a torque of 1e300 from 0.1 s): the same CosimError text from
  both loops (discard from fmi2DoStep at t = 0.1 s, with the FMU's log line, which its logger callback
  sent through fmpy's proxy from inside the C loop).
Where no C compiler is found (CC names none, an empty build cache) the Python loop runs and Result.info says
so. The pythonfmu FMUs' steps called from the C loop: tests/test_fmi_fmus.py (bitwise equal to the Python
loop, the same CosimError for an exception in a step). A signal mid-run with the C loop:
tests/test_cli_hostile.py.
"""

from __future__ import annotations

import pytest

from fmu_common import build, run_child, tail_vehicle

STOP = 0.3  # s: 300 steps of 1 ms
ROW = 0.005  # s: a row every 5 steps
RUNS = {
    "gauss_seidel": {"stop_time": STOP, "output_interval": ROW},
    "jacobi": {"stop_time": STOP, "output_interval": ROW, "jacobi": True},
    "inputs_observed": {"stop_time": STOP, "output_interval": ROW, "observe": True,
                        "inputs": {"controller.frequency_ref": [[0.0, 1.0], [0.1, 2.0]]}},
    "diverging": {"stop_time": STOP, "inputs": {"dynamics.tail_mid.tau": [[0.0, 0.0], [0.1, 1e300]]}},
}


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    _, ssp, _ = build(tmp_path_factory, tail_vehicle(), build="native")
    return ssp


@pytest.fixture(scope="module")
def loops(native, tmp_path_factory):
    runs = run_child("loops", {"ssp": str(native), "runs": list(RUNS.values())}, tmp_path_factory.mktemp("loops"))
    return dict(zip(RUNS, runs))


@pytest.mark.parametrize("run", ["gauss_seidel", "jacobi"])
def test_c_and_python_loops_give_bitwise_equal_rows(loops, run):
    c, python = loops[run]["c"], loops[run]["python"]
    assert (c["loop"], python["loop"]) == ("C", "Python")
    assert len(c["t"]) == round(STOP / ROW) + 1 and len(c["values"][0]) > 100
    assert c["t"] == python["t"] and c["values"] == python["values"]  # floats from JSON: equal means bitwise
    assert c["values"][-1] != c["values"][0]  # the vehicle moved: not a comparison of rest states


def test_with_inputs_and_observe_the_loops_give_bitwise_equal_rows_and_observed_steps(loops):
    c, python = loops["inputs_observed"]["c"], loops["inputs_observed"]["python"]
    assert (c["loop"], python["loop"]) == ("C", "Python")
    assert len(c["observed"]) == round(STOP / 1e-3) + 1  # the start and every step
    assert c["observed"] == python["observed"] and c["values"] == python["values"] and c["t"] == python["t"]


def test_a_diverging_fmu_gives_the_same_cosim_error_from_both_loops(loops):
    c, python = loops["diverging"]["c"], loops["diverging"]["python"]
    assert c == python
    assert c["component"] == "dynamics" and c["call"] == "fmi2DoStep"
    assert c["error"].startswith("component 'dynamics' returned discard from fmi2DoStep at t = 0.1 s; its log:")
    assert "[discard] fmi2DoStep: output" in c["error"] and "is not finite" in c["error"]


def test_without_a_c_compiler_the_python_loop_runs_and_info_says_why(native, tmp_path):
    env = {"CC": str(tmp_path / "no-such-compiler"), "RAYBOT_FMU_CACHE": str(tmp_path / "empty_cache")}
    out = run_child("no_compiler", {"ssp": str(native), "stop_time": 0.01}, tmp_path, env=env)
    assert out["loop"] == "Python" and "no C compiler found" in out["note"] and out["rows"] == 11
