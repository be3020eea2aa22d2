"""The low-level controller's optimization with bounds on u (Todorov, Li & Pan 2005,
section 3.1, eq. 7 with inequality constraints): the strictly convex QP

    minimize 1/2 u^T W u + d^T u   s.t.   X u = c,   lower <= u <= upper,

W (n, n) symmetric positive definite, X (m, n), c (m,), d (n,), lower/upper (n,) with
-inf/+inf entries allowed (muscle activations 0 <= u <= 1, torque limits).

Algorithm: the dual active-set method of Goldfarb & Idnani ("A numerically stable dual
method for solving strictly convex quadratic programs", Math. Programming 27, 1983),
restricted to bound constraints; Nocedal & Wright (Numerical Optimization, 2nd ed.,
2006), Algorithm 16.3, is its primal counterpart, which would need a phase-1 point.
The equality X u = c holds exactly at every iterate: each step
solves the KKT system of the current face,

    [[W_ff, -X_f^T], [X_f, 0]] [u_f; y] = [-d_f - W_fB u_B; c - X_B u_B],

with the fixed variables (active bounds) eliminated by masking: shapes stay static,
fixed variables get identity rows. The method starts from a dual feasible point (the
minimizer on a face whose bound multipliers have the right sign: the equality-
constrained minimizer when cold, the face of a given active set when warm), then
repeatedly picks the most violated bound and raises its multiplier, adding it to the
active set (full step) or dropping an active bound whose multiplier reaches zero
(partial step). Its dual objective increases strictly, so it needs no phase-1 feasible
point, and a bound that cannot be added (its normal depends on the active ones) with
no multiplier to drop proves the problem infeasible (e.g. X = [1, 1], c = 5 with
0 <= u <= 1), which is reported as `INFEASIBLE` rather than returned as a solution.

Warm start: the optimal active set of the previous time step (`at_lower`, `at_upper`
of the previous `QPSolution`) is the seed's "we can use the current solution to
initialize the search for the next solution": when it is still optimal the solver
does one face solve and the optimality check (`iterations == 1`). Active bounds of a
warm set whose multipliers have the wrong sign are dropped first (one face solve
each round); a warm set that makes X_f rank deficient falls back to a cold start.

Why it is written here: qpax (a JAX interior-point QP) is jittable but cannot start
from the previous step's active set, and proxsuite (ProxQP, C++) can warm start but
cannot be jitted or vmapped; proxsuite is the reference of the tests.

Requirements: the nonzero rows of X have full row rank (rows that are exactly zero
with c = 0 are allowed: they get y = 0; a zero row with c != 0 is reported as not
converged). The function is pure, jittable and vmappable; `max_iterations` is static.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.scipy.linalg import cho_factor, cho_solve

from ..._validate import check_finite, check_shape, check_symmetric_positive_definite, is_concrete

#: `QPSolution.status` codes.
SUCCESS = 0
MAX_ITERATIONS = 1
INFEASIBLE = 2
#: The final point fails the feasibility/optimality check (e.g. X rank deficient).
INACCURATE = 3

#: A free variable is taken as violating a bound beyond this relative tolerance.
VIOLATION_RTOL = 1e-11
#: A bound multiplier of a warm active set below -this (relative) is dropped.
DUAL_RTOL = 1e-11
#: A bound normal is dependent on the active ones when its projected inverse Hessian
#: entry is below this fraction of (W^-1)_ii (Goldfarb-Idnani's test z = 0).
DEPENDENCE_RTOL = 1e-10
#: A warm face is rank deficient when sigma_min(X_f) < this * sigma_max(X).
RANK_RTOL = 1e-10
#: `converged` requires the residuals of the KKT conditions below this (relative).
CHECK_RTOL = 1e-8


class QPSolution(eqx.Module):
    """The solution of `box_qp_with_equality`.

    The multipliers satisfy the stationarity W u + d - X^T y - z = 0 with y (m,) those
    of X u = c and z (n,) those of the bounds: z_i >= 0 where u_i is at its lower bound,
    z_i <= 0 at its upper bound, z_i = 0 elsewhere (z is the force the bounds exert).
    `at_lower`, `at_upper` (n,) are the active set, to be passed to the next solve.
    `iterations` counts face solves; `converged` is `status == SUCCESS`.
    """

    u: Array
    y: Array
    z: Array
    at_lower: Array
    at_upper: Array
    iterations: Array
    converged: Array
    status: Array


class _Problem(eqx.Module):
    W: Array
    d: Array
    X: Array
    c: Array
    lower: Array
    upper: Array
    w_inv_diag: Array
    zero_rows: Array


class _Face(eqx.Module):
    """An iterate: u, y, the multiplier magnitudes lam >= 0 of the active bounds."""

    u: Array
    y: Array
    lam: Array
    at_lower: Array
    at_upper: Array


class _Search(eqx.Module):
    face: _Face
    adding: Array  # index of the bound being added, -1 when none
    adding_upper: Array
    lam_adding: Array
    iterations: Array
    done: Array
    status: Array


def _kkt_solve(problem: _Problem, free: Array, rhs_u: Array, rhs_y: Array):
    """Solve the masked face KKT system: [[W_ff, -X_f^T], [X_f, I_zero]] [a; y] = rhs."""
    n = problem.W.shape[0]
    f = free.astype(problem.W.dtype)
    k_uu = problem.W * f[:, None] * f[None, :] + jnp.diag(1.0 - f)
    k_uy = -problem.X.T * f[:, None]
    k_yu = problem.X * f[None, :]
    k_yy = jnp.diag(problem.zero_rows.astype(problem.W.dtype))
    kkt = jnp.block([[k_uu, k_uy], [k_yu, k_yy]])
    sol = jnp.linalg.solve(kkt, jnp.concatenate([rhs_u * f, rhs_y]))
    return sol[:n] * f, sol[n:]


def _bound_values(problem: _Problem, at_lower: Array, at_upper: Array) -> Array:
    """u_B: the bound values of the fixed variables, 0 on the free ones."""
    return jnp.where(at_lower, problem.lower, jnp.where(at_upper, problem.upper, 0.0))


def _bound_force(problem: _Problem, u: Array, y: Array) -> Array:
    """W u + d - X^T y: the force the bounds must supply (z of `QPSolution`)."""
    return problem.W @ u + problem.d - problem.X.T @ y


def _face_minimizer(problem: _Problem, at_lower: Array, at_upper: Array):
    """The minimizer (u, y) on the face where the active bounds hold with equality."""
    free = ~(at_lower | at_upper)
    u_fixed = _bound_values(problem, at_lower, at_upper)
    rhs_y = jnp.where(problem.zero_rows, 0.0, problem.c - problem.X @ u_fixed)
    a, y = _kkt_solve(problem, free, -problem.d - problem.W @ u_fixed, rhs_y)
    return u_fixed + a, y


def _magnitudes(force: Array, at_lower: Array, at_upper: Array) -> Array:
    """Multiplier magnitudes of the active bounds (>= 0 when dual feasible)."""
    return jnp.where(at_lower, force, jnp.where(at_upper, -force, 0.0))


def _full_row_rank_on_face(problem: _Problem, free: Array) -> Array:
    """sigma_min(X_f) >= RANK_RTOL sigma_max(X), the zero rows of X left out."""
    m = problem.X.shape[0]
    x_f = jnp.concatenate([problem.X * free[None, :], jnp.diag(problem.zero_rows * 1.0)], 1)
    sigma = jnp.linalg.svd(x_f, compute_uv=False)
    scale = jnp.maximum(jnp.max(jnp.abs(problem.X)), 1.0) * jnp.sqrt(1.0 * m)
    return sigma[-1] >= RANK_RTOL * scale


def _dual_feasible_start(problem, at_lower, at_upper, max_iterations) -> tuple[_Face, Array]:
    """The face of the warm active set, after dropping its bounds whose multipliers have
    the wrong sign (a cold start when the set is empty or makes X_f rank deficient)."""

    def solve(state):
        at_lower, at_upper, _, _, iterations = state
        valid = _full_row_rank_on_face(problem, ~(at_lower | at_upper))
        at_lower, at_upper = at_lower & valid, at_upper & valid
        u, y = _face_minimizer(problem, at_lower, at_upper)
        force = _bound_force(problem, u, y)
        lam = _magnitudes(force, at_lower, at_upper)
        scale = 1.0 + jnp.max(jnp.abs(problem.W @ u)) + jnp.max(jnp.abs(problem.d))
        wrong_sign = (at_lower | at_upper) & (lam < -DUAL_RTOL * scale)
        face = _Face(u, y, jnp.maximum(lam, 0.0), at_lower, at_upper)
        return (
            at_lower & ~wrong_sign,
            at_upper & ~wrong_sign,
            face,
            ~jnp.any(wrong_sign),
            iterations + 1,
        )

    def unfinished(state):
        return ~state[3] & (state[4] < max_iterations)

    n = problem.W.shape[0]
    empty = _Face(jnp.zeros(n), jnp.zeros(problem.X.shape[0]), jnp.zeros(n), at_lower, at_upper)
    init = (at_lower, at_upper, empty, jnp.array(False), jnp.array(0))
    *_, face, _, iterations = jax.lax.while_loop(unfinished, solve, init)
    return face, iterations


def _most_violated(problem: _Problem, face: _Face):
    """(index, at upper?, violation) of the free variable farthest outside its bounds."""
    free = ~(face.at_lower | face.at_upper)
    below = jnp.where(free, problem.lower - face.u, -jnp.inf)
    above = jnp.where(free, face.u - problem.upper, -jnp.inf)
    violation = jnp.maximum(below, above)
    i = jnp.argmax(violation)
    return i, above[i] > below[i], violation[i]


def _dual_step(problem: _Problem, search: _Search) -> _Search:
    """One Goldfarb-Idnani step: choose a violated bound p if none is being added, raise
    its multiplier until p holds (full step: p joins the active set) or an active
    multiplier reaches zero (partial step: that bound leaves)."""
    face = search.face
    n = problem.W.shape[0]
    new_p, new_upper, violation = _most_violated(problem, face)
    choosing = search.adding < 0
    scale = 1.0 + jnp.max(jnp.where(jnp.isfinite(face.u), jnp.abs(face.u), 0.0))
    optimal = choosing & ~(violation > VIOLATION_RTOL * scale)
    p = jnp.where(choosing, new_p, search.adding)
    upper = jnp.where(choosing, new_upper, search.adding_upper)
    lam_p = jnp.where(choosing, 0.0, search.lam_adding)

    # Primal direction dz and dual direction -r per unit increase of the multiplier of
    # p, whose normal is +e_p (lower bound) or -e_p (upper bound).
    active = face.at_lower | face.at_upper
    sign = jnp.where(upper, -1.0, 1.0)
    normal = sign * jax.nn.one_hot(p, n, dtype=face.u.dtype)
    dz, dy = _kkt_solve(problem, ~active, normal, jnp.zeros_like(face.y))
    r = -_magnitudes(problem.W @ dz - problem.X.T @ dy, face.at_lower, face.at_upper)
    curvature = sign * dz[p]  # n_p^T dz = dz^T W dz >= 0
    dependent = curvature <= DEPENDENCE_RTOL * problem.w_inv_diag[p]

    ratios = jnp.where(active & (r > 0), face.lam / jnp.where(r > 0, r, 1.0), jnp.inf)
    blocking = jnp.argmin(ratios)
    t_partial = ratios[blocking]
    slack = jnp.where(upper, problem.upper[p] - face.u[p], face.u[p] - problem.lower[p])
    t_full = jnp.where(dependent, jnp.inf, -slack / jnp.where(dependent, 1.0, curvature))
    full = t_full <= t_partial
    t = jnp.minimum(t_full, t_partial)
    infeasible = ~optimal & jnp.isinf(t)
    t = jnp.where(jnp.isfinite(t), t, 0.0)

    u = face.u + t * jnp.where(dependent, 0.0, dz)
    lam = jnp.where(active, face.lam - t * r, 0.0)
    at_lower, at_upper = face.at_lower, face.at_upper
    is_p = jnp.arange(n) == p
    is_blocking = jnp.arange(n) == blocking
    add, drop = is_p & full, is_blocking & ~full
    u = jnp.where(add, jnp.where(upper, problem.upper, problem.lower), u)
    lam = jnp.where(add, lam_p + t, jnp.where(drop, 0.0, lam))
    at_lower = (at_lower | (add & ~upper)) & ~drop
    at_upper = (at_upper | (add & upper)) & ~drop
    stepped = _Search(
        face=_Face(u, face.y + t * dy, lam, at_lower, at_upper),
        adding=jnp.where(full, -1, p),
        adding_upper=upper,
        lam_adding=jnp.where(full, 0.0, lam_p + t),
        iterations=search.iterations + 1,
        done=infeasible,
        status=jnp.where(infeasible, INFEASIBLE, MAX_ITERATIONS),
    )
    finished = eqx.tree_at(lambda s: (s.done, s.status), search, (jnp.array(True), SUCCESS))
    return jax.tree.map(lambda a, b: jnp.where(optimal, a, b), finished, stepped)


def _kkt_satisfied(problem: _Problem, u, y, z, at_lower, at_upper) -> Array:
    """The KKT conditions hold to CHECK_RTOL (relative to the sizes of the terms)."""
    finite = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(y)) & jnp.all(jnp.isfinite(z))
    size_u = jnp.max(jnp.abs(u))
    eq_scale = 1.0 + jnp.max(jnp.abs(problem.c)) + jnp.max(jnp.abs(problem.X)) * size_u
    equality = jnp.max(jnp.abs(problem.X @ u - problem.c)) <= CHECK_RTOL * eq_scale
    bounds = jnp.all(u >= problem.lower - CHECK_RTOL * (1.0 + size_u)) & jnp.all(
        u <= problem.upper + CHECK_RTOL * (1.0 + size_u)
    )
    dual_scale = 1.0 + jnp.max(jnp.abs(problem.W @ u)) + jnp.max(jnp.abs(problem.d))
    signs = jnp.all(_magnitudes(z, at_lower, at_upper) >= -CHECK_RTOL * dual_scale)
    return finite & equality & bounds & signs


def _validate(W, d, X, c, lower, upper, at_lower, at_upper) -> None:
    check_shape("W", W, (None, None))
    n = np.shape(W)[0]
    check_shape("W", W, (n, n))
    check_shape("X", X, (None, n))
    m = np.shape(X)[0]
    if m > n:
        raise ValueError(f"X must have at most n = {n} rows (full row rank), got {m}")
    check_shape("d", d, (n,))
    check_shape("c", c, (m,))
    check_shape("lower", lower, (n,))
    check_shape("upper", upper, (n,))
    for name, value in (("at_lower", at_lower), ("at_upper", at_upper)):
        if value is not None:
            check_shape(name, value, (n,))
    for name, value in (("W", W), ("d", d), ("X", X), ("c", c)):
        check_finite(name, value)
    check_symmetric_positive_definite("W", W)
    if is_concrete(lower, upper):
        lo, up = np.asarray(lower, float), np.asarray(upper, float)
        bad = np.flatnonzero(~(lo <= up))
        if bad.size:
            raise ValueError(
                f"the bounds must satisfy lower <= upper (no NaN); components {bad.tolist()} "
                f"have lower {lo[bad].tolist()}, upper {up[bad].tolist()}"
            )
    if at_lower is not None and at_upper is not None and is_concrete(at_lower, at_upper):
        both = np.flatnonzero(np.asarray(at_lower, bool) & np.asarray(at_upper, bool))
        if both.size:
            raise ValueError(
                f"a component cannot be active at both bounds; at_lower and at_upper are "
                f"both set for components {both.tolist()}"
            )


def box_qp_with_equality(
    W, d, X, c, lower, upper, *, at_lower=None, at_upper=None, max_iterations: int | None = None
) -> QPSolution:
    """Solve min 1/2 u^T W u + d^T u s.t. X u = c, lower <= u <= upper (Todorov, Li &
    Pan 2005, eq. 7 with bounds on u) by the Goldfarb-Idnani dual active-set method.

    Parameters
    ----------
    W : (n, n) symmetric positive definite. d : (n,).
    X : (m, n), m <= n, its nonzero rows of full row rank. c : (m,).
    lower, upper : (n,), lower <= upper, -inf/+inf allowed.
    at_lower, at_upper : (n,) bool, optional
        A warm active set (the previous solution's `at_lower`, `at_upper`); components
        with an infinite bound there are ignored. Default: cold start (none active).
    max_iterations : int, optional
        The static limit on face solves, default 3 n + 10.

    Returns
    -------
    QPSolution, with `converged` False and `status` INFEASIBLE when the bounds cannot
    meet X u = c, MAX_ITERATIONS when the limit is hit, INACCURATE when the final point
    fails the KKT check (residuals above CHECK_RTOL, e.g. X rank deficient).

    Raises
    ------
    ValueError
        For concrete inputs of wrong shapes, non-finite W, d, X, c, lower > upper, W not
        symmetric positive definite, or a component set in both at_lower and at_upper.
    """
    _validate(W, d, X, c, lower, upper, at_lower, at_upper)
    W, d, X, c, lower, upper = (jnp.asarray(a, jnp.float64) for a in (W, d, X, c, lower, upper))
    n = W.shape[0]
    max_iterations = 3 * n + 10 if max_iterations is None else int(max_iterations)
    w_inv_diag = jnp.diag(cho_solve(cho_factor(W, lower=True), jnp.eye(n)))
    problem = _Problem(W, d, X, c, lower, upper, w_inv_diag, jnp.all(X == 0.0, axis=1))

    at_lower = jnp.zeros(n, bool) if at_lower is None else jnp.asarray(at_lower, bool)
    at_upper = jnp.zeros(n, bool) if at_upper is None else jnp.asarray(at_upper, bool)
    at_lower = at_lower & jnp.isfinite(lower)
    at_upper = at_upper & jnp.isfinite(upper) & ~at_lower
    face, iterations = _dual_feasible_start(problem, at_lower, at_upper, max_iterations)

    search = _Search(
        face=face,
        adding=jnp.array(-1),
        adding_upper=jnp.array(False),
        lam_adding=jnp.array(0.0),
        iterations=iterations,
        done=jnp.array(False),
        status=jnp.array(MAX_ITERATIONS),
    )
    search = jax.lax.while_loop(
        lambda s: ~s.done & (s.iterations < max_iterations),
        lambda s: _dual_step(problem, s),
        search,
    )

    # The iterates are updated incrementally: re-solve the final face for accuracy.
    at_lower, at_upper = search.face.at_lower, search.face.at_upper
    u, y = _face_minimizer(problem, at_lower, at_upper)
    z = jnp.where(at_lower | at_upper, _bound_force(problem, u, y), 0.0)
    # The KKT conditions certify optimality, also of a point reached on the last step.
    optimal = _kkt_satisfied(problem, u, y, z, at_lower, at_upper)
    failed = jnp.where(search.status == SUCCESS, INACCURATE, search.status)
    status = jnp.where(optimal, SUCCESS, failed)
    return QPSolution(
        u=u,
        y=y,
        z=z,
        at_lower=at_lower,
        at_upper=at_upper,
        iterations=search.iterations,
        converged=status == SUCCESS,
        status=status,
    )
