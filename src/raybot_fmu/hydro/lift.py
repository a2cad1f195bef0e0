"""Lift (normal force) on control surfaces, seed eq. (5)-(8), with tangential force and leading-edge suction.

v_rel is the velocity of the centre of pressure relative to the water, body frame. Signs: for C_N0 > 0
the normal force opposes the normal component of v_rel (a plate pushed along +n feels -n), the
tangential C_T force opposes the chordwise component, and the suction pulls toward the edge facing
the flow. Attack angles beyond 90 deg (flow from the trailing edge) are folded onto the other edge:
alpha_f = atan2(v_av.n, |v_av.c|), equal to eq. (5) whenever v_av.c >= 0. Full form: docs/hydrodynamics.md.
"""

from __future__ import annotations

import numpy as np

from ..spatial import arctan2, less, sign, where


def attack_angle(vn, vc):
    """Eq. (5): delta = atan2(v_av.n, v_av.c), from the components of v_av along n_cs and c_cs."""
    return arctan2(vn, vc)


def folded_attack_angle(vn, vc):
    """alpha_f = atan2(v_av.n, |v_av.c|) in [-pi/2, pi/2]: eq. (5) seen from the edge that meets the flow."""
    return attack_angle(vn, np.abs(vc))


def sine_law(alpha, c0, stall):
    """Eq. (8): c0 sin(pi/2 alpha/stall) for |alpha| < stall, c0 sign(alpha) beyond."""
    return where(less(np.abs(alpha), stall), c0 * np.sin((0.5 * np.pi) * alpha / stall), c0 * sign(alpha))


def normal_coefficient(alpha, c0, stall, post_stall_slope):
    """C_N(alpha): eq. (8) below stall; beyond, sign(alpha) (C_N0 + k (sin|alpha| - sin stall)), k = post_stall_slope.

    k = (C_N90 - C_N0) / (1 - sin stall) rises linearly in sin|alpha| to the flat plate's C_N90 at 90 deg;
    k = 0 is the seed's constant C_N0 beyond stall.
    """
    beyond = sign(alpha) * (c0 + post_stall_slope * (np.sin(np.abs(alpha)) - np.sin(stall)))
    return where(less(np.abs(alpha), stall), c0 * np.sin((0.5 * np.pi) * alpha / stall), beyond)


def munk_arm(alpha, c0, stall, post_stall_slope, scale):
    """e_M = scale sin|alpha| cos(alpha) / |C_N(alpha)| [m], scale = (m_n - m_c) / (1/2 rho A_cs) [m].

    The lever on the chord at which the steady normal force N = q C_N(alpha) has the steady Munk moment
    (m_n - m_c) v_c v_n that C_A(nu) nu already applies (docs/hydrodynamics.md, "Munk moment").
    At alpha -> 0 it tends to scale / (C_N0 pi / (2 stall)); |alpha| is held >= 1e-6 so no 0/0 is formed.
    """
    a = where(less(np.abs(alpha), 1e-6), 1e-6, np.abs(alpha))
    cn = normal_coefficient(a, c0, stall, post_stall_slope)
    return scale * np.sin(a) * np.cos(a) / where(less(cn, 1e-12), 1e-12, cn)


def lift_force(normal_force, q, alpha_f, side, chord, normal, tangential_c0, stall, suction_efficiency):
    """Eq. (6)-(7): F = -N n + (eta N tan(alpha_f) [|alpha_f| < stall] - q C_T(|alpha_f|)) sign(v_av.c) c.

    N = q C_N(alpha_f) (after the unsteady multiplier), q = 0.5 rho A_cs |v_av|^2; (L, 3) body frame,
    applied at r_CP (its moment is the caller's: r_CP x F).
    """
    below = less(np.abs(alpha_f), stall)
    suction = suction_efficiency * normal_force * np.tan(where(below, alpha_f, 0.0))
    chordwise = side * (suction - q * sine_law(np.abs(alpha_f), tangential_c0, stall))
    return chordwise[:, None] * chord - normal_force[:, None] * normal
