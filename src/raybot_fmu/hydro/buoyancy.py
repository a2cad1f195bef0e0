"""Buoyancy: displaced volume and its centroid for a body cut by the free surface z = 0, and the force.

A body point p (body frame) of a body at r with rotation R lies at height z = r_z + n_b . p, where
n_b = R^T e_z (the third row of R); the water is z < 0. Ellipsoids (and spheres) are cut analytically;
boxes and cylinders as tetrahedral meshes (see geometry.py). Both are exact.
The vehicle's `volume` and `center_of_buoyancy` are the fully submerged values; the shape only sets
which fraction is submerged and how far the centroid moves: V = volume * f, r_B = CB + (c_sub - c_shape).
A body without a shape counts as always fully submerged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..compiled import everywhere
from ..spatial import as_array, less, where
from .geometry import cross, shape_tets


@dataclass(frozen=True)
class SurfaceGeometry:
    """Compiled shapes for the surface cut: ellipsoids by index, and all mesh tetrahedra stacked."""

    ellipsoid_bodies: np.ndarray  # (E,) body indices
    ellipsoid_center: np.ndarray  # (E, 3)
    ellipsoid_semi_axes: np.ndarray  # (E, 3)
    mesh_bodies: np.ndarray  # (K,) body indices
    mesh_center: np.ndarray  # (K, 3) shape centres
    mesh_volume: np.ndarray  # (K,) shape volumes
    mesh_half_extents: np.ndarray  # (K, 3) half sizes of the mesh's bounding box about its centre
    tet_owner: np.ndarray  # (T,) index into mesh_bodies
    tet_vertices: np.ndarray  # (T, 4, 3)
    tet_volume: np.ndarray  # (T,)
    tet_centroid: np.ndarray  # (T, 3)
    tet_assign: np.ndarray  # (K, T): 1 where the tetrahedron belongs to the mesh body


def compile_surface_geometry(shapes) -> SurfaceGeometry:
    """Sort the bodies' shapes (None allowed) into analytic ellipsoids and tetrahedral meshes."""
    ell = [(i, s) for i, s in enumerate(shapes) if s is not None and s.kind in ("ellipsoid", "sphere")]
    mesh = [(i, s) for i, s in enumerate(shapes) if s is not None and s.kind in ("box", "cylinder")]
    semi = [np.broadcast_to(np.asarray(s.dimensions, dtype=float), (3,)) for _, s in ell]
    tets = [shape_tets(s) for _, s in mesh]
    owner = np.concatenate([np.full(len(t), k) for k, t in enumerate(tets)]) if tets else np.zeros(0, int)
    verts = np.concatenate(tets) if tets else np.zeros((0, 4, 3))
    tet_volume = _volume(*np.moveaxis(verts, 1, 0))
    return SurfaceGeometry(
        ellipsoid_bodies=np.array([i for i, _ in ell], dtype=int),
        ellipsoid_center=np.array([s.center for _, s in ell], dtype=float).reshape(-1, 3),
        ellipsoid_semi_axes=np.array(semi).reshape(-1, 3),
        mesh_bodies=np.array([i for i, _ in mesh], dtype=int),
        mesh_center=np.array([s.center for _, s in mesh], dtype=float).reshape(-1, 3),
        mesh_volume=np.array([s.volume() for _, s in mesh], dtype=float),
        mesh_half_extents=np.array([np.max(np.abs(t - np.asarray(s.center)), axis=(0, 1)) for (_, s), t in zip(mesh, tets)],
                                   dtype=float).reshape(-1, 3),
        tet_owner=owner, tet_vertices=verts, tet_volume=tet_volume, tet_centroid=verts.mean(axis=1),
        tet_assign=(owner[None, :] == np.arange(len(mesh))[:, None]).astype(float))


def ellipsoid_cut(center, semi_axes, n_b, height):
    """Submerged fraction and centroid shift (body frame) of ellipsoids {c + D s, |s| <= 1} below z = 0.

    In the unit-sphere coordinates s the surface is the plane s.u = d, u = D n_b / |D n_b|,
    d = -(height + n_b.c) / |D n_b|; the part s.u < d has volume fraction (1+d)^2 (2-d)/4 and its
    centroid at s = -u 3 (1-d)^2 / (4 (2-d)); the affine map D carries both over exactly.
    """
    m = semi_axes * n_b
    length = np.sqrt((m * m).sum(axis=-1))
    d = -(height + (n_b * center).sum(axis=-1)) / length
    d = where(less(d, -1.0), -1.0, where(less(1.0, d), 1.0, d))  # clip to [-1, 1]
    fraction = (1.0 + d) ** 2 * (2.0 - d) / 4.0
    along = -3.0 * (1.0 - d) ** 2 / (4.0 * (2.0 - d))
    return fraction, semi_axes * m * (along / length)[:, None]


def _volume(a, b, c, d):
    """|det(b - a, c - a, d - a)| / 6 over leading axes: the volume of tetrahedra (..., 3) each."""
    return np.abs(((b - a) * cross(c - a, d - a)).sum(axis=-1)) / 6.0


_SORTING_NETWORK = ((0, 1), (2, 3), (0, 2), (1, 3), (1, 2))  # compare-exchanges sorting 4 entries


def _sort_by_depth(depth, vertices):
    """depth (T, 4) ascending and the vertices (T, 4, 3) in that order (a sorting network: no argsort)."""
    d = [depth[:, k] for k in range(4)]
    p = [vertices[:, k] for k in range(4)]
    for i, j in _SORTING_NETWORK:
        swap = less(d[j], d[i])
        d[i], d[j] = where(swap, d[j], d[i]), where(swap, d[i], d[j])
        p[i], p[j] = where(swap[:, None], p[j], p[i]), where(swap[:, None], p[i], p[j])
    return np.stack(d, axis=1), np.stack(p, axis=1)


def _fraction_to_surface(d_from, d_to):
    """d_from / (d_from - d_to): where the edge between heights d_from, d_to crosses z = 0 (a level edge,
    in a case not taken, gets the finite d_from: traced selections must not meet inf or NaN)."""
    gap = d_from - d_to
    return d_from / where(less(0.0, np.abs(gap)), gap, 1.0)


def tets_cut(vertices, volume, centroid, depth):
    """Volume and first moment (body frame) of the part of each tetrahedron where depth < 0.

    Vertices sorted by signed height d; with k vertices under water the wet part is: k = 1 a corner
    tetrahedron of edge fractions t_j = d_0/(d_0 - d_j); k = 3 the whole minus the dry corner
    tetrahedron; k = 2 a triangular prism (3 tetrahedra). Every divisor used is a difference of
    heights of opposite sign, never small, so the cut is exact and well-conditioned for any pose.
    All cases are evaluated and the one taken is selected (spatial.where: also for traced symbols).
    """
    d, p = _sort_by_depth(as_array(depth), vertices)
    # k = 1: corner at vertex 0
    t = _fraction_to_surface(d[:, :1], d[:, 1:])  # (T, 3)
    v1 = volume * t[:, 0] * t[:, 1] * t[:, 2]
    e = t[..., None] * (p[:, 1:] - p[:, :1])
    m1 = v1[:, None] * (p[:, 0] + 0.25 * (e[:, 0] + e[:, 1] + e[:, 2]))
    # k = 3: whole minus the corner at vertex 3
    s = _fraction_to_surface(d[:, 3:], d[:, :3])
    dry = volume * s[:, 0] * s[:, 1] * s[:, 2]
    e = s[..., None] * (p[:, :3] - p[:, 3:])
    m3 = volume[:, None] * centroid - dry[:, None] * (p[:, 3] + 0.25 * (e[:, 0] + e[:, 1] + e[:, 2]))
    # k = 2: prism with triangles (P0, p02, p03) and (P1, p12, p13), lateral edges P0-P1, p02-p12, p03-p13
    w = _fraction_to_surface(d[:, :2, None], d[:, None, 2:])  # (T, 2, 2)
    cut = p[:, :2, None] + w[..., None] * (p[:, None, 2:] - p[:, :2, None])  # (T, 2, 2, 3)
    a0, a1, a2 = p[:, 0], cut[:, 0, 0], cut[:, 0, 1]
    b0, b1, b2 = p[:, 1], cut[:, 1, 0], cut[:, 1, 1]
    pieces = np.stack([np.stack(x, axis=1) for x in ((a0, a1, a2, b2), (a0, a1, b1, b2), (a0, b0, b1, b2))])
    pv = _volume(*np.moveaxis(pieces, 2, 0))  # (3, T)
    m2 = np.einsum("kt,ktj->tj", pv, pieces.mean(axis=2))
    wet = [less(d[:, k], 0.0) for k in range(4)]  # sorted: k vertices wet when the k-th lowest is
    vol = where(wet[3], volume, where(wet[2], volume - dry, where(wet[1], pv.sum(axis=0), where(wet[0], v1, 0.0))))
    wet = [c[:, None] for c in wet]
    moment = where(wet[3], volume[:, None] * centroid,
                   where(wet[2], m3, where(wet[1], m2, where(wet[0], m1, 0.0))))
    return vol, moment


def mesh_cut(geom: SurfaceGeometry, height, up):
    """Submerged fraction V_wet / V (K,) and centroid shift c_wet - c_shape (K, 3) (body frame; 0 where nothing
    is wet) of the mesh bodies at heights `height` (K,) with up directions `up` (K, 3): their tetrahedra cut."""
    owner = geom.tet_owner
    depth = height[owner, None] + np.einsum("tvj,tj->tv", geom.tet_vertices, up[owner])
    vol, moment = tets_cut(geom.tet_vertices, geom.tet_volume, geom.tet_centroid, depth)
    wet = geom.tet_assign @ vol
    some = less(0.0, wet)
    centroid = (geom.tet_assign @ moment) / where(some, wet, 1.0)[:, None]
    return wet / geom.mesh_volume, where(some[:, None], centroid - geom.mesh_center, 0.0)


def mesh_body(geom: SurfaceGeometry, k: int) -> SurfaceGeometry:
    """The geometry of the k-th mesh body alone (its tetrahedra; no ellipsoids)."""
    own = geom.tet_owner == k
    return SurfaceGeometry(
        ellipsoid_bodies=geom.ellipsoid_bodies[:0], ellipsoid_center=geom.ellipsoid_center[:0],
        ellipsoid_semi_axes=geom.ellipsoid_semi_axes[:0], mesh_bodies=geom.mesh_bodies[k:k + 1],
        mesh_center=geom.mesh_center[k:k + 1], mesh_volume=geom.mesh_volume[k:k + 1],
        mesh_half_extents=geom.mesh_half_extents[k:k + 1], tet_owner=np.zeros(int(own.sum()), dtype=int),
        tet_vertices=geom.tet_vertices[own], tet_volume=geom.tet_volume[own], tet_centroid=geom.tet_centroid[own],
        tet_assign=np.ones((1, int(own.sum()))))


def submerged(geom: SurfaceGeometry, height, n_b, n_bodies, guard=everywhere):
    """Submerged fraction f (N,) and centroid shift c_sub - c_shape (N, 3) of every body's shape.

    A mesh body whose bounding box lies wholly below (above) the surface is wet (dry) without its cut; the cut
    (`mesh_cut`, body by body) counts only where the box crosses the surface, and it is computed through
    `guard` (compiled.everywhere, or a traced step's compiled.Guards: then only where the box crosses)."""
    height, n_b = as_array(height), as_array(n_b)
    fraction = np.ones(n_bodies, dtype=n_b.dtype)
    shift = np.zeros((n_bodies, 3), dtype=n_b.dtype)
    if len(geom.ellipsoid_bodies):
        i = geom.ellipsoid_bodies
        fraction[i], shift[i] = ellipsoid_cut(geom.ellipsoid_center, geom.ellipsoid_semi_axes, n_b[i], height[i])
    if len(geom.mesh_bodies):
        i = geom.mesh_bodies
        up = n_b[i]
        centre = height[i] + (up * geom.mesh_center).sum(axis=-1)
        reach = (np.abs(up) * geom.mesh_half_extents).sum(axis=-1)  # bounding-box half height
        wet_part = less(centre - reach, 0.0)
        crosses = where(wet_part, less(0.0, centre + reach), False)  # maybe piercing: the mesh's cut decides
        cuts = [guard(crosses[k], mesh_cut, mesh_body(geom, k), height[i][k:k + 1], up[k:k + 1]) for k in range(len(i))]
        cut_fraction, cut_shift = (np.concatenate(c) for c in zip(*cuts))
        fraction[i] = where(wet_part, where(crosses, cut_fraction, 1.0), 0.0)
        shift[i] = where(crosses[:, None], cut_shift, 0.0)
    return fraction, shift


def buoyancy_force(volume, n_b, density, gravity):
    """Seed II.C: f_B = R^T [0, 0, rho g V(p)] (body frame, (N, 3)), acting at p_B (moment p_B x f_B)."""
    return (density * gravity * volume)[:, None] * n_b
