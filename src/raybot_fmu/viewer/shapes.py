"""Triangle meshes of the vehicle file's body shapes, in the body frame (vertices (V, 3) in m, faces (F, 3)).

A box of full lengths (lx, ly, lz), an ellipsoid of semi-axes (a, b, c), a sphere of radius r and a cylinder of
(radius, length) along body X, each about the shape's `center` (spec.Shape: the same geometry the buoyancy and
the hydrodynamic loads use).
"""

from __future__ import annotations

import numpy as np

from ..spec import Shape

_BOX_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                       [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def _box(half: np.ndarray):
    """The 8 corners (+-hx, +-hy, +-hz) and 12 outward triangles."""
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return corners * half, _BOX_FACES


def _ellipsoid(semi: np.ndarray, rings: int = 16, segments: int = 32):
    """A UV sphere x = (a sin(th) cos(ph), b sin(th) sin(ph), c cos(th)), poles single vertices."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ring = np.column_stack([(np.sin(th) * np.cos(ph)).ravel(), (np.sin(th) * np.sin(ph)).ravel(), np.cos(th).ravel()])
    vertices = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]]) * semi
    faces, last = [], len(vertices) - 1
    for j in range(segments):
        k = (j + 1) % segments
        faces.append([0, 1 + k, 1 + j])
        faces.append([last, 1 + (rings - 2) * segments + j, 1 + (rings - 2) * segments + k])
        for i in range(rings - 2):
            a, b = 1 + i * segments + j, 1 + i * segments + k
            faces += [[a, b, b + segments], [a, b + segments, a + segments]]
    return vertices, np.array(faces)


def _cylinder(radius: float, length: float, segments: int = 32):
    """Two rings of `segments` vertices at x = -+length/2, two cap centres."""
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.zeros(segments), radius * np.cos(phi), radius * np.sin(phi)])
    vertices = np.vstack([ring - [0.5 * length, 0, 0], ring + [0.5 * length, 0, 0],
                          [[-0.5 * length, 0, 0], [0.5 * length, 0, 0]]])
    faces = []
    for j in range(segments):
        k = (j + 1) % segments
        faces += [[j, k, segments + k], [j, segments + k, segments + j],
                  [2 * segments, k, j], [2 * segments + 1, segments + j, segments + k]]
    return vertices, np.array(faces)


def shape_mesh(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of `shape` in the body frame."""
    d = np.asarray(shape.dimensions, dtype=float)
    if shape.kind == "box":
        vertices, faces = _box(0.5 * d)
    elif shape.kind == "ellipsoid":
        vertices, faces = _ellipsoid(d)
    elif shape.kind == "sphere":
        vertices, faces = _ellipsoid(np.full(3, d[0]))
    elif shape.kind == "cylinder":
        vertices, faces = _cylinder(d[0], d[1])
    else:
        raise ValueError(f"unknown shape kind {shape.kind!r}")
    return vertices + np.asarray(shape.center, dtype=float), faces
