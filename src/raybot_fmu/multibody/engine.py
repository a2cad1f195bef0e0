"""One time step of the impulse-based multibody dynamics (seed §II.B and §II.D, the IBDS scheme).

Per step of size h, with the generalized forces F (external + gravity + joint efforts) at t:

1. Velocity update in momentum form, implicit in the step's own rotation:
       M nu+ = Ad*(dg)^-1 (M_RB nu + h F + J^T lambda) + M_A nu,   M = M_RB + M_A,
   where dg = (exp(h S(w_half)), CG moved by h v_G,half) is the pose increment with the implicit
   midpoint rate w_half (Newton), and Ad*^-1 carries a body momentum about the moving CG into the new
   body frame (rigid_body.rotate_cg_momentum). Its first-order expansion is eq. (1),
   M nu_dot + C(nu) nu = F; with M_A = 0 it conserves the inertial linear and angular momentum of a
   free system exactly (joint impulses are equal and opposite at a common point).
2. Position stage: impulses lambda are iterated until the joint errors C predicted at t + h under the
   motion nu+ are below the position tolerance (LGS: all rows solved together,
   h J M^-1 J^T dlambda = -C; sequential: one symmetric block Gauss-Seidel sweep over the joints per
   iteration).
3. Positions advance with nu+ (rigid_body.advance_pose) — the same map the prediction used, so the
   end-of-step error equals the last predicted one.
4. Velocity stage: impulses at t + h remove the relative velocity at every joint (J nu = 0).

The arithmetic of each phase (forces and momenta at t; one prediction: midpoint Newton, pose, errors;
the constraint rows at a pose) runs as a compiled kernel (kernels.py, traced on the model's first
step); this module keeps the iteration logic: the Newton and position tolerance tests, the limit
active set, the LGS/sequential impulse solves (numpy/LAPACK) and the velocity stage.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from ..errors import DivergedError, refuse_non_finite
from .kernels import NEWTON_STEPS
from .model import BodyState, MultibodyModel

NEWTON_LIMIT = 20  # midpoint Newton updates per prediction before giving up on its tolerance


def joint_state(model: MultibodyModel, state: BodyState):
    """Joint coordinates eta and rates eta_dot (n_coords,) of a state (kernels.joint_coordinates)."""
    eta, rate = model.kernels.coordinates(state.r, state.q, state.nu)
    return eta.copy(), rate.copy()


def generalized_forces(model: MultibodyModel, state: BodyState, wrenches, joint_efforts):
    """F (N+1, 6): external wrenches + gravity at the CG + joint efforts u - D1 eta - D2 eta_dot (kernels.forces)."""
    wrenches = np.asarray(wrenches, dtype=float).reshape(model.n_bodies, 6)
    joint_efforts = np.asarray(joint_efforts, dtype=float).reshape(model.coords.size)
    return model.kernels.start(state.r, state.q, state.nu, wrenches, joint_efforts, 0.0)[0].copy()


class _System:
    """Jacobian and factorized effective mass A = J M^-1 J^T of the constraint rows at one configuration.

    Rows: the joints' primitive constraints, then one row per joint coordinate in `limit_coords`
    (a limit that is reached: its effort row, so that d eta / dt = J_row nu); columns: the N bodies'
    body-frame velocities (the world does not move).
    LGS keeps the Cholesky factor of A; sequential keeps the inverse D^-1 of A's diagonal joint blocks
    and, per block k (rows made contiguous by the permutation `order`), G_k = D_k^-1 A_k.
    """

    def __init__(self, model, r, q, limit_coords=()):
        cs = model.constraints
        err, J_all = model.kernels.system(r, q)
        self.error = err.copy()
        row_joint = cs.row_joint
        if len(limit_coords):
            self.J = J_all[np.concatenate([np.arange(cs.n_rows), cs.n_rows + limit_coords])]
            # each limit row is a block of its own in the sequential sweep
            row_joint = np.concatenate([row_joint, len(model.joint_names) + limit_coords])
        else:
            self.J = J_all[:cs.n_rows].copy()
        self.MinvJt = model.M_inv_dense @ self.J.T
        A = self.J @ self.MinvJt
        m = len(A)
        A.ravel()[::m + 1] += 1e-10 * (np.trace(A) / max(m, 1) + 1e-300)  # regularized diagonal
        self.method = model.method
        if m and self.method == "lgs":
            self.factor, info = lapack.dpotrf(A, lower=1, clean=0)
            if info != 0:
                raise np.linalg.LinAlgError(f"constraint effective mass not positive definite (dpotrf info {info})")
        if self.method == "sequential":
            self._block_jacobi(A, row_joint)

    def _block_jacobi(self, A, row_joint):
        """Permutation making every joint's rows contiguous, D^-1 (block diagonal) and G = D^-1 A."""
        self.order = np.argsort(row_joint, kind="stable")
        _, starts, sizes = np.unique(row_joint[self.order], return_index=True, return_counts=True)
        A = A[np.ix_(self.order, self.order)]
        D_inv = np.zeros_like(A)
        for size in np.unique(sizes):  # invert all blocks of one size together
            k = starts[sizes == size][:, None] + np.arange(size)
            D_inv[k[:, :, None], k[:, None, :]] = np.linalg.inv(A[k[:, :, None], k[:, None, :]])
        self.D_inv = D_inv
        G = D_inv @ A
        spans = [slice(s, s + n) for s, n in zip(starts, sizes)]
        self.sweep = [(k, G[k]) for k in spans + spans[::-1]]  # symmetric: joints forward, then backward

    def solve(self, rhs):
        """dlambda with A dlambda = rhs (LGS), or one symmetric block Gauss-Seidel sweep from zero (sequential):
        per block k, x_k += D_k^-1 (rhs_k - A_k x)."""
        if self.method == "lgs":
            return lapack.dpotrs(self.factor, rhs, lower=1)[0]
        c = self.D_inv @ rhs[self.order]
        x = np.zeros_like(rhs)
        for k, G_k in self.sweep:
            x[k] += c[k] - G_k @ x
        out = np.empty_like(x)
        out[self.order] = x
        return out

    def impulse_to_velocity(self, lam):
        """Stacked body-frame velocity change M^-1 J^T lambda, as (N, 6)."""
        return (self.MinvJt @ lam).reshape(-1, 6)


class _Prediction:
    """The motion of one step for successive momenta (the position stage's predictions), by the predict
    kernel: each call continues Newton from the last solution (rate, momentum, midpoint rotation) until
    the midpoint residual is |g| <= 1e-14 (1 + |w_half|) (normally within the kernel's NEWTON_STEPS updates).
    The first guess is w_half = w + h/2 dw/dt with the last step's angular acceleration."""

    def __init__(self, model, h, state, nu_added):
        self.kernel = model.kernels.predict
        h_in, _, w, _, dR, nu_added_in, r, q = self.kernel.inputs
        h_in[0], nu_added_in[...], r[...], q[...] = h, nu_added, state.r, state.q
        w[...] = state.nu[:, 3:] + 0.5 * h * state.acceleration[:, 3:]
        dR[...] = np.eye(3)
        self.first = True

    def __call__(self, mu):
        """(nu+, r+, q+, C+[, eta+, eta_dot+]) for the body momentum mu (N, 6) about each origin, frames at t;
        C+ (and eta+) are overwritten by the next call."""
        _, mu_in, w, mu_prev, dR = self.kernel.inputs[:5]
        mu_in[...] = mu
        if self.first:  # no last solution to move
            mu_prev[...], self.first = mu, False
        for _ in range(-(-NEWTON_LIMIT // NEWTON_STEPS)):
            self.kernel.evaluate()
            out = self.kernel.outputs
            w[...], dR[...], mu_prev[...] = out[0], out[2], mu  # the next evaluation continues from here
            g = out[1]
            if np.abs(g).max() <= 1e-14 * (1.0 + np.abs(w).max()):
                break
        return [o.copy() for o in out[3:6]] + out[6:]


def step(model: MultibodyModel, state: BodyState, wrenches, joint_efforts, dt: float) -> BodyState:
    """Advance all bodies by dt: wrenches (N, 6) body-frame (F, M) about each origin, efforts (n_coords,)."""
    N, h = model.n_bodies, float(dt)
    wrenches = np.asarray(wrenches, dtype=float).reshape(N, 6)
    joint_efforts = np.asarray(joint_efforts, dtype=float).reshape(model.coords.size)
    if not (np.isfinite(wrenches).all() and np.isfinite(joint_efforts).all()):
        refuse_non_finite(model.body_names, state.t, {"wrench": wrenches})
        refuse_non_finite(model.coordinate_names, state.t, {"effort": joint_efforts[:, None]})
    _, mu_free, nu_added = (x.copy() for x in model.kernels.start(state.r, state.q, state.nu, wrenches,
                                                                   joint_efforts, h))
    impulse = np.zeros((N, 6))  # accumulated J^T lambda, body frame at t
    predict = _Prediction(model, h, state, nu_added)

    c = model.coords
    limited = model.limited
    has_limits = limited.any()
    active = np.zeros(c.size, dtype=bool)  # limits reached during this step (kept for the step)
    bound = np.zeros(c.size)  # the stop each active limit reached: its upper or its lower bound
    iterations, residual, converged = 0, 0.0, True
    nu_new, r_new, q_new, err, *joint_new = predict(mu_free)
    constrained = model.constraints.n_rows or has_limits
    if constrained:
        system = state.system if state.system is not None else _System(model, state.r, state.q)
        converged = False
        for iterations in range(1, model.max_iterations + 1):
            if has_limits:
                eta = joint_new[0]
                reached = limited & ~active & ((eta > c.upper) | (eta < c.lower))
                if reached.any():
                    bound[reached] = np.where(eta > c.upper, c.upper, c.lower)[reached]
                    active |= reached
                    system = _System(model, state.r, state.q, np.flatnonzero(active))
                err = np.concatenate([err, (eta - bound)[active]])
            residual = float(np.abs(err).max()) if err.size else 0.0
            if residual <= model.position_tolerance:
                converged = True
                break
            dlam = system.solve(-err / h)
            impulse += (system.J.T @ dlam).reshape(N, 6)
            nu_new, r_new, q_new, err, *joint_new = predict(mu_free + impulse)

    vel_residual, after = 0.0, None
    if constrained:
        stopped = np.zeros(c.size, dtype=bool)
        if has_limits:
            eta, rate = joint_new
            tol = model.position_tolerance
            v_tol = model.velocity_tolerance  # a rate within the tolerance is at rest, not leaving the stop
            stopped = limited & (((eta >= c.upper - tol) & (rate > v_tol))
                                 | ((eta <= c.lower + tol) & (rate < -v_tol)))
        after = _System(model, r_new, q_new, np.flatnonzero(stopped))
        for _ in range(model.max_iterations):
            u = after.J @ nu_new.reshape(-1)
            vel_residual = float(np.abs(u).max()) if u.size else 0.0
            if vel_residual <= model.velocity_tolerance:
                break
            nu_new = nu_new + after.impulse_to_velocity(after.solve(-u))
        residual = float(np.abs(after.error).max()) if after.error.size else 0.0
        converged = converged and vel_residual <= model.velocity_tolerance
        if stopped.any():
            after = None  # the next step starts from the plain joint rows
    finite = np.isfinite(r_new).all(axis=1) & np.isfinite(q_new).all(axis=1) & np.isfinite(nu_new).all(axis=1)
    if not finite.all():
        raise DivergedError(model.body_names[int(np.argmin(finite))], state.t + h, h)
    return BodyState(
        t=state.t + h, r=r_new, q=q_new, nu=nu_new,
        acceleration=(nu_new - state.nu) / h, iterations=iterations,
        position_residual=residual, velocity_residual=vel_residual, converged=converged, system=after)


def simulate(model: MultibodyModel, state: BodyState, t_end: float, dt: float | None = None,
             wrench_fn=None, effort_fn=None, record_every: int = 1):
    """Run loop: wrench_fn(state) -> (N, 6), effort_fn(state) -> (n_coords,); returns the recorded states."""
    dt = model.time_step if dt is None else dt
    zeros_w, zeros_u = np.zeros((model.n_bodies, 6)), np.zeros(model.coords.size)
    states = [state]
    n_steps = int(round((t_end - state.t) / dt))
    for k in range(1, n_steps + 1):
        w = zeros_w if wrench_fn is None else wrench_fn(state)
        u = zeros_u if effort_fn is None else effort_fn(state)
        state = step(model, state, w, u, dt)
        if k % record_every == 0:
            states.append(state)
    return states
