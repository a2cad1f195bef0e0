"""The compiled dynamics step of a swimming vehicle, replayed on the inputs of a monolithic swim: µs per step and
(under callgrind) instructions per step, independent of the machine's load.

Run:  .venv/bin/python benchmarks/bench_dynamics_step.py [VEHICLE] [--steps N]
      valgrind --tool=callgrind --toggle-collect='multibody_step_*' .venv/bin/python benchmarks/bench_dynamics_step.py --steps 300 --repeat 1
      (callgrind counts the C of the step alone, in the swim's N steps, the replay's N and one check: its
      "Collected" / (2 N + 1) = instructions per dynamics step)

The swim (system.system_step at dt = 1 ms from the vehicle file's start) records each dynamics step's inputs:
the body state before it (with the constraint-system cache it carried), the fluid wrenches and the joint efforts.
The replay writes them into the compiled step's buffers (multibody.engine.compiled_step) and evaluates it; its
outputs equal the swim's states (checked). Also printed: the traced operation counts of the constraint system
(rows, the solver's factor) and of one solve, the parts the LGS factor changes (docs/multibody.md).
"""

from __future__ import annotations

import argparse
import time

import casadi
import numpy as np

from raybot_fmu.compiled import column, pattern, symbols
from raybot_fmu.components import vehicle_file
from raybot_fmu.multibody import engine, kernels
from raybot_fmu.multibody.model import constant_pattern, with_constants
from raybot_fmu.system import compile_system, default_references, initial_system_state, system_step

DT = 1e-3


def record(vehicle: str, steps: int):
    """The system model and, per dynamics step of a swim, (state before, wrenches, efforts, state after)."""
    model = compile_system(vehicle_file(vehicle)[1])
    state, references, out = initial_system_state(model), default_references(model), []
    for _ in range(steps):
        new = system_step(model, state, references, DT)
        out.append((state.body, new.wrenches, new.efforts, new.body))
        state = new
    return model, out


def replay(body_model, recorded, repeat: int) -> float:
    """Best of `repeat`: µs per evaluation of the compiled step on the recorded inputs (asserts equal outputs)."""
    kernel = engine.compiled_step(body_model)
    N = body_model.n_bodies
    x, u, _, h = kernel.inputs
    h[0] = DT
    rows = []
    for before, wrenches, efforts, _ in recorded:
        row = np.zeros(x.size)
        row[:19 * N] = np.concatenate([before.r.ravel(), before.q.ravel(), before.nu.ravel(), before.acceleration.ravel()])
        row[19 * N:] = before.system if before.system is not None else 0.0
        rows.append((row, np.concatenate([wrenches.ravel(), efforts])))
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for row, inputs in rows:
            x[...] = row
            u[...] = inputs
            kernel.evaluate()
        best = min(best, (time.perf_counter() - start) / len(rows))
    x[...], u[...] = rows[-1]
    kernel.evaluate()
    after = recorded[-1][3]
    assert np.array_equal(kernel.outputs[0][:3 * N], after.r.ravel()), "the replay does not reproduce the swim"
    return best * 1e6


def operations(model) -> dict[str, int]:
    """Traced operations (CasADi instructions) of the constraint rows, rows + factor, and one solve."""
    N, keep = model.n_bodies, constant_pattern(model)
    r_sx, r = symbols("r", (N, 3))
    q_sx, q = symbols("q", (N, 4))
    c_sx, c = symbols("c", (int(keep.sum()),))
    n_rows = len(kernels.solver_rows(model))
    m_sx, mask = symbols("mask", (n_rows,))
    m = with_constants(model, c, keep)
    err, J_all = kernels.system_rows(m, r, q)
    J = J_all[kernels.solver_rows(m)]
    parts = kernels.factor(m, J, mask)

    def count(inputs, outputs):
        return casadi.Function("f", inputs, [column(o) for o in outputs], {"cse": True}).n_instructions()

    flat = np.concatenate([np.ravel(p) for p in parts])
    keep_data = pattern(flat)
    d_sx, d = symbols("d", (int(keep_data.sum()),))
    full = np.zeros(flat.shape, dtype=object)
    full[keep_data] = list(d)
    data, at = [], 0
    for p in parts:
        data.append(full[at:at + np.size(p)].reshape(np.shape(p)))
        at += np.size(p)
    b_sx, b = symbols("b", (n_rows,))
    dlam, _ = kernels.solve(m, data, b)
    return {"rows": count([r_sx, q_sx, c_sx, m_sx], [err, J]),
            "rows + factor": count([r_sx, q_sx, c_sx, m_sx], [err, J, *parts]),
            "solve": count([d_sx, b_sx, c_sx], [dlam])}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("vehicle", nargs="?", default="raybot_full")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    model, recorded = record(args.vehicle, args.steps)
    iterations = np.array([after.iterations for *_, after in recorded])
    print(f"{args.vehicle}: {args.steps} dynamics steps of a swim, position iterations per step: mean "
          f"{iterations.mean():.2f}, max {iterations.max()}; all converged: {all(a.converged for *_, a in recorded)}")
    print(f"compiled step replayed: {replay(model.body, recorded, args.repeat):.1f} µs/step (best of {args.repeat})")
    print("traced operations:", ", ".join(f"{k} {v}" for k, v in operations(model.body).items()))


if __name__ == "__main__":
    main()
