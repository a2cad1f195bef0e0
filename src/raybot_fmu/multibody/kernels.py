"""The engine's per-step arithmetic as pure array functions, and their compiled kernels.

Three phases of a step (engine.py keeps the iteration logic: tolerance tests, the limit active set,
the impulse solves, the velocity stage):

  start    generalized forces F at t, the free momentum M_RB nu + h F and M^-1 M_A nu;
  predict  implicit-midpoint momentum update for a momentum (Newton), the pose at t + h, the joint
           errors C there (and the joint coordinates, when some joint has a limit);
  system   joint errors C and the Jacobian of all constraint rows and joint coordinates at a pose.

Each phase is written once, with numpy, over all bodies at once, and is only ever evaluated
compiled: `Kernels` traces it once per model (on the model's first use, MultibodyModel.kernels) by
calling it with numpy object arrays of CasADi SX scalars — spatial.py's `less`/`where`/`arctan2`
keep its few value-dependent operations valid for symbols, and every branch on the model's
structure is decided while tracing — into a CasADi Function evaluated through `Function.buffer()`
on numpy arrays bound once: ~0.3 us per call plus ~1.5 ns per operation, instead of ~1 us per small
numpy call. The model's constants (inertias, anchors, axes) are folded into the Functions.
"""

from __future__ import annotations

import numpy as np

from . import constraints as cons
from .joints import coordinates, effort_rows
from .rigid_body import (advance_pose, cg_velocity, gravity_wrench, rotate_cg_momentum,
                         rotate_cg_momentum_jacobian)
from ..compiled import compiled
from ..linalg import block_ldl, block_ldl_solve, elimination_pattern, inverse
from ..spatial import cross, less, quat_exp, quat_to_R, where

NEWTON_STEPS = 2  # simplified-Newton updates of the midpoint rate per predict call

# the inertial frame as body N: at the origin, identity orientation, at rest
_WORLD_R, _WORLD_Q, _WORLD_NU = np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), np.zeros((1, 6))


def with_world(r, q, nu=None):
    """Append the inertial frame (identity pose, at rest) as body N to r (N, 3), q (N, 4) [, nu (N, 6)]."""
    out = (np.concatenate([r, _WORLD_R]), np.concatenate([q, _WORLD_Q]))
    return out if nu is None else out + (np.concatenate([nu, _WORLD_NU]),)


def _inv3(A):
    """Inverse of 3x3 matrices (..., 3, 3) by cofactors: rows of A^-1 are (a1 x a2, a2 x a0, a0 x a1) / det,
    a_k the columns of A."""
    a0, a1, a2 = A[..., :, 0], A[..., :, 1], A[..., :, 2]
    rows = np.stack([cross(a1, a2), cross(a2, a0), cross(a0, a1)], axis=-2)
    det = np.sum(a0 * rows[..., 0, :], axis=-1)[..., None, None]
    return rows / det


def forces(model, r, q, nu, wrenches, joint_efforts):
    """F (N+1, 6): external wrenches + gravity at the CG + joint efforts u - D1 eta - D2 eta_dot (J_row^T tau
    on child and parent), body frames, world last; r, q, nu of the N bodies."""
    r, q, nu = with_world(r, q, nu)
    R = quat_to_R(q)
    N = model.n_bodies
    F = np.concatenate([wrenches + gravity_wrench(model.mass, model.r_g, R[:N], model.gravity), _WORLD_NU])
    c = model.coords
    if c.size:
        eta, rate = coordinates(c, r, R, q, nu)
        tau = joint_efforts - c.stiffness * eta - c.damping * rate
        J = cons.assemble_jacobian(N + 1, c.a, c.b, *effort_rows(c, r, R), r, R)
        F = F + (J.T @ tau).reshape(-1, 6)
    return F


def start(model, r, q, nu, wrenches, joint_efforts, h):
    """F (N+1, 6) at t, the free momentum M_RB nu + h F (N, 6) about each origin and M^-1 M_A nu (N, 6)."""
    F = forces(model, r, q, nu, wrenches, joint_efforts)
    mu_free = np.einsum("nij,nj->ni", model.M_rb, nu) + h * F[:-1]
    nu_added = np.einsum("nij,nj->ni", model.M_inv[:-1] @ model.M_a, nu)
    return F, mu_free, nu_added


def _midpoint_residual(model, h, w_half, X, added_w):
    """g = w_half - [B T(exp(h w_half / 2)) X]_w - [M^-1 M_A nu]_w of the implicit midpoint rate, with the
    momentum X = (p, h_G) rotated to the midpoint frame and that rotation dR_half."""
    dR_half = quat_to_R(quat_exp(0.5 * h * w_half))
    X_half = rotate_cg_momentum(X, dR_half)
    g = w_half - np.einsum("nij,nj->ni", model.B[:, 3:], X_half.reshape(-1, 6)) - added_w
    return g, X_half, dR_half


def free_rate(model, h, mu, nu_added):
    """The engine's first guess of predict's midpoint rate for the free momentum mu (N, 6) about each origin: its
    fixed point with the step's rotation linearized, iterated twice from no rotation, w0 = [B X]_w + [M^-1 M_A nu]_w,
    w = [B (X + X x h w0 / 2)]_w + [M^-1 M_A nu]_w (X = to_cg mu; exp(S(theta)) X ~ X + X x theta, rows)."""
    B_w, X = model.B[:, 3:], np.einsum("nij,nj->ni", model.to_cg, mu).reshape(model.n_bodies, 2, 3)
    w0 = np.einsum("nij,nj->ni", B_w, X.reshape(-1, 6)) + nu_added[:, 3:]
    return w0 + np.einsum("nij,nj->ni", B_w, cross(X, 0.5 * h * w0[:, None, :]).reshape(-1, 6))


def predict(model, h, mu, w_prev, mu_prev, dR_prev, nu_added, r, q):
    """Motion over one step for the body momentum mu (N, 6) about each origin (frames at t), and the joint
    errors at its end.

    Midpoint rate w_half = [B T(exp(h w_half / 2)) X]_w + [M^-1 M_A nu]_w with X = (p, h_G) = to_cg mu and
    B = M^-1 [[I, 0], [S(r_g), I]] (B X = M^-1 mu), solved by NEWTON_STEPS simplified-Newton updates from
    the last solution (w_prev for mu_prev, midpoint rotation dR_prev) moved to first order by the change
    of momentum, dw = jac^-1 B_w T(dR_prev) dX, with jac = I - h/2 B_w dT/dtheta at T(dR_prev) X (this momentum
    in the last solution's midpoint frame). Then dR = exp(h w_half), the CG moves by
    dc = h exp(h w_half / 2) v_G,half, nu+ = B T(dR) X + M^-1 M_A nu and the pose advances by
    rigid_body.advance_pose. Returns (w_half, g (its residual), dR_half, nu+, r+, q+, C+ (n_rows,)[, eta+,
    eta_dot+ (n_coords,) when some joint has a limit]).
    """
    N, B_w, added_w = model.n_bodies, model.B[:, 3:], nu_added[:, 3:]
    X, X_prev = (np.einsum("nij,nj->ni", model.to_cg, m).reshape(N, 2, 3) for m in (mu, mu_prev))
    jac = np.eye(3) - 0.5 * h * (B_w @ rotate_cg_momentum_jacobian(rotate_cg_momentum(X, dR_prev)))
    jac_inv = _inv3(jac)
    dX = rotate_cg_momentum(X - X_prev, dR_prev).reshape(N, 6)
    w_half = w_prev + np.einsum("nij,nj->ni", jac_inv, np.einsum("nij,nj->ni", B_w, dX))
    for _ in range(NEWTON_STEPS):
        g = _midpoint_residual(model, h, w_half, X, added_w)[0]
        w_half = w_half - np.einsum("nij,nj->ni", jac_inv, g)
    g, X_half, dR_half = _midpoint_residual(model, h, w_half, X, added_w)
    nu_half = np.einsum("nij,nj->ni", model.B, X_half.reshape(N, 6)) + nu_added
    dq = quat_exp(h * w_half)
    dc = h * np.einsum("nij,nj->ni", dR_half, cg_velocity(nu_half, model.r_g))
    nu_plus = np.einsum("nij,nj->ni", model.B, rotate_cg_momentum(X, quat_to_R(dq)).reshape(N, 6)) + nu_added
    r_new, q_new, R_new = advance_pose(r, q, quat_to_R(q), model.r_g, dq, dc)
    rw, qw, nuw = with_world(r_new, q_new, nu_plus)
    Rw = np.concatenate([R_new, np.eye(3)[None]])
    out = (w_half, g, dR_half, nu_plus, r_new, q_new, cons.evaluate(model.constraints, rw, Rw, qw, geometry=False))
    return (out + coordinates(model.coords, rw, Rw, qw, nuw)) if model.limited.any() else out


def system_rows(model, r, q):
    """Joint errors C (n_rows,) and the Jacobian (n_rows + n_coords, 6 N) of the constraint rows followed
    by the joint coordinates' effort rows (d eta / dt = J_row nu), for the body-frame velocities of the
    N bodies (the world's columns are left out: it does not move)."""
    r, q = with_world(r, q)
    R = quat_to_R(q)
    cs, c = model.constraints, model.coords
    err, lin, ang, point = cons.evaluate(cs, r, R, q)
    c_lin, c_ang, c_point = effort_rows(c, r, R)
    J = cons.assemble_jacobian(model.n_bodies + 1, np.concatenate([cs.row_a, c.a]), np.concatenate([cs.row_b, c.b]),
                               np.concatenate([lin, c_lin]), np.concatenate([ang, c_ang]),
                               np.concatenate([point, c_point]), r, R)
    return err, J[:, :6 * model.n_bodies]


def joint_coordinates(model, r, q, nu):
    """Joint coordinates eta and rates eta_dot (joints.coordinates) of a state r (N, 3), q (N, 4), nu (N, 6)."""
    r, q, nu = with_world(r, q, nu)
    return coordinates(model.coords, r, quat_to_R(q), q, nu)


def row_bodies(model):
    """(parent, child) body of every row of system_rows' Jacobian: the constraint rows, then the coordinates'."""
    cs, c = model.constraints, model.coords
    return np.concatenate([cs.row_a, c.a]), np.concatenate([cs.row_b, c.b])


def solver_rows(model):
    """The rows of system_rows' Jacobian the impulse solver uses: every constraint row, then the effort row of
    each coordinate with a limit (its limit row, active or not)."""
    return np.concatenate([np.arange(model.constraints.n_rows), model.constraints.n_rows + np.flatnonzero(model.limited)])


def _regularization(model, J, mask):
    """(Jm, E): the rows J (m, 6 N) switched by mask (m,) (1 on, 0 off: Jm = diag(mask) J) and the diagonal E (m,) of
    the system A = Jm M^-1 Jm^T + diag(E): 1e-10 (tr(Jm M^-1 Jm^T) / m_on + 1e-300) on the rows on, 1 on the rows off
    (they decouple: their impulse stays 0); tr(Jm M^-1 Jm^T) = sum_n <M_n^-1, Jm_n^T Jm_n> over the bodies' columns."""
    Jm = J * mask[:, None]
    trace = 0.0
    for n in range(model.n_bodies):
        block = Jm[:, 6 * n:6 * n + 6]
        trace = trace + np.sum(model.M_inv[n] * (block.T @ block))
    on = sum(mask, 0.0)
    eps = 1e-10 * (trace / where(less(on, 1.0), 1.0, on) + 1e-300)
    return Jm, np.array([eps * on_i + (1.0 - on_i) for on_i in mask], dtype=object)


def effective_mass(model, J, mask):
    """A = Jm M^-1 Jm^T + diag(E) (m, m) and M^-1 Jm^T (6 N, m) (_regularization's Jm, E). Products only over the
    bodies each pair of rows shares (the world's columns are not in J)."""
    a, b = (x[solver_rows(model)] for x in row_bodies(model))
    N, m = model.n_bodies, len(J)
    Jm, E = _regularization(model, J, mask)
    MinvJt = np.zeros((6 * N, m), dtype=object)
    A = np.zeros((m, m), dtype=object)
    for n in range(N):
        rows = np.flatnonzero((a == n) | (b == n))
        if not rows.size:
            continue
        block = Jm[rows, 6 * n:6 * n + 6]
        MinvJt[6 * n:6 * n + 6, rows] = model.M_inv[n] @ block.T
        A[np.ix_(rows, rows)] = A[np.ix_(rows, rows)] + block @ MinvJt[6 * n:6 * n + 6, rows]
    return A + np.diag(E), MinvJt


def kkt_nodes(model):
    """The nodes of the KKT matrix K = [[M, Jm^T], [Jm, -diag(E)]] of the solver rows in their elimination order:
    ("body", n) and ("edge", rows) (the solver rows between one pair of bodies), ordered leaf first along a spanning
    tree of the bodies (rooted at the world where a joint holds a body to it): each body, then the edge to its
    parent, the root last; then the edges that close loops. In this order a tree eliminates without fill
    (Baraff 1996, "Linear-time dynamics using Lagrange multipliers")."""
    a, b = (x[solver_rows(model)] for x in row_bodies(model))
    N = model.n_bodies
    pairs = {}
    for i, pair in enumerate(zip(np.minimum(a, b), np.maximum(a, b))):
        pairs.setdefault(tuple(int(x) for x in pair), []).append(i)
    neighbours = {n: [] for n in range(N + 1)}
    for pair in pairs:
        neighbours[pair[0]].append(pair)
        neighbours[pair[1]].append(pair)
    order, seen, tree = [], set(), set()

    def visit(n, via):
        seen.add(n)
        for pair in neighbours[n]:
            child = pair[0] if pair[1] == n else pair[1]
            if child not in seen:
                tree.add(pair)
                visit(child, pair)
        if n < N:
            order.append(("body", n))
        if via is not None:
            order.append(("edge", np.array(pairs[via])))

    for root in [N] + list(range(N)):
        if root not in seen:
            visit(root, None)
    return order + [("edge", np.array(rows)) for pair, rows in pairs.items() if pair not in tree]


def sequential_blocks(model):
    """The sequential sweep's blocks: lists of row indices (into solver_rows) of each joint, then one per limit row."""
    cs = model.constraints
    blocks = [np.flatnonzero(cs.row_joint == j) for j in range(len(model.joint_names))]
    limits = [np.array([cs.n_rows + k]) for k in range(int(model.limited.sum()))]
    return [b for b in blocks if b.size] + limits


def _kkt_structure(model):
    """The nodes (kkt_nodes), the sign of each pivot (+1 body, -1 edge) and, per edge node k, its bodies' nodes kb
    with the key of their coupling block ((k, kb) or (kb, k), the later node first)."""
    nodes = kkt_nodes(model)
    a, b = (x[solver_rows(model)] for x in row_bodies(model))
    where_body = {x: k for k, (kind, x) in enumerate(nodes) if kind == "body"}
    signs = [1 if kind == "body" else -1 for kind, _ in nodes]
    links = {k: [(n, where_body[n]) for n in sorted({int(a[x[0]]), int(b[x[0]])} - {model.n_bodies})]
             for k, (kind, x) in enumerate(nodes) if kind == "edge"}
    keys = [(k, kb) if k > kb else (kb, k) for k, pairs in links.items() for _, kb in pairs]
    return nodes, signs, links, elimination_pattern(len(nodes), keys)


def factor(model, J, mask):
    """The impulse solver's data for the rows J (m, 6 N) switched by mask (m,), as a list of arrays. LGS: the block
    LDL^T factor (linalg.block_ldl) of the KKT matrix [[M, Jm^T], [Jm, -diag(E)]] (_regularization) in kkt_nodes'
    order — M_n = M_RB,n + M_A,n for a body, -diag(E) for an edge, Jm[rows, body n's columns] between an edge and
    its bodies — per node its L_k, then its W_i (the later nodes of linalg.elimination_pattern). Sequential: per
    block k of sequential_blocks the inverse D_k^-1 of its diagonal block of A = Jm M^-1 Jm^T + diag(E) and
    G_k = D_k^-1 A_k (its rows of A), then M^-1 Jm^T (effective_mass)."""
    if model.method == "lgs":
        nodes, signs, links, _ = _kkt_structure(model)
        Jm, E = _regularization(model, J, mask)
        diagonal = [model.M_rb[x] + model.M_a[x] if kind == "body" else -np.diag(E[x]) for kind, x in nodes]
        coupling = {}
        for k, pairs in links.items():
            rows = nodes[k][1]
            for n, kb in pairs:
                block = Jm[np.ix_(rows, np.arange(6 * n, 6 * n + 6))]
                coupling[(k, kb) if k > kb else (kb, k)] = block if k > kb else block.T
        L, W = block_ldl(diagonal, coupling, signs)
        return [x for k in range(len(L)) for x in [L[k], *W[k].values()]]
    A, MinvJt = effective_mass(model, J, mask)
    out = []
    for k in sequential_blocks(model):
        D_inv, _ = inverse(A[np.ix_(k, k)])
        out += [D_inv, D_inv @ A[k]]
    return out + [MinvJt]


def solve(model, data, rhs):
    """(dlambda, M^-1 Jm^T dlambda) for A dlambda = rhs with `factor`'s data. LGS: the KKT solve
    K (dnu, -dlambda) = (0, rhs) (linalg.block_ldl_solve). Sequential: one symmetric block Gauss-Seidel sweep from
    zero over the joints forward then backward, x_k += D_k^-1 rhs_k - G_k x."""
    if model.method == "lgs":
        nodes, signs, _, pattern = _kkt_structure(model)
        L, W, at = [], [], 0
        for later in pattern:
            L.append(data[at])
            W.append(dict(zip(later, data[at + 1:at + 1 + len(later)])))
            at += 1 + len(later)
        z = block_ldl_solve(L, W, signs, [np.zeros(6) if kind == "body" else rhs[x] for kind, x in nodes])
        dlam = np.zeros(len(rhs), dtype=object)
        dnu = np.zeros(6 * model.n_bodies, dtype=object)
        for (kind, x), part in zip(nodes, z):
            if kind == "body":
                dnu[6 * x:6 * x + 6] = part
            else:
                dlam[x] = -part
        return dlam, dnu
    x = np.zeros(len(rhs), dtype=object)
    sweep = list(zip(sequential_blocks(model), zip(data[:-1:2], data[1:-1:2])))
    for k, (D_inv, G) in sweep + sweep[::-1]:
        x[k] = x[k] + D_inv @ rhs[k] - G @ x
    return x, data[-1] @ x


class Kernels:
    """The model's traced phases as Kernels (start, predict, system, coordinates), each traced on its first use
    (the engine's step is its own compiled Function: start and coordinates serve `generalized_forces` and
    `joint_state`, predict and system the tests of the traced arithmetic). Models of equal content share the
    traced Functions (each has its own buffers)."""

    def __init__(self, model):
        N, nc = model.n_bodies, model.coords.size
        self._model = model
        self._phases = {"start": (start, [(N, 3), (N, 4), (N, 6), (N, 6), (nc,), (1,)]),
                        "predict": (predict, [(1,), (N, 6), (N, 3), (N, 6), (N, 3, 3), (N, 6), (N, 3), (N, 4)]),
                        "system": (system_rows, [(N, 3), (N, 4)]),
                        "coordinates": (joint_coordinates, [(N, 3), (N, 4), (N, 6)])}

    def __getattr__(self, name):
        if name.startswith("_") or name not in self._phases:
            raise AttributeError(name)
        fn, shapes = self._phases[name]
        kernel = compiled(self._model, fn, shapes)
        setattr(self, name, kernel)
        return kernel
