"""The low level's optimization problems (Todorov, Li & Pan 2005, section 3.1): the
least-cost control u with X u = c, X = H B (nc, nu), c the commanded change of y.

- eqs. (9)-(10): min 1/2 u^T W u s.t. X u = c is u = X_W^+ c, X_W^+ = W^-1 X^T
  (X W^-1 X^T)^-1, computed by two Cholesky solves, not by forming inverses;
- eq. (13): with a linear term u^T d (the potential of eq. 12), the stacked square
  system [X; N^T W] u = [c; -N^T d], N an orthonormal basis of the null space of X,
  solved by one LU solve, as the seed recommends over the explicit pseudo-inverses
  (`potential_control`, X of full row rank); `least_cost_control` solves (9) and (13)
  from the range-space optimality conditions, for a rank-deficient X as well;
- eq. (15): the unconstrained mixed cost lambda_1 |c - X u|^2 + lambda_2 c(u) + r(u)
  for a rank-deficient X or a command the bounds cannot meet, with c(u) the squared
  distance to the box [u_min, u_max] (0 inside it); `mixed_cost_qp` keeps the box
  as a constraint instead (a box QP, the QP of section 3.1 with the equality
  absorbed), which never leaves it and is defined for every command.

All are pure, jittable and vmappable. X must have full row rank for (10) and
`potential_control`; `least_cost_control` also takes a rank-deficient X with c in its
range.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optimistix as optx
from jax import Array

from ..._linalg import cholesky_lower, cholesky_solve, lu_solve, semidefinite_solve, spd_solve
from ..optimal.box_qp import _masked_hessian, free_solve
from ..optimal.box_qp import box_qp as _box_qp

#: Newton's stopping tolerances for the mixed cost with bounds (its gradient is piecewise
#: linear, so Newton ends exactly once the set of violated bounds is found).
MIXED_RTOL = 1e-12
MIXED_ATOL = 1e-12
#: Newton steps allowed for it (one per change of the violated set, in practice few).
MIXED_MAX_STEPS = 64


def _weighted_rows(X: Array, W: Array) -> tuple[Array, Array]:
    """(W^-1 X^T (nu, nc), the Gram matrix X W^-1 X^T (nc, nc))."""
    w_inv_xt = spd_solve(W, X.T)
    return w_inv_xt, X @ w_inv_xt


def weighted_pseudo_inverse(X, W) -> Array:
    """X_W^+ = W^-1 X^T (X W^-1 X^T)^-1 (eq. 10), (nu, nc), for X (nc, nu) of full row
    rank and W (nu, nu) symmetric positive definite; W = I gives Moore-Penrose."""
    X, W = jnp.asarray(X, jnp.float64), jnp.asarray(W, jnp.float64)
    w_inv_xt, gram = _weighted_rows(X, W)
    return spd_solve(gram, w_inv_xt.T).T


def least_cost_control(X, W, c, d=None) -> Array:
    """The minimizer u (nu,) of 1/2 u^T W u + u^T d s.t. X u = c: eq. (9) (d = 0, u =
    X_W^+ c) and eq. (13), by the range-space form of the optimality conditions
    W u + d = X^T y, X u = c:

        (X W^-1 X^T) y = c + X W^-1 d,    u = W^-1 (X^T y - d).

    The Gram solve drops the Gram matrix's pivots at round-off level
    (`reachkit._linalg.semidefinite_solve`, pure JAX: no LAPACK call per state under
    vmap), so a rank-deficient X whose c lies in its range gives the least-cost exact
    solution too: the rows of y = [p; p'] that hold
    identically (p' = J qd, the first row of eq. 52) are such rows, for which eq.
    (13)'s stacked system (`potential_control`) is not square. d (nu,), default 0."""
    X, W, c = (jnp.asarray(a, jnp.float64) for a in (X, W, c))
    factor = cholesky_lower(W)
    w_inv_xt = cholesky_solve(factor, X.T)
    gram = X @ w_inv_xt
    if d is None:
        return w_inv_xt @ semidefinite_solve(gram, c)
    w_inv_d = cholesky_solve(factor, jnp.asarray(d, jnp.float64))
    return w_inv_xt @ semidefinite_solve(gram, c + X @ w_inv_d) - w_inv_d


def null_space_basis(X) -> Array:
    """An orthonormal basis N (nu, nu - nc) of the null space of X (nc, nu) of full row
    rank: the last columns of the complete QR factorization of X^T."""
    X = jnp.asarray(X, jnp.float64)
    q, _ = jnp.linalg.qr(X.T, mode="complete")
    return q[:, X.shape[0] :]


def potential_control(X, W, c, d) -> Array:
    """The minimizer u (nu,) of 1/2 u^T W u + u^T d s.t. X u = c (eq. 13), from the
    stacked system [X; N^T W] u = [c; -N^T d], N = `null_space_basis(X)`: the
    constraint, and the optimality of the cost along the null space. X (nc, nu) of
    full row rank (else the square system is singular: inf or NaN). The square solve
    is the pure-JAX pivoted LU (`reachkit._linalg.lu_solve`); N's QR is LAPACK's."""
    X, W, c, d = (jnp.asarray(a, jnp.float64) for a in (X, W, c, d))
    N = null_space_basis(X)
    stacked = jnp.concatenate([X, N.T @ W])
    return lu_solve(stacked, jnp.concatenate([c, -N.T @ d]))


def box_distance(u, lower, upper) -> Array:
    """c(u) of eq. (15) for the box lower <= u <= upper: |u - clip(u)|^2, 0 inside."""
    return jnp.sum((u - jnp.clip(u, lower, upper)) ** 2)


def mixed_cost(u, X, c, R, d, weights, lower, upper) -> Array:
    """Eq. (15) with r(u) = 1/2 u^T R u + u^T d: lambda_1 |c - X u|^2 + lambda_2 c(u) +
    r(u), weights = (lambda_1, lambda_2), c(u) = `box_distance`."""
    residual = c - X @ u
    lam1, lam2 = weights
    penalty = lam2 * box_distance(u, lower, upper)
    return lam1 * residual @ residual + penalty + 0.5 * u @ R @ u + u @ d


def mixed_cost_control(X, c, R, weights, d=None, lower=None, upper=None) -> Array:
    """The minimizer u (nu,) of eq. (15) (`mixed_cost`) for any X (nc, nu), rank-
    deficient included: without bounds (lower, upper None) the normal equations
    (2 lambda_1 X^T X + R) u = 2 lambda_1 X^T c - d (R positive definite); with them,
    Newton's method (`optimistix.Newton`) on the piecewise linear gradient, from the
    unbounded minimizer. weights = (lambda_1 > 0, lambda_2 >= 0); d (nu,) the linear
    term of eq. (12) (default 0)."""
    X, c, R = (jnp.asarray(a, jnp.float64) for a in (X, c, R))
    d = jnp.zeros(X.shape[1]) if d is None else jnp.asarray(d, jnp.float64)
    lam1 = weights[0]
    normal = 2 * lam1 * X.T @ X + R
    unbounded = spd_solve(normal, 2 * lam1 * X.T @ c - d)
    if lower is None and upper is None:
        return unbounded
    lower = jnp.full(X.shape[1], -jnp.inf) if lower is None else jnp.asarray(lower, jnp.float64)
    upper = jnp.full(X.shape[1], jnp.inf) if upper is None else jnp.asarray(upper, jnp.float64)
    gradient = jax.grad(mixed_cost)

    def stationarity(u, _):
        return gradient(u, X, c, R, d, weights, lower, upper)

    solver = optx.Newton(rtol=MIXED_RTOL, atol=MIXED_ATOL)
    solution = optx.root_find(
        stationarity, solver, unbounded, max_steps=MIXED_MAX_STEPS, throw=False
    )
    return solution.value


def mixed_cost_qp(X, c, R, weight, d=None, lower=None, upper=None, warm=None):
    """The minimizer u (nu,) of eq. (15) with the bounds as constraints:

        minimize (c - X u)^T Lambda (c - X u) + 1/2 u^T R u + d^T u   s.t.  lower <= u <= upper,

    Lambda = diag(weight), a box QP with Hessian R + 2 X^T Lambda X and linear term
    d - 2 X^T Lambda c,
    solved by projected Newton (`reachkit.control.optimal.box_qp`) from `warm` (the
    last step's u; default 0). Where the bounds can meet X u = c it is eq. (7)'s QP to
    O(|R| / (lambda_1 |X|^2)); where they cannot, the command's best approximation in
    the box. weight: lambda_1 > 0, one for every row of X or (nc,) one per row (>= 0: a
    row of weight 0 is dropped); X (nc, nu) of any rank; lower, upper (nu,) with
    -inf, +inf allowed (default unbounded). Returns (u, free), free (nu,) the controls
    not clamped at a bound. u is re-solved on the final free set, so that its
    derivatives are those of the face's linear system (exact for a fixed active set).
    """
    X, c, R = (jnp.asarray(a, jnp.float64) for a in (X, c, R))
    n = X.shape[1]
    d = jnp.zeros(n) if d is None else jnp.asarray(d, jnp.float64)
    lower = jnp.full(n, -jnp.inf) if lower is None else jnp.asarray(lower, jnp.float64)
    upper = jnp.full(n, jnp.inf) if upper is None else jnp.asarray(upper, jnp.float64)
    weighted = jnp.broadcast_to(jnp.asarray(weight, jnp.float64), c.shape)[:, None] * X
    hessian = R + 2 * X.T @ weighted
    linear = d - 2 * weighted.T @ c
    # The active set only: derivatives come from the face's solve below, not through the
    # solver's iterations.
    stop = jax.lax.stop_gradient
    warm = None if warm is None else stop(warm)
    solution = _box_qp(stop(hessian), stop(linear), lower, upper, warm)
    free = solution.free
    clamped = jnp.where(free, 0.0, solution.x)
    chol = cholesky_lower(_masked_hessian(hessian, free))
    u = -free_solve(chol, free, linear + hessian @ clamped)
    return jnp.where(free, u, clamped), free
