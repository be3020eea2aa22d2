"""The one implementation of Nori-Frezza eq. (19) (`affine_combinators`) against
NumPy's solve and lstsq, its closed forms, batching and jit; and the one rank test
deciding (17) the same way for every caller."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit._linalg import numerical_rank
from reachkit.control.optimal.lq import integrator_chain, minimum_energy
from reachkit.control.primitives import convergence_points as placement
from reachkit.control.primitives.combinators import (
    affine_combinators,
    affine_dimension,
    check_solvability,
    combinator_matrix,
)
from reachkit.control.primitives.primitive_set import PrimitiveSet
from reachkit.control.primitives.task_primitives import affine_hull_basis

# Solutions of well-conditioned systems (smallest singular value of Lambda >= 1e-2,
# entries O(1)) are accurate to cond(Lambda) * eps ~ 1e-14; 1e-11 leaves a margin.
TOL = 1e-11


def _system(seed: int, K: int, p: int):
    rng = np.random.default_rng(seed)
    points, targets = rng.normal(size=(K, p)), rng.normal(size=(6, p))
    lam = np.asarray(combinator_matrix(points))
    assume(np.linalg.svd(lam, compute_uv=False)[-1] > 1e-2)
    return points, targets, lam, np.hstack([targets, np.ones((6, 1))])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 5))
def test_k_equal_p_plus_one_is_the_unique_solution_of_eq19(seed, p):
    points, targets, lam, rhs = _system(seed, p + 1, p)
    weights = np.asarray(affine_combinators(points, targets))
    np.testing.assert_allclose(weights, np.linalg.solve(lam, rhs.T).T, atol=TOL)
    np.testing.assert_allclose(weights.sum(-1), 1.0, atol=TOL)  # (15b)
    np.testing.assert_allclose(weights @ points, targets, atol=TOL)  # (15a)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 3))
def test_k_above_p_plus_one_is_the_minimum_norm_solution(seed, p, extra):
    points, targets, lam, rhs = _system(seed, p + 1 + extra, p)
    weights = np.asarray(affine_combinators(points, targets))
    minimum_norm = np.linalg.lstsq(lam, rhs.T, rcond=None)[0].T
    np.testing.assert_allclose(weights, minimum_norm, atol=TOL)
    np.testing.assert_allclose(lam @ weights.T, rhs.T, atol=TOL)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 6), st.integers(1, 3))
def test_k_below_p_plus_one_is_the_least_squares_solution_exact_on_the_hull(seed, p, deficit):
    K = max(p + 1 - deficit, 2)
    points, targets, lam, rhs = _system(seed, K, p)
    least_squares = np.linalg.lstsq(lam, rhs.T, rcond=None)[0].T
    np.testing.assert_allclose(affine_combinators(points, targets), least_squares, atol=TOL)
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(3, K))
    mu[:, -1] = 1.0 - mu[:, :-1].sum(-1)  # affine weights: targets on the hull
    np.testing.assert_allclose(affine_combinators(points, mu @ points), mu, atol=TOL)


def test_basis_points_have_explicit_combinators_and_table4_gives_eq42():
    n = 3
    basis = np.vstack([np.eye(n), np.zeros((1, n))])  # e_1, ..., e_n, 0
    z = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(affine_combinators(basis, z), [*z, 1 - z.sum()], atol=1e-15)
    table4 = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    eq42 = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(combinator_matrix(table4), eq42)
    y_f = np.array([0.3, 0.45])
    expected = np.linalg.solve(eq42, np.append(y_f, 1.0))
    np.testing.assert_allclose(affine_combinators(table4, y_f), expected, atol=1e-15)


def test_batched_jitted_and_vmapped_agree_with_one_target_at_a_time():
    rng = np.random.default_rng(3)
    points, targets = rng.normal(size=(4, 3)), rng.normal(size=(2, 5, 3))
    one_by_one = np.array([[affine_combinators(points, t) for t in row] for row in targets])
    batched = np.asarray(jax.jit(affine_combinators)(points, targets))
    np.testing.assert_allclose(batched, one_by_one, rtol=0, atol=1e-14)
    stacked = np.stack([points, 2.0 * points])
    per_set = jax.vmap(affine_combinators, in_axes=(0, None))(stacked, targets[0])
    np.testing.assert_allclose(per_set[1], affine_combinators(2.0 * points, targets[0]))
    assert np.all(np.isfinite(per_set))


def test_the_callers_of_eq19_give_the_same_numbers():
    points = placement.optimal_convergence_points(2)
    targets = placement.sample_targets(np.random.default_rng(0), 2, 7)
    direct = np.asarray(affine_combinators(points, targets))
    np.testing.assert_array_equal(placement.combinators(points, targets), direct)
    primitive_set = PrimitiveSet(minimum_energy(*integrator_chain(2, 1), 1.0), points)
    np.testing.assert_array_equal(primitive_set.combinators(targets[0]), direct[0])


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match=r"targets must have shape \(2,\)"):
        affine_combinators(np.eye(3, 2), np.zeros(3))
    with pytest.raises(ValueError, match=r"points must be \(K, p\)"):
        combinator_matrix(np.zeros(3))


# ----------------------------------------------------- (17): one rank test, every caller


def _nearly_collinear(delta: float) -> np.ndarray:
    """Three points in the plane, the third delta off the line of the first two."""
    return np.array([[0.0, 0.0], [1.0, 0.0], [2.0, delta]])


def _refuses(call) -> bool:
    try:
        call()
    except ValueError:
        return True
    return False


@pytest.mark.parametrize("delta", [0.0, 1e-17, 1e-16, 1e-14, 1e-12, 1e-6, 1.0])
def test_every_caller_decides_17_by_the_rank_of_lambda(delta):
    """Lambda's smallest singular value is about delta / 2, its largest about 2.9, the
    tolerance 3 eps 2.9 ~ 2e-15: every caller refuses the points exactly when the rank
    test says rank Lambda < 3 (delta = 1e-12 is accepted everywhere, which
    `convergence_points.combinators` with its former cond(Lambda) < 1e12 refused)."""
    points = _nearly_collinear(delta)
    deficient = numerical_rank(combinator_matrix(points)) < 3
    assert deficient == (delta < 1e-15)
    assert (affine_dimension(points) < 2) == deficient
    problem = minimum_energy(*integrator_chain(2, 1), 1.0)
    callers = {
        "check_solvability": lambda: check_solvability(points),
        "PrimitiveSet": lambda: PrimitiveSet(problem, points),
        "convergence_points.combinators": lambda: placement.combinators(points, np.zeros(2)),
        "normalize_placement": lambda: placement.normalize_placement(points),
        "affine_hull_basis": lambda: affine_hull_basis(points),
    }
    decisions = {name: _refuses(call) for name, call in callers.items()}
    assert decisions == dict.fromkeys(callers, deficient)
