"""Box-constrained quadratic programs by projected Newton (Bertsekas 1982; Tassa et al.
2014, Algorithm 3), the per-knot problem of the control-limited iLQG backward pass.

    minimize 1/2 x^T H x + g^T x  subject to  lower <= x <= upper,   H = H^T > 0.

At each iteration the variables at a bound whose gradient points outward are clamped;
a Newton step is taken on the free ones (H_ff dx_f = -grad_f, dx_c = 0) and projected
onto the box by a backtracking (Armijo) line search along the projected arc. The free
set at the solution and the Cholesky factor of H_ff are what the iLQG gains need.

Written here rather than taken from a package: the problems are tiny (nu <= ~10) and
solved once per knot inside a `lax.scan` of a jitted, vmapped iLQG, so the solver must
be a bounded `lax.while_loop` of fixed-shape operations (its Cholesky factorizations
unrolled, `reachkit._linalg.cholesky_lower`); the general QP solvers at hand
(qpax, optimistix, jaxopt) solve general or unbounded problems with interior-point or
first-order iterations, and none returns the active set that defines the gains.

References
----------
Bertsekas, D. P. (1982). Projected Newton methods for optimization problems with simple
    constraints. SIAM J. Control Optim. 20(2), 221-246.
Tassa, Y., Mansard, N. & Todorov, E. (2014). Control-limited differential dynamic
    programming. ICRA, Algorithm 3 (and its boxQP.m).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._linalg import cholesky_lower, cholesky_solve
from ..._validate import check_finite, check_shape, is_concrete

# status codes of BoxQPSolution.status
CONVERGED = 0  # free gradient below tolerance, or every variable clamped
MAX_ITERATIONS = 1
NOT_POSITIVE_DEFINITE = 2  # H restricted to the free set has no Cholesky factor
NO_DESCENT = 3  # the projected line search found no decrease (at round-off level)


class BoxQPSolution(eqx.Module):
    """x (n,) the minimizer; free (n,) bool, False where x is clamped at a bound with the
    gradient pointing outward; chol (n, n) the lower Cholesky factor of H masked to the
    free set (rows and columns of clamped variables replaced by the identity), so that
    `free_solve(chol, free, b)` applies H_ff^{-1}; iterations; status (see module)."""

    x: Array
    free: Array
    chol: Array
    iterations: Array
    status: Array


def _masked_hessian(H: Array, free: Array) -> Array:
    """H with the rows and columns of the clamped variables replaced by the identity."""
    both = free[:, None] & free[None, :]
    return jnp.where(both, H, jnp.eye(H.shape[0], dtype=H.dtype))


def free_solve(chol: Array, free: Array, b: Array) -> Array:
    """H_ff^{-1} b_f on the free rows and 0 on the clamped ones; b (n,) or (n, m)."""
    mask = free if b.ndim == 1 else free[:, None]
    return jnp.where(mask, cholesky_solve(chol, jnp.where(mask, b, 0.0)), 0.0)


def _clamped(x, grad, lower, upper):
    return ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))


def _change(H, grad, step):
    """f(x + step) - f(x) = grad(x) . step + 1/2 step^T H step, exactly for the quadratic:
    the difference of two values of f would lose a small decrease to the round-off of a
    large f (a free gradient above the tolerance whose Newton step gains less than
    eps |f| would fail every line search)."""
    return grad @ step + 0.5 * step @ H @ step


def box_qp(
    H: Array,
    g: Array,
    lower: Array,
    upper: Array,
    x0: Array | None = None,
    *,
    max_iterations: int = 100,
    tolerance: float = 1e-13,
    armijo: float = 0.1,
    step_factor: float = 0.6,
    min_step: float = 1e-22,
) -> BoxQPSolution:
    """Minimize 1/2 x^T H x + g^T x over lower <= x <= upper by projected Newton.

    Parameters
    ----------
    H : (n, n) symmetric positive definite (on the free set at least).
    g : (n,) linear term. lower, upper : (n,) bounds, lower <= upper (+-inf allowed).
    x0 : (n,) warm start, projected onto the box (default 0 projected).
    max_iterations : bound of the Newton iterations (static).
    tolerance : stop when |grad_f|_inf <= tolerance (1 + |g|_inf + |H|_inf |x|_inf), the
        round-off level of the gradient g + H x, or when every variable is clamped.
    armijo, step_factor, min_step : the projected line search accepts step a when
        f(x(a)) - f(x) <= armijo grad^T (x(a) - x), x(a) = clip(x + a dx); a shrinks by
        step_factor down to min_step.

    Pure, jittable and vmappable; numerical failure is reported in `status`. Raises
    ValueError for wrong shapes or, on concrete inputs, non-finite H, g or x0.
    """
    check_shape("g", g, (None,))
    n = g.shape[0]
    for name, value, shape in (("H", H, (n, n)), ("lower", lower, (n,)), ("upper", upper, (n,))):
        check_shape(name, value, shape)
    check_finite("H", H)
    check_finite("g", g)
    if is_concrete(lower, upper) and np.any(np.asarray(lower) > np.asarray(upper)):
        raise ValueError(f"lower must be <= upper, got lower {lower} and upper {upper}")
    x = jnp.clip(jnp.zeros(n) if x0 is None else x0, lower, upper)

    def factor(x):
        grad = g + H @ x
        free = ~_clamped(x, grad, lower, upper)
        chol = cholesky_lower(_masked_hessian(H, free))
        return grad, free, chol

    def cond(carry):
        return carry[-1] < 0

    def body(carry):
        x, _, _, it, _ = carry
        grad, free, chol = factor(x)
        size = 1.0 + jnp.max(jnp.abs(g)) + jnp.max(jnp.abs(H)) * jnp.max(jnp.abs(x))
        small = jnp.max(jnp.where(free, jnp.abs(grad), 0.0)) <= tolerance * size
        dx = -free_solve(chol, free, grad)

        def search(s):
            step, _ = s
            trial = jnp.clip(x + step * dx, lower, upper)
            accepted = _change(H, grad, trial - x) <= armijo * grad @ (trial - x)
            return step * step_factor, accepted

        step, _ = jax.lax.while_loop(
            lambda s: (~s[1]) & (s[0] >= min_step), search, (jnp.asarray(1.0), False)
        )
        step = step / step_factor  # the accepted step (or the last one tried)
        trial = jnp.clip(x + step * dx, lower, upper)
        decreased = _change(H, grad, trial - x) <= 0
        status = jnp.select(
            [
                ~jnp.all(jnp.isfinite(chol)),
                small | ~jnp.any(free),
                ~decreased,
                it + 1 >= max_iterations,
            ],
            [NOT_POSITIVE_DEFINITE, CONVERGED, NO_DESCENT, MAX_ITERATIONS],
            -1,
        )
        x = jnp.where((status == -1) | (status == MAX_ITERATIONS), trial, x)
        return x, free, chol, it + 1, status

    grad, free, chol = factor(x)
    x, _, _, iterations, status = jax.lax.while_loop(
        cond, body, (x, free, chol, jnp.asarray(0), jnp.asarray(-1))
    )
    _, free, chol = factor(x)
    status = jnp.where(jnp.all(jnp.isfinite(chol)), status, NOT_POSITIVE_DEFINITE)
    return BoxQPSolution(x, free, chol, iterations, status)
