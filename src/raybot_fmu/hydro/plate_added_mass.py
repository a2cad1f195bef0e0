"""Added mass of a thin flat plate of any planform in potential flow, moving normal to its plane.

The plate lies in the body's x-z plane (normal y), as a tail segment or a caudal fin does. A motion i gives
the plate the normal velocity f_i(x, z); the potential jump mu_i across the plate (a doublet sheet) makes the
fluid's normal velocity f_i on the plate, and the added mass is M_ij = rho int mu_i f_j dS (the fluid's kinetic
energy 1/2 rho int mu f dS; Newman, *Marine Hydrodynamics*, 1977, §4.7 and §4.15). Numerically: constant-
strength doublet panels, i.e. vortex rings on the panel edges (Katz & Plotkin, *Low-Speed Aerodynamics*,
2001, §10.4 and §12.3), collocated at the panel centroids, on a grid clustered towards every edge; the error
falls as 1/n with the panels per side n, so two grids are Richardson-extrapolated. Checked against the exact
elliptic plate 4/3 pi rho a b^2 / E(e) (Lamb, *Hydrodynamics*, §373; a circular disc 8/3 rho R^3) in
tests/test_hydro_plate_added_mass.py. Used to derive the tails' lateral added mass (docs/raybot.md §3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Piece:
    """A region x0 <= x <= x1, lower(x) <= z <= upper(x) of a planform; `lower`, `upper` map arrays to arrays."""

    x0: float
    x1: float
    lower: object
    upper: object
    panels_along: float = 1.0  # panels in x per panel across z (the grid's aspect, fixed under refinement)


def trapezoid(x0: float, x1: float, z_at_x0, z_at_x1, panels_along: float = 1.0) -> Piece:
    """The piece whose lower and upper edges run straight from (lo, hi) = z_at_x0 at x0 to z_at_x1 at x1."""
    (lo0, hi0), (lo1, hi1) = z_at_x0, z_at_x1

    def edge(a, b):
        return lambda x: a + (b - a) * (np.asarray(x) - x0) / (x1 - x0)

    return Piece(x0, x1, edge(lo0, lo1), edge(hi0, hi1), panels_along)


def _cosine(n: int) -> np.ndarray:
    """n + 1 nodes on [0, 1], clustered at both ends (where the doublet strength has its square-root edge)."""
    return 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n + 1)))


def _rings(pieces, n: int) -> np.ndarray:
    """Vortex-ring corners (N, 4, 2) in (x, z): n panels across each piece, round(n * panels_along) along it."""
    rings = []
    for p in pieces:
        xs = p.x0 + (p.x1 - p.x0) * _cosine(max(2, round(n * p.panels_along)))
        lo, hi = p.lower(xs), p.upper(xs)
        z = lo[:, None] + (hi - lo)[:, None] * _cosine(n)[None, :]
        grid = np.stack([np.broadcast_to(xs[:, None], z.shape), z], axis=-1)
        corners = [grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]]
        rings.append(np.stack(corners, axis=2).reshape(-1, 4, 2))
    return np.concatenate(rings)


def _normal_velocity(points, rings, rows: int = 256) -> np.ndarray:
    """A (P, N): normal (y) velocity at `points` (P, 2) of each unit vortex ring (Biot-Savart, all in one plane).

    Segment a -> b at point p: v_y = (r0 . (r1/|r1| - r2/|r2|)) / (4 pi (r1 x r2)_y), r0 = b - a, r1 = p - a,
    r2 = p - b, (r1 x r2)_y = r1_z r2_x - r1_x r2_z; zero on a segment's own line (never a centroid).
    """
    a, b = rings, np.roll(rings, -1, axis=1)
    r0 = b - a
    out = np.empty((len(points), len(rings)))
    for start in range(0, len(points), rows):
        p = points[start:start + rows, None, None, :]
        r1, r2 = p - a, p - b
        cross = r1[..., 1] * r2[..., 0] - r1[..., 0] * r2[..., 1]
        along = (r0 * (r1 / np.linalg.norm(r1, axis=-1)[..., None]
                       - r2 / np.linalg.norm(r2, axis=-1)[..., None])).sum(-1)
        safe = np.abs(cross) > 1e-14 * np.abs(along).max()
        out[start:start + rows] = (np.where(safe, along, 0.0) / np.where(safe, cross, 1.0)).sum(-1) / (4.0 * np.pi)
    return out


def _added_mass_on_grid(pieces, modes, density: float, n: int) -> np.ndarray:
    """M_ij = rho sum_k mu_i,k f_j(c_k) A_k on the grid of n panels per side; mu_i solves A mu_i = f_i(c)."""
    rings = _rings(pieces, n)
    x, z = rings[..., 0], rings[..., 1]
    xn, zn = np.roll(x, -1, axis=1), np.roll(z, -1, axis=1)
    twice = x * zn - xn * z
    signed = 0.5 * twice.sum(1)  # < 0: the rings run clockwise in (x, z), which makes mu > 0 for f > 0
    centroid = np.stack([((x + xn) * twice).sum(1), ((z + zn) * twice).sum(1)], axis=-1) / (6.0 * signed[:, None])
    f = np.stack([mode(centroid[:, 0], centroid[:, 1]) for mode in modes], axis=1)
    mu = np.linalg.solve(_normal_velocity(centroid, rings), f)
    return density * (mu * np.abs(signed)[:, None]).T @ f


def plate_added_mass(pieces, modes, density: float, n: int = 24) -> np.ndarray:
    """M (k, k) of a plate in potential flow for k normal-velocity modes f_i(x, z): M_ij = rho int mu_i f_j dS.

    Richardson-extrapolated from grids of n and 3n/4 panels per side (error ~ 1/n): M = (n M_n - m M_m)/(n - m).
    A mode that is zero on part of the plate leaves that part still (it still bounds the flow).
    """
    coarse = (3 * n) // 4
    fine_m = _added_mass_on_grid(pieces, modes, density, n)
    coarse_m = _added_mass_on_grid(pieces, modes, density, coarse)
    m = (n * fine_m - coarse * coarse_m) / (n - coarse)
    return 0.5 * (m + m.T)


def lateral_added_mass(pieces, moving, density: float, origin_x: float = 0.0, n: int = 24) -> np.ndarray:
    """M_A (6, 6) of the plate part x in `moving` = (x_min, x_max) in sway, roll and yaw, about (origin_x, 0, 0).

    The part's body point (x, 0, z) moves normal to the plate with w = v_y - omega_x z + omega_z (x - origin_x)
    (body axes, X along the plate, Y its normal, Z up); the rest of the plate stays still. Entries (1, 3, 5)
    of the 6 x 6 matrix (sway, roll, yaw, counted from 0); the others are zero.
    """
    x_min, x_max = moving

    def part(g):
        return lambda x, z: np.where((x >= x_min) & (x <= x_max), g(x, z), 0.0)

    modes = [part(lambda x, z: np.ones_like(x)), part(lambda x, z: -z), part(lambda x, z: x - origin_x)]
    out = np.zeros((6, 6))
    out[np.ix_((1, 3, 5), (1, 3, 5))] = plate_added_mass(pieces, modes, density, n)
    return out
