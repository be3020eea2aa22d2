"""The low level's bounded QP (Todorov-Li-Pan eq. 7 with bounds on u): against proxsuite
on random feasible problems, the KKT conditions directly, the warm start's iteration
counts, the closed form without bounds, vmap against a loop, infeasibility reported,
and validation.

Random problems of every size are padded to one shape (n = 8, m = 3) so one compiled
solver serves them all: padded variables have W = I, d = 0 and bounds [0, 0], padded
rows of X are zero with c = 0 (which also exercises the zero-row handling)."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np
import proxsuite
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit.control.hierarchical.qp import (
    INFEASIBLE,
    MAX_ITERATIONS,
    SUCCESS,
    box_qp_with_equality,
)

solve = eqx.filter_jit(box_qp_with_equality)

N_PAD, M_PAD = 8, 3
#: The KKT residuals of our solutions (a face solve in float64 of a system of condition
#: number below ~1e4 for these problems): far below proxsuite's 1e-10.
KKT_ATOL = 1e-9
#: proxsuite stops when its primal, dual and duality-gap residuals are below 1e-10 (inf
#: norm): its point is the exact solution of a QP perturbed by about 1e-10, which moves
#: the minimizer by at most about 1e-10 / lambda_min(W) (W >= 0.5 I here) times the
#: conditioning of the active constraints (below ~1e2 for these random X). Observed:
#: at most 1.2e-9 over 3000 random problems; 1e-7 leaves a margin.
U_ATOL = 1e-7


def random_problem(rng: np.random.Generator, n: int, m: int):
    """W SPD (eigenvalues >= 0.5), d large enough to push u onto some bounds, random
    finite/infinite bounds and c = X u_feas with u_feas in the box (feasible)."""
    a = rng.normal(size=(n, n))
    W = a @ a.T / n + 0.5 * np.eye(n)
    d = 3.0 * rng.normal(size=n)
    X = rng.normal(size=(m, n))
    lower = -rng.uniform(0.0, 1.0, n)
    upper = rng.uniform(0.0, 1.0, n)
    lower[rng.uniform(size=n) < 0.2] = -np.inf
    upper[rng.uniform(size=n) < 0.2] = np.inf
    u_feas = np.clip(0.3 * rng.normal(size=n), np.maximum(lower, -1), np.minimum(upper, 1))
    return W, d, X, X @ u_feas, lower, upper


def pad(W, d, X, c, lower, upper):
    n, m = d.size, c.size
    Wp = np.eye(N_PAD)
    Wp[:n, :n] = W
    Xp = np.zeros((M_PAD, N_PAD))
    Xp[:m, :n] = X

    def grow(v, size):
        return np.concatenate([v, np.zeros(size - v.size)])

    return Wp, grow(d, N_PAD), Xp, grow(c, M_PAD), grow(lower, N_PAD), grow(upper, N_PAD)


def proxsuite_solve(W, d, X, c, lower, upper):
    n, m = d.size, c.size
    qp = proxsuite.proxqp.dense.QP(n, m, n)
    qp.settings.eps_abs = 1e-10
    qp.settings.eps_rel = 0.0
    # ProxQP's residuals leave out complementarity (it returned points 6e-7 inside an
    # active bound): its duality-gap test closes it.
    qp.settings.check_duality_gap = True
    qp.settings.eps_duality_gap_abs = 1e-10
    qp.settings.eps_duality_gap_rel = 0.0
    # Its infeasibility tests (default 1e-4, even 1e-15) call some feasible problems
    # infeasible; 0 turns them off (these problems are feasible by construction).
    qp.settings.eps_primal_inf = 0.0
    qp.settings.eps_dual_inf = 0.0
    qp.init(W, d, X, c, np.eye(n), lower, upper)
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.PROXQP_SOLVED, qp.results.info.status
    return qp.results.x


def cost(W, d, u):
    return 0.5 * u @ W @ u + d @ u


def assert_kkt(W, d, X, c, lower, upper, sol, atol=KKT_ATOL):
    u, y, z = (np.asarray(a) for a in (sol.u, sol.y, sol.z))
    at_lower, at_upper = np.asarray(sol.at_lower), np.asarray(sol.at_upper)
    np.testing.assert_allclose(W @ u + d - X.T @ y - z, 0.0, atol=atol, err_msg="stationarity")
    np.testing.assert_allclose(X @ u, c, atol=atol, err_msg="X u = c")
    assert np.all(u >= lower - atol) and np.all(u <= upper + atol), "bounds"
    assert np.all(z[at_lower] >= -atol) and np.all(z[at_upper] <= atol), "multiplier signs"
    free = ~(at_lower | at_upper)
    assert np.all(z[free] == 0.0), "z = 0 off the active set"
    # Complementarity: z_i != 0 only where u_i sits on its bound.
    np.testing.assert_allclose(z * np.where(at_lower, u - lower, 0.0), 0.0, atol=atol)
    np.testing.assert_allclose(z * np.where(at_upper, upper - u, 0.0), 0.0, atol=atol)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 8), st.integers(1, 3))
def test_matches_proxsuite_and_satisfies_kkt(seed, n, m):
    m = min(m, n)
    problem = random_problem(np.random.default_rng(seed), n, m)
    padded = pad(*problem)
    sol = solve(*padded)
    assert bool(sol.converged) and int(sol.status) == SUCCESS
    assert_kkt(*padded, sol)
    u = np.asarray(sol.u)[:n]
    np.testing.assert_array_equal(np.asarray(sol.u)[n:], 0.0)
    reference = proxsuite_solve(*problem)
    np.testing.assert_allclose(u, reference, atol=U_ATOL)
    W, d = problem[:2]
    np.testing.assert_allclose(cost(W, d, u), cost(W, d, reference), rtol=1e-8, atol=1e-8)


def muscle_problem(rng, n=6, m=2):
    """Activations 0 <= u <= 1 (n = 6) and m task rows, a cost pushing some to 0."""
    a = rng.normal(size=(n, n))
    W = a @ a.T / n + 0.5 * np.eye(n)
    d = rng.normal(size=n)
    X = rng.normal(size=(m, n))
    return W, d, X, np.zeros(n), np.ones(n)


def test_warm_start_needs_fewer_iterations_and_one_when_the_active_set_holds():
    rng = np.random.default_rng(3)
    W, d, X, lower, upper = muscle_problem(rng)
    path = np.clip(0.5 + 0.4 * np.sin(np.linspace(0, 3, 40)[:, None] + rng.uniform(0, 6, 6)), 0, 1)
    cold_total = warm_total = unchanged = 0
    previous = None
    for u_feas in path:
        c = X @ u_feas
        cold = solve(W, d, X, c, lower, upper)
        warm = (
            cold
            if previous is None
            else solve(
                W, d, X, c, lower, upper, at_lower=previous.at_lower, at_upper=previous.at_upper
            )
        )
        assert bool(cold.converged) and bool(warm.converged)
        np.testing.assert_allclose(warm.u, cold.u, atol=1e-12)
        assert_kkt(W, d, X, c, lower, upper, warm)
        if previous is not None:
            same = np.array_equal(previous.at_lower, cold.at_lower) and np.array_equal(
                previous.at_upper, cold.at_upper
            )
            if same:
                assert int(warm.iterations) == 1
                unchanged += 1
        cold_total += int(cold.iterations)
        warm_total += int(warm.iterations)
        previous = warm
    assert unchanged >= 20
    assert cold_total > 2 * warm_total, (cold_total, warm_total)


def test_a_wrong_warm_start_still_finds_the_solution():
    rng = np.random.default_rng(4)
    W, d, X, lower, upper = muscle_problem(rng)
    c = X @ np.full(6, 0.5)
    cold = solve(W, d, X, c, lower, upper)
    for at_lower, at_upper in [
        (np.ones(6, bool), np.zeros(6, bool)),  # X_f rank deficient: falls back to cold
        (np.zeros(6, bool), np.array([1, 1, 0, 0, 0, 0], bool)),
        (~np.asarray(cold.at_lower), np.zeros(6, bool)),
    ]:
        warm = solve(W, d, X, c, lower, upper, at_lower=at_lower, at_upper=at_upper)
        assert bool(warm.converged)
        np.testing.assert_allclose(warm.u, cold.u, atol=1e-10)


def test_without_active_bounds_it_is_the_closed_form():
    rng = np.random.default_rng(5)
    W, d, X, _, _ = muscle_problem(rng)
    c = rng.normal(size=2)
    w_inv = np.linalg.inv(W)
    y = np.linalg.solve(X @ w_inv @ X.T, c + X @ w_inv @ d)
    expected = w_inv @ (X.T @ y - d)
    for lower, upper in [
        (np.full(6, -np.inf), np.full(6, np.inf)),
        (np.full(6, -1e3), np.full(6, 1e3)),
    ]:
        sol = solve(W, d, X, c, lower, upper)
        assert bool(sol.converged) and int(sol.iterations) == 1
        np.testing.assert_allclose(sol.u, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sol.y, y, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(sol.z, 0.0)


def test_vmap_over_c_equals_the_loop():
    rng = np.random.default_rng(6)
    W, d, X, lower, upper = muscle_problem(rng)
    cs = rng.uniform(0, 1, (16, 6)) @ X.T
    batched = jax.jit(jax.vmap(lambda c: box_qp_with_equality(W, d, X, c, lower, upper)))(cs)
    for k, c in enumerate(cs):
        single = solve(W, d, X, c, lower, upper)
        np.testing.assert_allclose(batched.u[k], single.u, atol=1e-13)
        np.testing.assert_allclose(batched.y[k], single.y, atol=1e-12)
        np.testing.assert_array_equal(batched.at_lower[k], single.at_lower)
        assert int(batched.iterations[k]) == int(single.iterations)
    assert np.all(batched.converged)


def test_infeasible_problem_is_reported():
    sol = solve(
        np.eye(2), np.zeros(2), np.array([[1.0, 1.0]]), np.array([5.0]), np.zeros(2), np.ones(2)
    )
    assert not bool(sol.converged)
    assert int(sol.status) == INFEASIBLE


def test_zero_row_with_nonzero_c_is_not_converged():
    W, d, X, c, lower, upper = pad(*random_problem(np.random.default_rng(7), 4, 1))
    c[2] = 1.0
    sol = solve(W, d, X, c, lower, upper)
    assert not bool(sol.converged)


def test_iteration_limit_is_reported():
    rng = np.random.default_rng(8)
    W, _, X, lower, upper = muscle_problem(rng)
    d = np.array([5.0, -5.0, 5.0, -5.0, 5.0, -5.0])
    c = X @ np.full(6, 0.5)
    full = solve(W, d, X, c, lower, upper)
    assert bool(full.converged) and int(full.iterations) > 1
    limited = solve(W, d, X, c, lower, upper, max_iterations=1)
    assert not bool(limited.converged) and int(limited.status) == MAX_ITERATIONS


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(W=np.ones((2, 3))), "W must have shape"),
        (dict(d=np.zeros(3)), "d must have shape"),
        (dict(X=np.ones((3, 2))), "at most n = 2 rows"),
        (dict(c=np.zeros(2)), "c must have shape"),
        (dict(upper=np.array([1.0, -1.0])), "lower <= upper"),
        (dict(W=np.array([[1.0, 2.0], [2.0, 1.0]])), "positive definite"),
        (dict(W=np.array([[1.0, 0.1], [0.0, 1.0]])), "symmetric"),
        (dict(d=np.array([np.nan, 0.0])), "d must be finite"),
        (dict(at_lower=np.array([True, False]), at_upper=np.array([True, False])), "both bounds"),
        (dict(at_lower=np.array([True])), "at_lower must have shape"),
    ],
)
def test_validation(change, message):
    args = dict(
        W=np.eye(2),
        d=np.zeros(2),
        X=np.ones((1, 2)),
        c=np.ones(1),
        lower=np.zeros(2),
        upper=np.ones(2),
    )
    args.update(change)
    keywords = {k: args.pop(k) for k in ("at_lower", "at_upper") if k in args}
    with pytest.raises(ValueError, match=message):
        box_qp_with_equality(*args.values(), **keywords)
