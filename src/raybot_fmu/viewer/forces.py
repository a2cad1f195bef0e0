"""The force arrows of a recorded run, one kind per colour: the hydro FMU's total fluid force and its parts, and
the tendons' pulls.

Fluid forces: `hydro.<body>.F[1..3]` (the total) and `hydro.<body>.F_<part>[1..3]` (buoyancy, added mass, drag,
lift, reactive thrust; the parts sum to the total, docs/fmu-ports.md), body frame, drawn from the body's shape
centre as R(q) F. Gravity is not a fluid load (the dynamics applies it): buoyancy is the water's push alone.
Tendons: `actuator.<route>.tension` [N] along the route's polyline (the horn at the servo angle
`actuator.servo_angle`, shaft centre c, axis s: c + Rot(s, theta) horn in the base frame, then the guide points
fixed in their bodies): a segment between two bodies pulls each end towards the other with the tension, drawn at
that point; segments inside one body (the horn to the exit guide on the base) only load that body internally and
are not drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..spatial import quat_from_axis_angle, quat_to_R, rotate


@dataclass(frozen=True)
class Kind:
    name: str
    label: str
    colour: tuple[int, int, int]
    swatch: str  # the coloured square of the legend (its colour is the arrows')


KINDS = (Kind("total", "fluid force F (the sum of the parts)", (220, 30, 30), "\U0001f7e5"),
         Kind("buoyancy", "buoyancy", (30, 110, 230), "\U0001f7e6"),
         Kind("added_mass", "added-mass force", (150, 60, 200), "\U0001f7ea"),
         Kind("drag", "drag", (245, 140, 20), "\U0001f7e7"),
         Kind("lift", "lift / normal force", (40, 170, 60), "\U0001f7e9"),
         Kind("reactive", "reactive thrust", (235, 195, 0), "\U0001f7e8"),
         Kind("tendon", "tendon pull", (140, 90, 40), "\U0001f7eb"))
PARTS = tuple(k.name for k in KINDS if k.name not in ("total", "tendon"))


@dataclass(frozen=True)
class Arrows:
    """Arrows of one kind over a run: starts (n, m, 3) inertial [m] and vectors (n, m, 3) inertial [N]."""

    starts: np.ndarray
    vectors: np.ndarray

    @property
    def largest(self) -> float:
        return float(np.linalg.norm(self.vectors, axis=2).max())


def _fluid(recording, centres, R, kind: str) -> Arrows | None:
    suffix = "F" if kind == "total" else f"F_{kind}"
    have = [i for i, b in enumerate(recording.bodies) if f"hydro.{b}.{suffix}[1]" in recording.signals]
    if not have:
        return None
    force = np.stack([np.column_stack([recording.signals[f"hydro.{recording.bodies[i]}.{suffix}[{k}]"]
                                       for k in (1, 2, 3)]) for i in have], axis=1)
    return Arrows(centres[:, have], np.einsum("nkij,nkj->nki", R[:, have], force))


def _tendons(recording, spec, R) -> Arrows | None:
    actuator = spec.actuator
    if actuator is None or actuator.tendon is None:
        return None
    chain = [actuator.base] + [h.child for h in actuator.hinges]
    base = recording.bodies.index(actuator.base) if actuator.base in recording.bodies else None
    theta = recording.signals.get("actuator.servo_angle", np.zeros_like(recording.time))
    starts, vectors = [], []
    for route in actuator.tendon.routes:
        tension = recording.signals.get(f"actuator.{route.name}.tension")
        names = [chain[0]] + [chain[k] for k in route.bodies]
        if tension is None or base is None or any(n not in recording.bodies for n in names):
            continue
        horn = actuator.servo.position + rotate(quat_from_axis_angle(actuator.servo.axis, theta), route.horn)
        local = [horn] + [np.broadcast_to(p, horn.shape) for p in route.points]  # (n, 3) each, in its body
        world = [recording.r[:, recording.bodies.index(n)] + np.einsum("nij,nj->ni", R[:, recording.bodies.index(n)], p)
                 for n, p in zip(names, local)]
        for a, b in zip(range(len(names) - 1), range(1, len(names))):
            if names[a] == names[b]:
                continue
            along = world[b] - world[a]
            unit = along / np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-12)
            starts += [world[a], world[b]]
            vectors += [tension[:, None] * unit, -tension[:, None] * unit]
    if not starts:
        return None
    return Arrows(np.stack(starts, axis=1), np.stack(vectors, axis=1))


def recorded_arrows(recording, spec, centres: np.ndarray) -> dict[str, Arrows]:
    """The arrows of every kind the recording has columns for; `centres` (n, bodies, 3) the shapes' centres."""
    R = quat_to_R(recording.q)
    arrows = {k.name: _fluid(recording, centres, R, k.name) for k in KINDS if k.name != "tendon"}
    arrows["tendon"] = _tendons(recording, spec, R)
    return {name: a for name, a in arrows.items() if a is not None and a.largest > 0}
