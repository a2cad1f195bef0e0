"""The 3D scene of a vehicle in viser: its bodies' shapes, the free surface z = 0, a ground grid, the root's trail,
body frames and force arrows of each kind (viewer/forces.py) on demand; `show(r, q, arrows)` moves everything
to one sample.

Inertial frame Z up, surface at z = 0 (docs/multibody.md); a body's mesh is in its body frame, placed at the body
origin r with the quaternion q (w, x, y, z), body to inertial. `flat=True` (the screenshot test) draws each body in
one unlit colour of BODY_COLOURS and nothing else, so its pixels can be told apart.
"""

from __future__ import annotations

import numpy as np

from ..errors import RaybotError
from ..spatial import quat_to_R
from ..spec import Shape, VehicleSpec
from .forces import KINDS
from .shapes import shape_mesh

# one colour per body, far apart in RGB (the screenshot test classifies pixels by the nearest of these)
BODY_COLOURS = ((230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
                (70, 240, 240), (240, 50, 230), (128, 128, 0), (0, 0, 128), (170, 110, 40), (128, 0, 0))
SURFACE_COLOUR = (120, 170, 230)
FORCE_LENGTH = 0.3  # m: the arrow of the largest force of its kind in a run
MARKER = Shape("sphere", (0.02,))  # drawn for a body without a shape


def body_shape(spec: VehicleSpec, name: str) -> Shape:
    """The shape drawn for body `name` (its vehicle-file shape, else a small sphere at its CG)."""
    body = spec.bodies[spec.body_index(name)]
    return body.shape or Shape("sphere", MARKER.dimensions, tuple(np.asarray(body.center_of_gravity, float)))


def shape_centres(shapes, r: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(..., bodies, 3) inertial positions of the shapes' centres: r_i + R(q_i) c_i, for r (..., bodies, 3)."""
    return r + np.einsum("...kij,kj->...ki", quat_to_R(q), np.array([s.center for s in shapes], dtype=float))


def body_colour(k: int) -> tuple[int, int, int]:
    return BODY_COLOURS[k % len(BODY_COLOURS)]


class VehicleScene:
    """The vehicle drawn in the scene of a viser server for the bodies `bodies` (names of `spec`'s bodies, in
    the order of the pose arrays given to `show`); `trail` (n, 3) a path drawn once, `extent` ((lo, hi) corners)
    the region the surface and grid cover; `forces` {kind: (arrows per sample, largest force [N] of the run)} of
    the force kinds to draw (forces.KINDS), each in its colour, scaled so its largest is FORCE_LENGTH long, shown
    at first only where `shown` names it."""

    def __init__(self, server, spec: VehicleSpec, bodies, *, trail: np.ndarray | None = None,
                 extent: tuple[np.ndarray, np.ndarray] | None = None, flat: bool = False,
                 forces: dict[str, tuple[int, float]] | None = None, shown=("total",)):
        names = {b.name for b in spec.bodies}
        unknown = [b for b in bodies if b not in names]
        if unknown:
            raise RaybotError(f"{spec.source}: vehicle '{spec.name}' has no body '{unknown[0]}' of the results "
                              f"(its bodies: {', '.join(sorted(names))}; pick the vehicle with --vehicle)")
        self.server, self.bodies = server, tuple(bodies)
        scene = server.scene
        scene.set_up_direction("+z")
        self.shapes = [body_shape(spec, b) for b in self.bodies]
        self.frames, self.axes = [], []
        for k, (name, shape) in enumerate(zip(self.bodies, self.shapes)):
            frame = scene.add_frame(f"/vehicle/{name}", show_axes=False)
            vertices, faces = shape_mesh(shape)
            scene.add_mesh_simple(f"/vehicle/{name}/shape", vertices, faces, color=body_colour(k),
                                  flat_shading=not flat, side="double", cast_shadow=False, receive_shadow=False)
            self.frames.append(frame)
            self.axes.append(scene.add_frame(f"/vehicle/{name}/axes", axes_length=0.08, axes_radius=0.003,
                                             visible=False))
        scene.configure_environment_map(None)  # viser's default one is fetched from a CDN: none offline
        if flat:
            scene.configure_default_lights(enabled=False)
            scene.add_light_ambient("/light", intensity=1.0)
        else:
            scene.add_light_ambient("/light", intensity=0.6)
            lo, hi = extent if extent is not None else (np.full(3, -0.5), np.full(3, 0.5))
            size = float(max(hi[0] - lo[0], hi[1] - lo[1])) + 10.0
            centre = 0.5 * (lo + hi)
            scene.add_box("/surface", dimensions=(size, size, 1e-4), color=SURFACE_COLOUR, opacity=0.2,
                          position=(centre[0], centre[1], 0.0), cast_shadow=False, receive_shadow=False)
            scene.add_grid("/ground", width=size, height=size, cell_size=0.1, section_size=1.0,
                           position=(centre[0], centre[1], min(float(lo[2]), 0.0) - 0.5))
            if trail is not None:  # points: viser's thick lines never finish rendering in SwiftShader (headless)
                scene.add_point_cloud("/trail", np.asarray(trail, dtype=np.float32), colors=(90, 90, 90),
                                      point_size=0.004)
        colours = {k.name: k.colour for k in KINDS}
        self.arrows = {kind: scene.add_arrows(f"/forces/{kind}", np.zeros((count, 2, 3)), colours[kind],
                                              shaft_radius=0.002, head_radius=0.005, head_length=0.012,
                                              visible=kind in shown)
                       for kind, (count, _) in (forces or {}).items()}
        self.force_scale = {kind: FORCE_LENGTH / largest for kind, (_, largest) in (forces or {}).items()}  # m per N
        self.recorded = {}  # {kind: forces.Arrows} of a replayed run (replay.scene_for)

    def show_frames(self, on: bool) -> None:
        for axes in self.axes:
            axes.visible = on

    def centres(self, r: np.ndarray, q: np.ndarray) -> np.ndarray:
        return shape_centres(self.shapes, r, q)

    def show(self, r: np.ndarray, q: np.ndarray, arrows: dict | None = None) -> None:
        """Place the bodies at one sample: r (bodies, 3), q (bodies, 4), arrows {kind: (starts, vectors) (m, 3)},
        inertial [m, N]."""
        with self.server.atomic():
            for k, frame in enumerate(self.frames):
                frame.position, frame.wxyz = r[k], q[k]
            for kind, (start, vector) in (arrows or {}).items():
                self.arrows[kind].points = np.stack([start, start + self.force_scale[kind] * vector], axis=1)

