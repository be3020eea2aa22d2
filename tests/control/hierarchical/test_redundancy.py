"""The low level's optimization problems (Todorov-Li-Pan eqs. 9-15): the constraint
and the optimality conditions of each solution on random problems, the closed forms
(Moore-Penrose, eq. 13's second form), and the mixed cost's limits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit.control.hierarchical import (
    least_cost_control,
    mixed_cost_control,
    null_space_basis,
    potential_control,
    weighted_pseudo_inverse,
)
from reachkit.control.hierarchical.redundancy import mixed_cost

EPS = np.finfo(float).eps


def problem(seed: int, nc: int, nu: int):
    """X (nc, nu) of full row rank, W SPD, c, d."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(nc, nu))
    factor = rng.normal(size=(nu, nu))
    W = factor @ factor.T + np.eye(nu)
    return X, W, rng.normal(size=nc), rng.normal(size=nu)


def bound(X, W, *values) -> float:
    """Round-off allowance of a solve: cond(X W^-1 X^T) cond(W) eps times the scale."""
    gram = X @ np.linalg.solve(W, X.T)
    scale = max(max(np.abs(v).max() for v in values), 1.0)
    return 1e3 * EPS * np.linalg.cond(gram) * np.linalg.cond(W) * scale


shapes = st.tuples(st.integers(0, 10_000), st.integers(1, 4), st.integers(0, 4))


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(shapes)
def test_least_cost_control_is_the_constrained_minimizer(args):
    """Eq. (9): X u = c, and W u lies in the row space of X (N^T W u = 0), the KKT
    conditions of the convex problem."""
    seed, nc, extra = args
    X, W, c, _ = problem(seed, nc, nc + extra)
    u = np.asarray(least_cost_control(X, W, c))
    tol = bound(X, W, u, c)
    np.testing.assert_allclose(X @ u, c, rtol=0, atol=tol * np.abs(X).max())
    N = np.asarray(null_space_basis(X))
    assert N.shape == (nc + extra, extra)
    np.testing.assert_allclose(N.T @ N, np.eye(extra), rtol=0, atol=64 * EPS)
    np.testing.assert_allclose(X @ N, 0, rtol=0, atol=64 * EPS * np.abs(X).max())
    np.testing.assert_allclose(N.T @ W @ u, 0, rtol=0, atol=tol * np.abs(W).max())
    # and the explicit pseudo-inverse (eq. 10) maps c to the same u
    P = np.asarray(weighted_pseudo_inverse(X, W))
    np.testing.assert_allclose(P @ c, u, rtol=0, atol=tol)
    np.testing.assert_allclose(X @ P, np.eye(nc), rtol=0, atol=tol * np.abs(X).max())


def test_identity_weight_gives_moore_penrose():
    X, _, c, _ = problem(4, 2, 5)
    pinv = np.linalg.pinv(X)
    np.testing.assert_allclose(weighted_pseudo_inverse(X, np.eye(5)), pinv, atol=1e-13)
    np.testing.assert_allclose(least_cost_control(X, np.eye(5), c), pinv @ c, atol=1e-13)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(shapes)
def test_potential_control_solves_eq_13(args):
    """Eq. (13)'s stacked solve: X u = c, N^T (W u + d) = 0, and its second, explicit
    form X_W^+ c - N (N^T W N)^-1 N^T d gives the same u."""
    seed, nc, extra = args
    X, W, c, d = problem(seed, nc, nc + extra)
    u = np.asarray(potential_control(X, W, c, d))
    N = np.asarray(null_space_basis(X))
    tol = bound(X, W, u, c, d)
    np.testing.assert_allclose(X @ u, c, rtol=0, atol=tol * np.abs(X).max())
    np.testing.assert_allclose(N.T @ (W @ u + d), 0, rtol=0, atol=tol * np.abs(W).max())
    explicit = np.asarray(weighted_pseudo_inverse(X, W)) @ c
    if extra:
        explicit = explicit - N @ np.linalg.solve(N.T @ W @ N, N.T @ d)
    np.testing.assert_allclose(u, explicit, rtol=0, atol=tol)
    # the range-space solve of the same conditions
    np.testing.assert_allclose(least_cost_control(X, W, c, d), u, rtol=0, atol=tol)


def test_range_space_solve_takes_rows_that_hold_identically():
    """X = [0; X2] with c = [0; c2] (y = [p; p'] in eq. 52: the p rows hold for any u):
    the stacked system is not square, the range-space solve gives eq. (13)'s solution
    of the rows that constrain, X2 u = c2."""
    X2, W, c2, d = problem(8, 2, 4)
    X, c = np.vstack([np.zeros((2, 4)), X2]), np.concatenate([np.zeros(2), c2])
    expected = np.asarray(potential_control(X2, W, c2, d))
    tol = bound(X2, W, expected, c2, d)
    np.testing.assert_allclose(least_cost_control(X, W, c, d), expected, rtol=0, atol=tol)
    np.testing.assert_allclose(
        least_cost_control(X, W, c), least_cost_control(X2, W, c2), rtol=0, atol=tol
    )


def test_mixed_cost_tends_to_the_constrained_solution():
    """Eq. (15) without bounds: the penalty's minimizer u(lambda) approaches eq. (9)'s
    as lambda_1 grows, the gap falling as 1/lambda_1 (the normal equations' first-order
    expansion)."""
    X, W, c, _ = problem(5, 2, 4)
    exact = np.asarray(least_cost_control(X, W, c))
    gaps = [
        np.abs(np.asarray(mixed_cost_control(X, c, W, (lam, 0.0))) - exact).max()
        for lam in (1e2, 1e3, 1e4)
    ]
    np.testing.assert_allclose(np.array(gaps[1:]) / gaps[:-1], 0.1, rtol=0.05)


def test_mixed_cost_handles_rank_deficiency():
    """A rank-deficient X (eqs. 9-13 undefined) still gives a finite minimizer: the
    gradient of eq. (15) vanishes there."""
    X = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]])  # rank 1
    c, R = np.array([1.0, 0.5]), np.eye(3)
    u = mixed_cost_control(X, c, R, (1e3, 0.0))
    assert np.all(np.isfinite(u))
    grad = jax.grad(mixed_cost)(u, X, c, R, jnp.zeros(3), (1e3, 0.0), -jnp.inf, jnp.inf)
    np.testing.assert_allclose(grad, 0, atol=1e-9)


def test_mixed_cost_with_bounds_meets_its_optimality_conditions():
    """With the box penalty (lambda_2 c(u)), Newton ends where the piecewise-linear
    gradient vanishes; a command the bounds cannot meet leaves u just outside the box
    by the penalty's compromise, and a larger lambda_2 moves it closer."""
    X, W, c, _ = problem(6, 2, 4)
    c = 10 * c  # beyond what |u| <= 1 can deliver
    lower, upper = -np.ones(4), np.ones(4)
    distances = []
    for lam2 in (1e2, 1e4):
        weights = (1e2, lam2)
        u = mixed_cost_control(X, c, W, weights, None, lower, upper)
        grad = jax.grad(mixed_cost)(u, X, c, W, jnp.zeros(4), weights, lower, upper)
        np.testing.assert_allclose(grad, 0, atol=1e-8 * lam2)
        distances.append(float(jnp.max(jnp.abs(u - jnp.clip(u, lower, upper)))))
    assert distances[0] > 0 and distances[1] < distances[0]


def test_jit_and_vmap():
    X, W, c, d = problem(7, 2, 5)
    batch = jnp.stack([jnp.asarray(c), 2 * jnp.asarray(c)])
    u = jax.jit(jax.vmap(lambda c: potential_control(X, W, c, d)))(batch)
    np.testing.assert_allclose(u[0], potential_control(X, W, c, d), atol=1e-13)


@pytest.mark.parametrize("weights", [(0.0, 1.0), (1.0, -1.0)])
def test_weights_are_checked_by_the_controller(weights):
    from reachkit import plants
    from reachkit.control.hierarchical import HierarchicalLowLevel, point_mass_dynamics

    arm = plants.get("nori_frezza_arm")
    with pytest.raises(ValueError, match="weights must be"):
        HierarchicalLowLevel(
            arm, lambda x: x, point_mass_dynamics(2), np.eye(2), solver="mixed", weights=weights
        )
