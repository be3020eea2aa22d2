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


def _lsq_reference(X, c, W, lam, lower, upper):
    """Eq. (15) with bounds as SciPy's bounded least squares: lam |X u - c|^2 +
    1/2 u^T W u = |A u - b|^2 with A = [sqrt(lam) X; L^T / sqrt(2)], W = L L^T."""
    from scipy.optimize import lsq_linear

    L = np.linalg.cholesky(W)
    A = np.vstack([np.sqrt(lam) * X, L.T / np.sqrt(2)])
    b = np.concatenate([np.sqrt(lam) * c, np.zeros(W.shape[0])])
    return lsq_linear(A, b, bounds=(lower, upper), tol=1e-15, lsmr_tol="auto").x


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), nc=st.integers(1, 3), scale=st.floats(0.1, 10.0))
def test_mixed_cost_qp_is_scipys_bounded_least_squares(seed, nc, scale):
    """`mixed_cost_qp` on random problems, commands inside and outside what the box can
    meet, against SciPy's `lsq_linear` on the same cost: equal to the round-off of
    the Hessian's solve (cond(W + 2 lam X^T X) eps), and never outside the box."""
    from reachkit.control.hierarchical.redundancy import mixed_cost_qp

    X, W, c, _ = problem(seed, nc, 6)
    c = scale * c
    lam = 1e2
    lower, upper = np.zeros(6), np.ones(6)
    u, free = mixed_cost_qp(X, c, W, lam, None, lower, upper)
    u = np.asarray(u)
    assert np.all((u >= 0) & (u <= 1))
    reference = _lsq_reference(X, c, W, lam, lower, upper)
    hessian = W + 2 * lam * X.T @ X
    allowance = 1e3 * EPS * np.linalg.cond(hessian) * max(1.0, np.abs(reference).max())
    np.testing.assert_allclose(u, reference, rtol=0, atol=max(allowance, 1e-9))
    # free: exactly the controls strictly inside the box (at this problem's solution)
    inside = (reference > 1e-9) & (reference < 1 - 1e-9)
    assert np.all(np.asarray(free)[inside])


def test_mixed_cost_qp_meets_a_feasible_equality_as_lambda_grows():
    """Where the box can meet X u = c, the residual falls like 1 / lambda (eq. 15 tends
    to eq. 7's QP) and u tends to `box_qp_with_equality`'s solution."""
    from reachkit.control.hierarchical import box_qp_with_equality
    from reachkit.control.hierarchical.redundancy import mixed_cost_qp

    X, W, _, _ = problem(3, 2, 6)
    c = X @ np.full(6, 0.3)  # met by u = 0.3, inside the box
    lower, upper = np.zeros(6), np.ones(6)
    exact = np.asarray(box_qp_with_equality(W, np.zeros(6), X, c, lower, upper).u)
    residuals = []
    for lam in (1e2, 1e4, 1e6):
        u, _ = mixed_cost_qp(X, c, W, lam, None, lower, upper)
        residuals.append(np.linalg.norm(X @ np.asarray(u) - c))
        gap = np.abs(np.asarray(u) - exact).max()
        assert gap <= 10 * np.linalg.norm(W, 2) / (lam * np.linalg.svd(X)[1][-1] ** 2)
    assert residuals[1] < 2e-2 * residuals[0] and residuals[2] < 2e-2 * residuals[1]


def test_mixed_cost_qp_derivative_is_the_faces_solve():
    """d u / d c on a fixed active set is the face's linear map W_ff^-1 2 lam X_f^T
    (the clamped controls do not move), by forward-mode autodiff through the solver."""
    from reachkit.control.hierarchical.redundancy import mixed_cost_qp

    X, W, c, _ = problem(5, 2, 6)
    lam = 10.0
    lower, upper = np.zeros(6), np.ones(6)
    u, free = mixed_cost_qp(X, c, W, lam, None, lower, upper)
    free = np.asarray(free)
    assert 0 < free.sum() < 6  # some clamped, some free: a face of the box
    jac = np.asarray(jax.jacfwd(lambda c: mixed_cost_qp(X, c, W, lam, None, lower, upper)[0])(c))
    hessian = W + 2 * lam * X.T @ X
    expected = np.zeros((6, 2))
    f = np.flatnonzero(free)
    expected[f] = np.linalg.solve(hessian[np.ix_(f, f)], 2 * lam * X[:, f].T)
    np.testing.assert_allclose(jac, expected, rtol=0, atol=1e3 * EPS * np.linalg.cond(hessian))


def test_mixed_cost_qp_warm_start_gives_the_cold_solution():
    from reachkit.control.hierarchical.redundancy import mixed_cost_qp

    X, W, c, _ = problem(7, 2, 6)
    lower, upper = np.zeros(6), np.ones(6)
    cold, _ = mixed_cost_qp(X, c, W, 10.0, None, lower, upper)
    warm, _ = mixed_cost_qp(X, c, W, 10.0, None, lower, upper, np.full(6, 0.7))
    np.testing.assert_allclose(warm, cold, rtol=0, atol=1e-12)


def test_mixed_cost_qp_row_weight_zero_drops_the_row():
    """Per-row weights: weight 0 removes a row of eq. (7), a common weight scales all."""
    from reachkit.control.hierarchical.redundancy import mixed_cost_qp

    X, W, c, _ = problem(11, 2, 6)
    box = (np.zeros(6), np.ones(6))
    dropped, _ = mixed_cost_qp(X, c, W, np.array([30.0, 0.0]), None, *box)
    alone, _ = mixed_cost_qp(X[:1], c[:1], W, 30.0, None, *box)
    np.testing.assert_allclose(dropped, alone, rtol=0, atol=1e-12)
    shared, _ = mixed_cost_qp(X, c, W, 30.0, None, *box)
    rows, _ = mixed_cost_qp(X, c, W, np.array([30.0, 30.0]), None, *box)
    np.testing.assert_allclose(rows, shared, rtol=0, atol=1e-12)
