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
   h J M^-1 J^T dlambda = -C, by the KKT factor of kernels.factor; sequential: one symmetric block Gauss-Seidel sweep over the joints per
   iteration). A joint limit that the prediction passes becomes a row of its own (eta = its bound)
   for the rest of the step.
3. Positions advance with nu+ (rigid_body.advance_pose) — the same map the prediction used, so the
   end-of-step error equals the last predicted one.
4. Velocity stage: impulses at t + h remove the relative velocity at every joint (J nu = 0), and at
   every limit the coordinate has reached and still moves into.

The whole step is ONE CasADi Function (`step_function`): the phases of kernels.py traced to SX
Functions, and the iterations as a graph of them with early exit (compiled.repeat_until): Newton until
|g| <= 1e-14 (1 + |w_half|) (at most NEWTON_LIMIT updates), the position stage until max |C| <= the
position tolerance (at most max_iterations checks), the velocity stage likewise. The limit active set is
a mask over every limited coordinate's row (a row off is decoupled with a unit diagonal: its impulse
stays 0), so the solver's rows are fixed while tracing. `step` evaluates that Function compiled to C
(compiled.loaded: from the cache without tracing when it has it); the native RigidBodyDynamics.fmu
carries the same C.
"""

from __future__ import annotations

import math

import casadi
import numpy as np

from ..compiled import (Kernel, Recipe, column, content_key, flat_kernel, loaded, pack, pattern, repeat_until, sx_function,
                        symbols, unpack)
from ..errors import DivergedError, refuse_non_finite
from . import kernels
from .kernels import NEWTON_STEPS
from .model import BodyState, MultibodyModel, constant_pattern, constants, with_constants

NEWTON_LIMIT = 20  # midpoint Newton updates per prediction before giving up on its tolerance
REPORT = ("iterations", "position_residual", "velocity_residual", "converged")  # the step's solver report


def joint_state(model: MultibodyModel, state: BodyState):
    """Joint coordinates eta and rates eta_dot (n_coords,) of a state (kernels.joint_coordinates)."""
    eta, rate = model.kernels.coordinates(state.r, state.q, state.nu)
    return eta.copy(), rate.copy()


def generalized_forces(model: MultibodyModel, state: BodyState, wrenches, joint_efforts):
    """F (N+1, 6): external wrenches + gravity at the CG + joint efforts u - D1 eta - D2 eta_dot (kernels.forces)."""
    wrenches = np.asarray(wrenches, dtype=float).reshape(model.n_bodies, 6)
    joint_efforts = np.asarray(joint_efforts, dtype=float).reshape(model.coords.size)
    return model.kernels.start(state.r, state.q, state.nu, wrenches, joint_efforts, 0.0)[0].copy()


def _max_abs(x):
    """max |x_i| of traced entries (0 for none)."""
    return casadi.mmax(casadi.fabs(column(x))) if len(x) else casadi.SX(0.0)


class _Layout:
    """Named slices of a flat vector: `add(name, size)` in order, then `split(x)` -> dict of pieces."""

    def __init__(self):
        self.parts, self.size = {}, 0

    def add(self, name, size):
        self.parts[name] = slice(self.size, self.size + size)
        self.size += size
        return self

    def split(self, x):
        return {k: x[s] for k, s in self.parts.items()}


def step_function(model: MultibodyModel) -> casadi.Function:
    """step(x, u, c, h) -> (x+, report): x = (r, q, nu, acceleration) of the N bodies flattened (N*19), then
    (constrained systems) the cache of the plain constraint system at the pose (solver rows J and factor,
    packed, and 1 if valid: an x with 0 there recomputes it); u = (wrenches (N, 6) body frame about each
    origin, joint efforts (n_coords,)); c = model.constants()[model.constant_pattern()]; report = REPORT.
    See the module docstring; every phase is a traced kernels.py function."""
    N, nc = model.n_bodies, model.coords.size
    nr, limited = model.constraints.n_rows, np.flatnonzero(model.limited)
    keep = constant_pattern(model)
    nl, ns, n_c = len(limited), nr + len(limited), int(keep.sum())
    has_limits = nl > 0
    tag = content_key(model)[:12]  # names unique to the model's content: equal models give the same C
    sx = lambda name, fn, sizes: sx_function(f"{name}_{tag}", fn, sizes)
    m_of = lambda c: with_constants(model, c, keep)

    # -- the constraint system at a pose: errors, solver rows J, the solver's data (kernels.factor; sparse, packed)
    def system_outputs(r, q, mask, c):
        m = m_of(c)
        err, J_all = kernels.system_rows(m, r.reshape(N, 3), q.reshape(N, 4))
        J = J_all[kernels.solver_rows(m)]
        parts = kernels.factor(m, J, mask)
        return err, J, parts, np.concatenate([np.ravel(d) for d in parts] + [np.zeros(0, dtype=object)])

    pr, pq, pm = (symbols(n, (k,))[1] for n, k in (("r", 3 * N), ("q", 4 * N), ("mask", ns)))
    pc = symbols("c", (n_c,))[1]
    _, J0, parts0, data0 = system_outputs(pr, pq, pm, pc)
    keep_J, keep_data = pattern(J0), pattern(data0)
    part_shapes = [np.shape(d) for d in parts0]

    def unpack_data(x):
        flat, out, at = unpack(x, keep_data), [], 0
        for shape in part_shapes:
            size = int(np.prod(shape))
            out.append(flat[at:at + size].reshape(shape))
            at += size
        return out

    def packed_system(r, q, mask, c):
        err, J, _, flat = system_outputs(r, q, mask, c)
        return [column(err), pack(J, keep_J), pack(flat, keep_data)]
    system = sx("system", packed_system, [3 * N, 4 * N, ns, n_c])
    nJ, nD = int(keep_J.sum()), int(keep_data.sum())

    # -- start: the free momentum, M^-1 M_A nu and the first guess of the midpoint rate
    def start_outputs(r, q, nu, w, e, h, c):
        m = m_of(c)
        _, mu_free, nu_added = kernels.start(m, r.reshape(N, 3), q.reshape(N, 4), nu.reshape(N, 6), w.reshape(N, 6), e, h)
        return [column(mu_free), column(nu_added), column(kernels.free_rate(m, h, mu_free, nu_added))]
    start = sx("start", start_outputs, [3 * N, 4 * N, 6 * N, 6 * N, nc, 1, n_c])

    # -- one prediction (NEWTON_STEPS updates), and Newton to its tolerance
    pred = _Layout().add("w", 3 * N).add("dR", 9 * N).add("mu_prev", 6 * N).add("nu", 6 * N).add("r", 3 * N) \
        .add("q", 4 * N).add("err", nr).add("eta", nc if has_limits else 0).add("rate", nc if has_limits else 0) \
        .add("done", 1)

    def newton_pass(s, h, mu, nu_added, r, q, c):
        p = pred.split(s)
        out = kernels.predict(m_of(c), h, mu.reshape(N, 6), p["w"].reshape(N, 3), p["mu_prev"].reshape(N, 6),
                              p["dR"].reshape(N, 3, 3), nu_added.reshape(N, 6), r.reshape(N, 3), q.reshape(N, 4))
        w_half, g, dR_half, nu_p, r_p, q_p, err, *joint = out
        done = casadi.le(_max_abs(g), 1e-14 * (1.0 + _max_abs(w_half)))
        return [casadi.vertcat(column(w_half), column(dR_half), column(mu), column(nu_p), column(r_p), column(q_p),
                               column(err), *(column(j) for j in joint), done)]
    newton = repeat_until(f"newton_{tag}", sx("newton_pass", newton_pass,
                                                       [pred.size, 1, 6 * N, 6 * N, 3 * N, 4 * N, n_c]),
                          -(-NEWTON_LIMIT // NEWTON_STEPS), pred.parts["done"].start)

    # -- the limit check and the residual of a prediction
    lower, upper = model.coords.lower[limited], model.coords.upper[limited]

    def check(err, eta, active, bound, tol):
        """(active', bound', errors of all solver rows, max |error|) after the prediction's eta."""
        if not has_limits:
            return active, bound, err, _max_abs(err)
        e = eta[limited]
        above = np.frompyfunc(lambda x, u: x > u, 2, 1)(e, upper)
        below = np.frompyfunc(lambda x, l: x < l, 2, 1)(e, lower)
        reached = np.frompyfunc(lambda a, x, y: casadi.logic_and(1 - a, casadi.logic_or(x, y)), 3, 1)(active, above,
                                                                                                    below)
        bound = np.frompyfunc(casadi.if_else, 3, 1)(reached, np.frompyfunc(casadi.if_else, 3, 1)(above, upper, lower),
                                                    bound)
        active = np.frompyfunc(casadi.logic_or, 2, 1)(active, reached)
        rows = np.concatenate([err, (e - bound) * active])
        return active, bound, rows, _max_abs(rows)

    # -- the position stage: solve, predict, check
    pos = _Layout().add("impulse", 6 * N).add("pred", pred.size).add("active", nl).add("bound", nl) \
        .add("iterations", 1).add("residual", 1).add("done", 1)
    plain_mask = np.concatenate([np.ones(nr), np.zeros(nl)])

    def impulse_update(s, J, data, h, mask_from_state):
        """J^T dlambda of one solve of the solver rows for the state s (position loop)."""
        p = pos.split(s)
        pp = pred.split(p["pred"])
        mask = np.concatenate([np.ones(nr), p["active"]]) if mask_from_state else plain_mask
        rows = np.concatenate([pp["err"], (pp["eta"][limited] - p["bound"]) * p["active"]]) if has_limits else pp["err"]
        dlam = kernels.solve(model, unpack_data(data), -rows / h)[0]
        return [column(unpack(J, keep_J).T @ (dlam * mask))]

    solve_step = sx("solve", lambda s, J, data, h: impulse_update(s, J, data, h, False), [pos.size, nJ, nD, 1])

    S, mu_free, nu_added, r0, q0, c, h, J0s, D0s = (casadi.MX.sym(n, k) for n, k in (
        ("s", pos.size), ("mu_free", 6 * N), ("nu_added", 6 * N), ("r", 3 * N), ("q", 4 * N), ("c", n_c), ("h", 1),
        ("J0", nJ), ("D0", nD)))
    P = pos.split(S)
    if has_limits:  # with a limit on, the rows it switches on need their own factor
        def limited_solve(s, r, q, c, h):
            p = pos.split(s)
            mask = np.concatenate([np.ones(nr), p["active"]])
            _, J, _, flat = system_outputs(r, q, mask, c)
            return impulse_update(s, pack(J, keep_J), pack(flat, keep_data), h, True)
        with_limits = sx("solve_limits", limited_solve, [pos.size, 3 * N, 4 * N, n_c, 1])
        wrapped_plain = casadi.Function(f"plain_{tag}", [S, r0, q0, c, h, J0s, D0s],
                                        [solve_step(S, J0s, D0s, h)])
        wrapped_limits = casadi.Function(f"limits_{tag}", [S, r0, q0, c, h, J0s, D0s],
                                         [with_limits(S, r0, q0, c, h)])
        any_active = casadi.mmax(P["active"])
        d_impulse = casadi.Function.conditional(f"which_{tag}", [wrapped_plain], wrapped_limits)(
            any_active, S, r0, q0, c, h, J0s, D0s)
    else:
        d_impulse = solve_step(S, J0s, D0s, h)
    impulse = P["impulse"] + d_impulse
    pp = pred.split(P["pred"])
    seed = casadi.vertcat(pp["w"], pp["dR"], pp["mu_prev"], pp["nu"], pp["r"], pp["q"], pp["err"], pp["eta"],
                          pp["rate"], casadi.MX(0.0))
    new_pred = newton(seed, h, mu_free + impulse, nu_added, r0, q0, c)

    def check_state(p_new, active, bound, iterations, c):
        q_ = pred.split(p_new)
        tol = m_of(c).position_tolerance.item()
        active, bound, _, residual = check(q_["err"], q_["eta"], active, bound, tol)
        return [casadi.vertcat(column(active), column(bound), iterations[0] + 1, residual,
                               casadi.le(residual, tol))]
    checker = sx("check", check_state, [pred.size, nl, nl, 1, n_c])
    checked = checker(new_pred, P["active"], P["bound"], P["iterations"], c)
    position_pass = casadi.Function(f"position_pass_{tag}", [S, mu_free, nu_added, r0, q0, c, h, J0s, D0s],
                                    [casadi.vertcat(impulse, new_pred, checked)])
    position = repeat_until(f"position_{tag}", position_pass, max(model.max_iterations - 1, 0),
                            pos.parts["done"].start)

    # -- the velocity stage at t + h
    vel = _Layout().add("nu", 6 * N).add("residual", 1).add("done", 1)

    def velocity_pass(s, J, data, mask, c):
        v = vel.split(s)
        J_ = unpack(J, keep_J)
        nu = v["nu"] + kernels.solve(model, unpack_data(data), -(J_ @ v["nu"]) * mask)[1]
        u = (J_ @ nu) * mask
        residual = _max_abs(u)
        return [casadi.vertcat(column(nu), residual, casadi.le(residual, m_of(c).velocity_tolerance.item()))]
    velocity = repeat_until(f"velocity_{tag}", sx("velocity_pass", velocity_pass, [vel.size, nJ, nD, ns, n_c]),
                            max(model.max_iterations - 1, 0), vel.parts["done"].start)

    # -- the whole step
    constrained = nr > 0 or has_limits
    n_cache = nJ + nD + 1 if constrained else 0
    X, U, C, H = (casadi.MX.sym("x", 19 * N + n_cache), casadi.MX.sym("u", 6 * N + nc), casadi.MX.sym("c", n_c),
                  casadi.MX.sym("h"))
    r, q, nu, _, cache = casadi.vertsplit(X, [0, 3 * N, 7 * N, 13 * N, 19 * N, 19 * N + n_cache])
    mu_f, nu_a, w_guess = start(r, q, nu, U[:6 * N], U[6 * N:], H, C)
    eye = casadi.DM(np.tile(np.eye(3).T.ravel(), N))
    first = newton(casadi.vertcat(w_guess, eye, mu_f, casadi.MX.zeros(pred.size - 18 * N)), H, mu_f, nu_a, r, q, C)
    s0 = casadi.vertcat(casadi.MX.zeros(6 * N), first, checker(first, casadi.MX.zeros(nl), casadi.MX.zeros(nl),
                                                              casadi.MX(0.0), C))
    if constrained:  # the plain system at the start pose: the last step's (passed on, not copied), unless it had a
        # limit row on
        inputs = [S, mu_free, nu_added, r0, q0, c, h, J0s, D0s]
        fresh = casadi.Function(f"fresh_{tag}", inputs, [position(
            S, mu_free, nu_added, r0, q0, c, h, *system(r0, q0, casadi.DM(plain_mask), c)[1:3])])
        kept = casadi.Function(f"kept_{tag}", inputs, [position(*inputs)])
        s_end = casadi.Function.conditional(f"start_system_{tag}", [fresh], kept)(
            cache[-1], s0, mu_f, nu_a, r, q, C, H, cache[:nJ], cache[nJ:nJ + nD])
    else:
        s_end = s0
    fin = pos.split(s_end)
    p_end = pred.split(fin["pred"])
    nu_new, r_new, q_new = p_end["nu"], p_end["r"], p_end["q"]
    if constrained:
        if has_limits:
            def stopped_mask(p_new, c):
                q_ = pred.split(p_new)
                m = m_of(c)
                tol, v_tol = m.position_tolerance.item(), m.velocity_tolerance.item()
                e, rate = q_["eta"][limited], q_["rate"][limited]
                at_upper = np.frompyfunc(lambda x, rt, u: casadi.logic_and(x >= u - tol, rt > v_tol), 3, 1)(e, rate, upper)
                at_lower = np.frompyfunc(lambda x, rt, l: casadi.logic_and(x <= l + tol, rt < -v_tol), 3, 1)(e, rate, lower)
                return [column(np.concatenate([np.ones(nr), np.frompyfunc(casadi.logic_or, 2, 1)(at_upper, at_lower)]))]
            mask_after = sx("stopped", stopped_mask, [pred.size, n_c])(fin["pred"], C)
        else:
            mask_after = casadi.DM(plain_mask)
        err_after, J_after, D_after = system(r_new, q_new, mask_after, C)
        def velocity_check(nu_, J, mask, c):
            residual = _max_abs((unpack(J, keep_J) @ nu_) * mask)
            return [casadi.vertcat(column(nu_), residual, casadi.le(residual, m_of(c).velocity_tolerance.item()))]
        v_start = sx("velocity_start", velocity_check, [6 * N, nJ, ns, n_c])(nu_new, J_after, mask_after, C)
        v_end = vel.split(velocity(v_start, J_after, D_after, mask_after, C))
        nu_new, vel_res = v_end["nu"], v_end["residual"]
        pos_res = casadi.mmax(casadi.fabs(err_after)) if nr else casadi.MX(0.0)
        converged = casadi.logic_and(casadi.logic_and(fin["done"], v_end["done"]), p_end["done"])
        reusable = 1.0 - casadi.mmax(mask_after[nr:]) if has_limits else casadi.MX(1.0)
        cache_new = casadi.vertcat(J_after, D_after, reusable)
    else:
        vel_res, pos_res, converged, cache_new = casadi.MX(0.0), casadi.MX(0.0), p_end["done"], casadi.MX(0, 1)
    acc_new = (nu_new - nu) / H
    report = casadi.vertcat(fin["iterations"], pos_res, vel_res, converged)
    return casadi.Function(f"multibody_step_{tag}", [X, U, C, H],
                           [casadi.vertcat(r_new, q_new, nu_new, acc_new, cache_new), report])


def compiled_step(model: MultibodyModel) -> Kernel:
    """The model's step Function compiled (compiled.loaded) as a Kernel, its constants bound; kept on the model."""
    def build():
        step = flat_kernel(loaded(Recipe(step_function, (model,))))
        step.inputs[2][...] = constants(model)[constant_pattern(model)]
        return step
    return model._kept("_compiled_step", build)


def step(model: MultibodyModel, state: BodyState, wrenches, joint_efforts, dt: float) -> BodyState:
    """Advance all bodies by dt: wrenches (N, 6) body-frame (F, M) about each origin, efforts (n_coords,)."""
    N, h = model.n_bodies, float(dt)
    wrenches = np.asarray(wrenches, dtype=float).reshape(N, 6)
    joint_efforts = np.asarray(joint_efforts, dtype=float).reshape(-1)
    if not math.isfinite(float(wrenches.sum()) + float(joint_efforts.sum())):  # NaN/inf anywhere (or an overflow)
        refuse_non_finite(model.body_names, state.t, {"wrench": wrenches})
        refuse_non_finite(model.coordinate_names, state.t, {"effort": joint_efforts[:, None]})
    kernel = compiled_step(model)
    x, u, _, h_in = kernel.inputs
    x[:3 * N], x[3 * N:7 * N] = state.r.reshape(-1), state.q.reshape(-1)
    x[7 * N:13 * N], x[13 * N:19 * N] = state.nu.reshape(-1), state.acceleration.reshape(-1)
    x[19 * N:] = state.system if state.system is not None else 0.0  # no cache: recompute
    u[:6 * N], u[6 * N:], h_in[0] = wrenches.reshape(-1), joint_efforts, h
    kernel.evaluate()
    return stepped_state(model, *kernel.outputs, state.t + h, h)


def stepped_state(model: MultibodyModel, x_new, report, t: float, h: float) -> BodyState:
    """The BodyState at t of the compiled step's outputs x+ and report (copies); DivergedError naming the first
    body whose r, q or nu is not finite (the step of size h that ended at t)."""
    N = model.n_bodies
    if not math.isfinite(float(x_new[:13 * N].sum())):  # NaN/inf somewhere, or a sum that overflowed
        finite = (np.isfinite(x_new[:3 * N].reshape(N, 3)).all(axis=1) & np.isfinite(x_new[3 * N:7 * N].reshape(N, 4)).all(axis=1)
                  & np.isfinite(x_new[7 * N:13 * N].reshape(N, 6)).all(axis=1))
        if not finite.all():
            raise DivergedError(model.body_names[int(np.argmin(finite))], t, h)
    iterations, pos_res, vel_res, converged = report.tolist()
    return BodyState(t=t, r=x_new[:3 * N].reshape(N, 3).copy(), q=x_new[3 * N:7 * N].reshape(N, 4).copy(),
                     nu=x_new[7 * N:13 * N].reshape(N, 6).copy(), acceleration=x_new[13 * N:19 * N].reshape(N, 6).copy(),
                     iterations=int(iterations), position_residual=pos_res, velocity_residual=vel_res,
                     converged=bool(converged), system=x_new[19 * N:].copy())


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
