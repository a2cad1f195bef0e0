"""Rotation and rigid-motion helpers, vectorized over leading axes.

Conventions (see docs/vehicle-format.md): quaternions are (w, x, y, z), unit norm, and rotate
body-frame vectors into the inertial frame; R = quat_to_R(q) is R_0^i of the seed's eq. (1).
Every function accepts arrays with arbitrary leading dimensions ("..."), so the engine can apply
one call to all bodies at once. Every function also accepts numpy object arrays of CasADi SX scalars
(the multibody engine traces its physics into compiled kernels, multibody/kernels.py): the few
value-dependent operations go through `less`, `where` and `arctan2`, which dispatch on the dtype.
"""

from __future__ import annotations

import numpy as np

IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def symbolic(x) -> bool:
    """True for a numpy object array (CasADi SX scalars being traced into a kernel)."""
    return getattr(x, "dtype", None) == object


def as_array(x):
    """x as a float array; an object array (traced CasADi symbols) is returned unchanged, and one traced
    scalar becomes a 0-d object array."""
    if symbolic(x):
        return x
    if hasattr(x, "is_symbolic"):  # a CasADi SX scalar
        a = np.empty((), dtype=object)
        a[()] = x
        return a
    return np.asarray(x, dtype=float)


def array_of(values):
    """Numbers or traced scalars as one 1-D array: float, or object when any entry is a traced symbol."""
    values = list(values)
    traced = any(hasattr(v, "is_symbolic") for v in values)
    out = np.empty(len(values), dtype=object if traced else float)
    out[:] = values
    return out


def less(x, y):
    """Elementwise x < y: a bool array, or for traced symbols an object array of CasADi conditions."""
    if symbolic(x) or symbolic(y):
        return np.frompyfunc(lambda u, v: u < v, 2, 1)(x, y)
    return np.less(x, y)


def where(cond, a, b):
    """np.where(cond, a, b); a traced condition selects with casadi.if_else (both sides are evaluated)."""
    if symbolic(cond):
        import casadi
        return np.frompyfunc(casadi.if_else, 3, 1)(cond, a, b)
    return np.where(cond, a, b)


def arctan2(y, x):
    """np.arctan2 (the angle of (x, y)), also for traced symbols (casadi.atan2)."""
    if symbolic(y) or symbolic(x):
        import casadi
        return np.frompyfunc(casadi.atan2, 2, 1)(y, x)
    return np.arctan2(y, x)


def clip(x, low, high):
    """min(max(x, low), high) elementwise (np.clip), also for traced symbols."""
    return where(less(high, x), high, where(less(x, low), low, x))


def sign(x):
    """sign(x) in {-1, 0, 1} (np.sign), also for traced symbols."""
    return where(less(0.0, x), 1.0, where(less(x, 0.0), -1.0, 0.0))


def basis_product(x, E):
    """x @ E for a constant matrix E (..., k) -> (..., n); for traced symbols only E's nonzero terms are
    formed (numpy's object matmul would form every product, most of them with zero)."""
    if not symbolic(x):
        return x @ E
    out = np.zeros(x.shape[:-1] + (E.shape[1],), dtype=object)
    for i, j in zip(*np.nonzero(E)):
        out[..., j] = out[..., j] + (x[..., i] if E[i, j] == 1.0 else x[..., i] * E[i, j])
    return out


def norm(v):
    """|v| over the last axis, keeping it: (..., 3) -> (..., 1)."""
    return np.sqrt(np.sum(v * v, axis=-1, keepdims=True))


# skew(v).reshape(9) = v @ _SKEW_BASIS: the entries of S(v) are linear in v (one product, no stacking)
_SKEW_BASIS = np.zeros((3, 9))
_SKEW_BASIS[[2, 1, 2, 0, 1, 0], [1, 2, 3, 5, 6, 7]] = [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0]


def _linear_basis(rows: str):
    """E (4, 16) with L(p).reshape(16) = p @ E, for L(p) written as 16 signed components of p (row-major)."""
    E = np.zeros((4, 16))
    for k, token in enumerate(rows.split()):
        E["wxyz".index(token[-1]), k] = -1.0 if token[0] == "-" else 1.0
    return E


def _quadratic_basis(entries):
    """C (16, 9) with R(q).reshape(9) = (q q^T).reshape(16) @ C, for entries {"xy": coefficient, ...}; each
    product q_i q_j is taken once (i <= j: the upper triangle of q q^T)."""
    C = np.zeros((16, 9))
    for k, terms in enumerate(entries):
        for pair, c in terms.items():
            i, j = sorted("wxyz".index(p) for p in pair)
            C[4 * i + j, k] += c
    return C


# p o q = L(p) q with L(p) = [[pw, -px, -py, -pz], [px, pw, -pz, py], [py, pz, pw, -px], [pz, -py, px, pw]]
_QUAT_LEFT = _linear_basis("w -x -y -z   x w -z y   y z w -x   z -y x w")
# R = (w^2 - |u|^2) I + 2 u u^T + 2 w S(u), entry by entry
_QUAT_QUADRATIC = _quadratic_basis([
    {"ww": 1, "xx": 1, "yy": -1, "zz": -1}, {"xy": 2, "wz": -2}, {"xz": 2, "wy": 2},
    {"xy": 2, "wz": 2}, {"ww": 1, "xx": -1, "yy": 1, "zz": -1}, {"yz": 2, "wx": -2},
    {"xz": 2, "wy": -2}, {"yz": 2, "wx": 2}, {"ww": 1, "xx": -1, "yy": -1, "zz": 1}])


def skew(v):
    """S(v) with S(v) u = v x u; shape (..., 3) -> (..., 3, 3)."""
    v = as_array(v)
    return basis_product(v, _SKEW_BASIS).reshape(v.shape[:-1] + (3, 3))


def cross(a, b):
    """a x b = S(a) b over the last axis, broadcasting leading axes (np.cross is slow on small arrays)."""
    b = as_array(b)
    return (skew(a) @ b[..., None])[..., 0]


def quat_mul(p, q):
    """Hamilton product p o q = L(p) q of (w, x, y, z) quaternions (pw qw - pv.qv, pw qv + qw pv + pv x qv)."""
    p, q = as_array(p), as_array(q)
    return (basis_product(p, _QUAT_LEFT).reshape(p.shape[:-1] + (4, 4)) @ q[..., None])[..., 0]


def quat_conj(q):
    """Conjugate q* = (w, -x, -y, -z): the inverse rotation of a unit quaternion."""
    q = as_array(q)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def quat_normalize(q):
    """q / |q|; a zero quaternion (an FMU input before the first exchange) becomes the identity."""
    q = as_array(q)
    n = np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]
    nonzero = less(1e-300, n)
    if not symbolic(nonzero) and nonzero.all():
        return q / n
    return where(nonzero, q / where(nonzero, n, 1.0), IDENTITY_QUAT)


def quat_to_R(q):
    """Rotation matrix R_0^i (body -> inertial): R = (w^2 - |u|^2) I + 2 u u^T + 2 w S(u), q = (w, u)."""
    q = as_array(q)
    qq = (q[..., :, None] * q[..., None, :]).reshape(q.shape[:-1] + (16,))
    return basis_product(qq, _QUAT_QUADRATIC).reshape(q.shape[:-1] + (3, 3))


def R_to_quat(R):
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, one matrix (3, 3))."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    candidates = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + 2 * R[0, 0] - tr)
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + 2 * R[1, 1] - tr)
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + 2 * R[2, 2] - tr)
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def quat_exp(phi):
    """exp(phi/2) as a unit quaternion: (cos(|phi|/2), sin(|phi|/2) phi/|phi|) (phi a rotation vector)."""
    phi = as_array(phi)
    angle = np.sqrt(np.einsum("...i,...i->...", phi, phi))[..., None]
    # a = angle unless angle < 1e-284, where sin(a/2)/a is exactly 1/2 and cos(a/2) exactly 1 in floating point
    # either way; sin and cos of the one argument a/2 compile to one sincos call (bitwise the same as the two)
    a = angle + 1e-300
    half = 0.5 * a
    return np.concatenate([np.cos(half), (np.sin(half) / a) * phi], axis=-1)


def quat_log(q):
    """Rotation vector phi with quat_exp(phi) = +-q, taking the shorter rotation (|phi| <= pi)."""
    q = as_array(q)
    q = where(less(q[..., :1], 0.0), -q, q)
    vn = norm(q[..., 1:])
    angle = 2.0 * arctan2(vn, q[..., :1])
    w = q[..., :1]
    small = less(vn, 1e-12)  # the series angle / vn = 2 / w
    k = where(small, 2.0 / where(less(w, 1e-300), 1e-300, w), angle / where(small, 1.0, vn))
    return k * q[..., 1:]


def quat_from_axis_angle(axis, angle):
    """Unit quaternion of a rotation by `angle` (rad) about the unit vector `axis`."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)
    return quat_exp(axis * angle[..., None])


def rotate(q, v):
    """R(q) v: a body-frame vector expressed in the inertial frame."""
    return np.einsum("...ij,...j->...i", quat_to_R(q), v)


def quat_from_euler(roll, pitch, yaw):
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (Fossen's zyx convention, rad)."""
    qx = quat_from_axis_angle(np.array([1.0, 0, 0]), roll)
    qy = quat_from_axis_angle(np.array([0, 1.0, 0]), pitch)
    qz = quat_from_axis_angle(np.array([0, 0, 1.0]), yaw)
    return quat_mul(qz, quat_mul(qy, qx))


def quat_to_euler(q):
    """(roll, pitch, yaw) in rad of R = Rz(yaw) Ry(pitch) Rx(roll); inverse of quat_from_euler."""
    q = as_array(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw
