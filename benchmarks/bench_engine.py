"""Microseconds per step of the compiled multibody step against MuJoCo's mj_step on the same mechanism.

Run:  .venv/bin/pip install mujoco && .venv/bin/python benchmarks/bench_engine.py [--steps N] [--repeat R]

For each case the vehicle spec is written as the equivalent MJCF (the same bodies, masses, inertias about
the same CGs, the same hinge joints at the same anchors and axes, the same initial joint angles and rates and
root velocity; gravity; no contacts) and both engines step it at dt = 1 ms from the same state:
- ours: the whole step compiled to C (multibody.engine.compiled_step, the code RigidBodyDynamics.fmu
  carries), evaluated in a loop, each step from the state the last one ended in (`evaluate` and a copy of x+
  into x, ~0.5 us of overhead), and `multibody.step` (the Python
  call with its state object);
- MuJoCo: `mj_step(model, data, nstep)` (its C loop, Euler integrator, generalized coordinates).
Every number is the best of --repeat timed runs (default 5), in the same process, ours and MuJoCo taking turns.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_multibody import hinge_chain  # noqa: E402

from raybot_fmu.multibody import compile_model, engine, initial_state, step  # noqa: E402
from raybot_fmu.spatial import quat_conj, quat_mul, rotate  # noqa: E402
from raybot_fmu.vehicle import load_vehicle  # noqa: E402

DT = 1e-3


def mjcf(spec) -> str:
    """The MJCF of a tree of bodies joined by hinges (free root, or jointed to "world"), in the design pose
    with the joints' initial angles applied by MuJoCo's qpos (see initial_qpos)."""
    names = [b.name for b in spec.bodies]
    children = {n: [] for n in names + ["world"]}
    for j in spec.joints:
        if j.kind != "hinge":
            raise ValueError(f"joint '{j.name}': only hinge joints are written as MJCF here")
        children[j.parent].append(j)
    bodies = {b.name: b for b in spec.bodies}
    rooted = [j.child for j in children["world"]]
    roots = rooted or [spec.root or names[0]]

    def frame(name, parent):
        b = bodies[name]
        q_parent = np.array([1.0, 0, 0, 0]) if parent is None else np.asarray(bodies[parent].orientation, float)
        r_parent = np.zeros(3) if parent is None else np.asarray(bodies[parent].position, float)
        pos = rotate(quat_conj(q_parent), np.asarray(b.position, float) - r_parent)
        quat = quat_mul(quat_conj(q_parent), np.asarray(b.orientation, float))
        return " ".join(f"{x:.17g}" for x in pos), " ".join(f"{x:.17g}" for x in quat)

    def body_xml(name, parent, joint, indent):
        b = bodies[name]
        pos, quat = frame(name, parent)
        I = np.asarray(b.inertia, float)
        pad = "  " * indent
        lines = [f'{pad}<body name="{name}" pos="{pos}" quat="{quat}">']
        if joint is None:
            lines.append(f'{pad}  <freejoint name="{name}_free"/>')
        else:
            axis = rotate(quat_conj(np.asarray(b.orientation, float)),
                          rotate(np.asarray(bodies[joint.parent].orientation, float), np.asarray(joint.axis, float))) \
                if joint.parent != "world" else rotate(quat_conj(np.asarray(b.orientation, float)),
                                                       np.asarray(joint.axis, float))
            anchor = " ".join(f"{x:.17g}" for x in joint.child_anchor)
            lines.append(f'{pad}  <joint name="{joint.name}" type="hinge" pos="{anchor}" '
                         f'axis="{" ".join(f"{x:.17g}" for x in axis)}" damping="0"/>')
        cg = " ".join(f"{x:.17g}" for x in b.center_of_gravity)
        full = " ".join(f"{x:.17g}" for x in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))
        lines.append(f'{pad}  <inertial pos="{cg}" mass="{b.mass:.17g}" fullinertia="{full}"/>')
        for j in children[name]:
            lines += body_xml(j.child, name, j, indent + 1)
        lines.append(f"{pad}</body>")
        return lines

    world = []
    for root in roots:
        joint = next((j for j in children["world"] if j.child == root), None)
        world += body_xml(root, None, joint, 2)
    return "\n".join(['<mujoco model="bench">',
                      f'  <option timestep="{DT}" gravity="0 0 {-spec.gravity}" integrator="Euler">',
                      '    <flag contact="disable"/>', "  </option>", "  <worldbody>", *world, "  </worldbody>",
                      "</mujoco>"])


def mujoco_state(mj, spec, model, data):
    """Initial joint angles and rates of the spec in MuJoCo's coordinates (free root: its pose and velocity)."""
    import mujoco
    for j in spec.joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j.name)
        data.qpos[model.jnt_qposadr[jid]] = j.initial[0]
        data.qvel[model.jnt_dofadr[jid]] = j.initial_rate[0]
    if not any("world" in (j.parent, j.child) for j in spec.joints):
        data.qvel[:3] = rotate(np.asarray(spec.initial.orientation, float), np.asarray(spec.initial.velocity, float))
        data.qvel[3:6] = spec.initial.angular_velocity  # free joint: body-frame angular velocity
    mujoco.mj_forward(model, data)


def best_in_turns(fns, n_steps, repeat):
    """Microseconds per step of each fn(n) -> the best of `repeat` timed runs, the fns taking turns (one run each
    per round), so a load that comes and goes disturbs them alike."""
    best = [np.inf] * len(fns)
    for _ in range(repeat):
        for k, (fn, n) in enumerate(zip(fns, n_steps)):
            t0 = time.perf_counter()
            fn(n)
            best[k] = min(best[k], (time.perf_counter() - t0) / n * 1e6)
    return best


def bench(name, spec, n_steps, repeat):
    import mujoco
    model = compile_model(spec)
    state = initial_state(model, spec)
    kernel = engine.compiled_step(model)
    w, u = np.zeros((model.n_bodies, 6)), np.zeros(model.coords.size)
    for _ in range(20):
        state = step(model, state, w, u, DT)

    def python_steps(n):
        s = state
        for _ in range(n):
            s = step(model, s, w, u, DT)

    x_in, x_out = kernel.inputs[0], kernel.outputs[0]

    def compiled_steps(n):
        for _ in range(n):  # each step from the state the last one ended in, as mj_step's do
            kernel.evaluate()
            np.copyto(x_in, x_out)

    mj_model = mujoco.MjModel.from_xml_string(mjcf(spec))
    mj_data = mujoco.MjData(mj_model)
    mujoco_state(mujoco, spec, mj_model, mj_data)
    ours_c, ours_py, theirs = best_in_turns(
        [compiled_steps, python_steps, lambda n: mujoco.mj_step(mj_model, mj_data, nstep=n)],
        [n_steps, max(n_steps // 5, 50), n_steps], repeat)
    return name, model.n_bodies, model.constraints.n_rows, ours_c, ours_py, theirs


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    cases = [("chain3, LGS", hinge_chain(3)), ("chain9, LGS", hinge_chain(9)),
             ("chain9, sequential", hinge_chain(9, "sequential")), ("double_pendulum", load_vehicle("double_pendulum"))]
    print("| case | bodies | rows | ours, compiled step | ours, `multibody.step` | MuJoCo `mj_step` | compiled / MuJoCo |")
    print("|---|---|---|---|---|---|---|")
    for name, spec in cases:
        name, n, rows, c, py, mj = bench(name, spec, args.steps, args.repeat)
        print(f"| {name} | {n} | {rows} | {c:.1f} µs | {py:.1f} µs | {mj:.2f} µs | {c / mj:.1f}× |")


if __name__ == "__main__":
    main()
