"""Visualizer.fmu: the live viewer as one more component of an SSP (needs the 'view' extra). It is a viewer: it runs
viser in the host's Python, so it has only the pythonfmu build, also in an SSP whose other FMUs are native.

Inputs: every body's pose, `<body>.r[1..3]` (inertial, m) and `<body>.q[1..4]` (w, x, y, z, body to inertial) —
the names of the dynamics FMU's outputs, so the SSP connects them by name. Parameters: the viewer's `port` and
`frame_rate`, and each body's shape, `<body>.shape[k]` (the dimensions of the vehicle file's shape kind, m) and
`<body>.shape_center[1..3]` (body frame, m). No outputs, no state: a step draws the poses if a frame is due
(viewer/live.py) and changes nothing else, so a rollback needs nothing restored.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Mapping

import numpy as np

from ..fmi.component import ComponentSpec
from ..fmi.ports import Port, vector
from ..spec import Shape
from ..vehicle import load_vehicle
from .live import FRAME_RATE, LiveStream
from .scene import body_shape


class Visualizer:
    """The Component (fmi/component.py) of Visualizer.fmu for a vehicle file."""

    def __init__(self, vehicle: Path):
        self.spec = load_vehicle(vehicle)
        ports = [Port("port", "parameter", "1", "-", "TCP port of the viewer's web page", 8080.0, 1.0, 65535.0),
                 Port("frame_rate", "parameter", "Hz", "-", "frames drawn per wall-clock second", FRAME_RATE, 0.01)]
        for b in self.spec.bodies:
            shape = body_shape(self.spec, b.name)
            ports += vector(f"{b.name}.shape", "parameter", "m", f"body:{b.name}",
                            f"{shape.kind} dimensions (vehicle file shape)", shape.dimensions)
            ports += vector(f"{b.name}.shape_center", "parameter", "m", f"body:{b.name}", "shape centre", shape.center)
        for b in self.spec.bodies:
            ports += vector(f"{b.name}.r", "input", "m", "inertial", "position of the body origin", (0.0, 0.0, 0.0))
            ports += vector(f"{b.name}.q", "input", "1", f"body:{b.name}->inertial",
                            "unit quaternion (w, x, y, z), body to inertial", (1.0, 0.0, 0.0, 0.0))
        self.ports = tuple(ports)
        self.internal_step = math.inf  # one draw per communication step at most
        self.stream: LiveStream | None = None

    def configure(self, parameters: Mapping[str, float]) -> None:
        bodies = []
        for b in self.spec.bodies:
            shape = body_shape(self.spec, b.name)
            dims = tuple(parameters[f"{b.name}.shape[{k + 1}]"] for k in range(len(shape.dimensions)))
            centre = tuple(parameters[f"{b.name}.shape_center[{k + 1}]"] for k in range(3))
            bodies.append(dataclasses.replace(b, shape=Shape(shape.kind, dims, centre)))
        spec = dataclasses.replace(self.spec, bodies=tuple(bodies))
        if self.stream is not None:
            self.stream.close()
        self.stream = LiveStream(spec, int(parameters["port"]), parameters["frame_rate"])

    def outputs(self) -> np.ndarray:
        return np.zeros(0)

    def step(self, t: float, dt: float, inputs: np.ndarray) -> np.ndarray:
        pose = inputs.reshape(len(self.spec.bodies), 7)
        self.stream.poses(t + dt, pose[:, :3], pose[:, 3:])
        return np.zeros(0)

    def get_state(self):
        return ()

    def set_state(self, state) -> None:
        pass


def make_component(vehicle: Path) -> Visualizer:
    return Visualizer(vehicle)


VISUALIZER = ComponentSpec("visualizer", "Visualizer", "raybot_fmu.viewer.fmu:make_component", pythonfmu_only=True)
