"""The small solves of reachkit._linalg: `spd_solve` (unrolled Cholesky entry by entry
up to UNROLL_MAX, column by column up to COLUMNS_MAX, cho_solve above) against NumPy
on random SPD matrices, batched, under jit and vmap; `lu_solve` (pivoted elimination)
against the backward error bound of LU with partial pivoting; `condition_bound`
against NumPy's condition number; `null_vector` against the SVD's null space;
`right_inverse_apply` against NumPy's pseudo-inverse
at full row rank, its minimum-norm property, and its damping where J loses rank
exactly."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest
import scipy.linalg
from hypothesis import example, given, settings
from hypothesis import strategies as st

from reachkit._linalg import (
    COLUMNS_MAX,
    UNROLL_MAX,
    cholesky_lower,
    cholesky_solve,
    condition_bound,
    lu_solve,
    null_vector,
    right_inverse_apply,
    semidefinite_solve,
    spd_solve,
)

EPS = np.finfo(float).eps
BATCH = (3, 2)
VMAPPED = (3, UNROLL_MAX + 1)

#: One jitted function per module (one compile per shape).
solve = jax.jit(spd_solve)
solve_vmapped = jax.jit(jax.vmap(jax.vmap(spd_solve)))
right_inverse = jax.jit(right_inverse_apply)
factor = jax.jit(cholesky_lower)
factor_solve = jax.jit(cholesky_solve)
semidefinite = jax.jit(jax.vmap(semidefinite_solve))
lu = jax.jit(lu_solve)
lu_vmapped = jax.jit(jax.vmap(lu_solve))
condition = jax.jit(condition_bound)
null = jax.jit(null_vector)

seeds = st.integers(0, 2**32 - 1)


def orthogonal(rng, k):
    return np.linalg.qr(rng.standard_normal((k, k)))[0]


def spd_batch(rng, k, log_cond):
    """A (*BATCH, k, k) = Q diag(s) Q^T with s from 1 down to 10^-log_cond, and its
    condition numbers (*BATCH,)."""
    matrices, conds = [], []
    for _ in range(int(np.prod(BATCH))):
        q = orthogonal(rng, k)
        s = np.logspace(0, -log_cond, k) if k > 1 else np.ones(1)
        matrix = q @ np.diag(s) @ q.T
        matrix = (matrix + matrix.T) / 2
        matrices.append(matrix)
        conds.append(np.linalg.cond(matrix))
    return np.reshape(matrices, (*BATCH, k, k)), np.reshape(conds, BATCH)


def solve_bounds(matrix, x, cond, k):
    """Cholesky solve's backward error (Higham, Accuracy and Stability of Numerical
    Algorithms, 2nd ed., thm. 10.4 and the normwise bound after it):
    (A + E) x_hat = b with |E|_2 <= k (3k + 1) eps |A|_2. The residual is then below
    that times |x| (independent of cond(A)), and the forward error below cond(A)
    times it to first order; NumPy's LU solve of an SPD matrix obeys a bound of the
    same form, hence the factor 2 on the difference of the two."""
    backward = k * (3 * k + 1) * EPS
    norm_a = np.linalg.norm(matrix, 2, axis=(-2, -1))
    norm_x = np.linalg.norm(x, axis=-1)
    return backward * norm_a * norm_x, 2 * backward * cond * norm_x


#: The fallback once passed a batched rhs (..., k) to cho_solve, deprecated by JAX
#: (to be read as a batch of 2-D right-hand sides): the warning is an error here.
@pytest.mark.filterwarnings("error::FutureWarning")
@settings(max_examples=10, deadline=None)
@given(seeds, st.integers(0, 6))
def test_spd_solve_agrees_with_numpy_for_every_size_batched_jit_and_vmap(seed, log_cond):
    rng = np.random.default_rng(seed)
    # k = UNROLL_MAX + 1: the column-by-column factor; COLUMNS_MAX + 1: the cho_solve fallback.
    for k in (*range(1, UNROLL_MAX + 2), COLUMNS_MAX + 1):
        matrix, cond = spd_batch(rng, k, log_cond)
        rhs = rng.standard_normal((*BATCH, k))
        expected = np.linalg.solve(matrix, rhs[..., None])[..., 0]
        residual_bound, forward_bound = solve_bounds(matrix, expected, cond, k)
        # vmap at one unrolled size and the fallback (the same code at every size).
        solvers = (solve, solve_vmapped) if k in VMAPPED else (solve,)
        for x in (solver(matrix, rhs) for solver in solvers):
            x = np.asarray(x)
            assert x.shape == (*BATCH, k)
            residual = np.linalg.norm(np.einsum("...ij,...j->...i", matrix, x) - rhs, axis=-1)
            assert np.all(residual <= residual_bound), (k, residual / residual_bound)
            error = np.linalg.norm(x - expected, axis=-1)
            assert np.all(error <= forward_bound), (k, error / forward_bound)


def test_spd_solve_unbatched():
    """A single system (k, k), (k,): the two unrolled forms."""
    rng = np.random.default_rng(1)
    for k in VMAPPED:
        matrix, cond = spd_batch(rng, k, 2)
        matrix, cond, rhs = matrix[0, 0], cond[0, 0], rng.standard_normal(k)
        x, expected = np.asarray(solve(matrix, rhs)), np.linalg.solve(matrix, rhs)
        assert x.shape == (k,)
        assert np.linalg.norm(x - expected) <= solve_bounds(matrix, expected, cond, k)[1]


@settings(max_examples=10, deadline=None)
@given(seeds, st.integers(0, 6))
def test_cholesky_factor_and_matrix_solve_agree_with_numpy(seed, log_cond):
    """`cholesky_lower` is lower triangular with L L^T = A to the factorization's backward
    error k (3k + 1) eps |A| (Higham thm. 10.3, with the solve's margin) and a positive
    diagonal (which make it the unique factor); `cholesky_solve` with a matrix right-hand
    side (k, m) solves each column within the Cholesky solve's forward error bound
    (`solve_bounds`) of NumPy's solution."""
    rng = np.random.default_rng(seed)
    for k in (1, 2, UNROLL_MAX, UNROLL_MAX + 1, COLUMNS_MAX + 1):
        matrix, cond = spd_batch(rng, k, log_cond)
        L = np.asarray(factor(matrix))
        assert np.all(np.triu(L, 1) == 0)
        bound = k * (3 * k + 1) * EPS * np.linalg.norm(matrix, 2, axis=(-2, -1))
        product = np.einsum("...ij,...kj->...ik", L, L)
        assert np.all(np.linalg.norm(product - matrix, 2, axis=(-2, -1)) <= bound)
        assert np.all(np.diagonal(L, axis1=-2, axis2=-1) > 0)
        columns = rng.standard_normal((*BATCH, k, 3))
        x = np.asarray(factor_solve(L, columns))
        for j in range(3):
            expected = np.linalg.solve(matrix, columns[..., j][..., None])[..., 0]
            forward_bound = solve_bounds(matrix, expected, cond, k)[1]
            error = np.linalg.norm(x[..., j] - expected, axis=-1)
            assert np.all(error <= forward_bound), (k, j, error / forward_bound)


def test_cholesky_of_an_indefinite_matrix_is_not_finite():
    """The failing pivot gives NaN (the callers' test for positive definiteness)."""
    for k in (2, UNROLL_MAX + 1):
        matrix = np.eye(k)
        matrix[-1, -1] = -1.0
        assert not np.all(np.isfinite(np.asarray(factor(matrix))))
        assert np.asarray(condition(matrix)) == np.inf


def gamma(n):
    """Higham's gamma_n = n eps / (1 - n eps), the bound of n rounded operations."""
    return n * EPS / (1 - n * EPS)


#: lu_solve's sizes: 1, the smallest with a pivot choice, a few column-by-column ones and
#: the LAPACK fallback.
LU_SIZES = (1, 2, 3, UNROLL_MAX + 1, COLUMNS_MAX + 1)


@settings(max_examples=10, deadline=None)
@given(seeds, st.integers(0, 6))
def test_lu_solve_meets_the_backward_error_bound_of_partial_pivoting(seed, log_cond):
    """x from `lu_solve` solves (A + E) x = b with |E| <= gamma_3k |L| |U| componentwise
    (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., thm. 9.4), L and
    U the factors of partial pivoting (scipy.linalg.lu: the same pivot rule, so the
    same factors to round-off), for vector and matrix right-hand sides, batched, jit
    and vmap. The residual b - A x, itself computed with error below gamma_(k+1)
    (|A| |x| + |b|), is checked against the sum of the two."""
    rng = np.random.default_rng(seed)
    for k in LU_SIZES:
        s = np.logspace(0, -log_cond, k) if k > 1 else np.ones(1)
        matrix = np.stack([orthogonal(rng, k) @ np.diag(s) @ orthogonal(rng, k) for _ in range(3)])
        rhs = rng.standard_normal((3, k, 2))
        outputs = [np.asarray(lu(matrix, rhs))]
        outputs += [np.asarray(lu_vmapped(matrix, rhs[..., j]))[..., None] for j in range(2)]
        for x in (outputs[0], np.concatenate(outputs[1:], axis=-1)):
            assert x.shape == (3, k, 2)
            for A, b, xi in zip(matrix, rhs, x, strict=True):
                _, L, U = scipy.linalg.lu(A)
                bound = gamma(3 * k) * np.abs(L) @ np.abs(U) @ np.abs(xi)
                bound += gamma(k + 1) * (np.abs(A) @ np.abs(xi) + np.abs(b))
                assert np.all(np.abs(b - A @ xi) <= bound), k


def test_lu_solve_pivots():
    """A zero leading entry (elimination without pivoting divides by it)."""
    A = np.array([[0.0, 2.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 3.0]])
    b = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(np.asarray(lu(A, b)), np.linalg.solve(A, b), rtol=8 * EPS)


@settings(max_examples=10, deadline=None)
@given(seeds, st.integers(0, 6))
def test_condition_bound_is_exact_at_two_and_within_k_above(seed, log_cond):
    """k <= 2: cond_2(A) itself, to the rounding of det = ac - b^2 (a relative error of
    a few eps cond); k > 2: cond_2 <= bound <= k cond_2, to the rounding of A^-1 (a
    relative error of c k eps cond by `solve_bounds`)."""
    rng = np.random.default_rng(seed)
    for k in (1, 2, 3, UNROLL_MAX + 1):
        matrix, cond = spd_batch(rng, k, log_cond)
        bound = np.asarray(condition(matrix))
        slack = 2 * k * (3 * k + 1) * EPS * cond
        if k <= 2:
            assert np.all(np.abs(bound - cond) <= 8 * EPS * cond * (1 + cond))
        else:
            assert np.all(bound >= cond * (1 - slack))
            assert np.all(bound <= k * cond * (1 + slack))


def full_row_rank(rng, m, n, log_cond):
    """J = U diag(s) V^T (m, n) with singular values from 1 to 10^-log_cond."""
    s = np.logspace(0, -log_cond, m) if m > 1 else np.ones(1)
    return orthogonal(rng, m) @ np.diag(s) @ orthogonal(rng, n)[:m]


#: The sizes of every right-inverse case (one compile each).
SHAPES = ((1, 1), (1, 4), (2, 4), (3, 4), (3, 7), (4, 4))


@settings(max_examples=10, deadline=None)
@given(seeds, st.integers(0, 3))
def test_right_inverse_is_the_pseudo_inverse_at_full_row_rank(seed, log_cond):
    """x = J^T (J J^T + delta I)^-1 r against np.linalg.pinv(J) @ r.

    With J = U S V^T, x = V S / (S^2 + delta) U^T r while J^+ r = V S^-1 U^T r: each
    component differs by the relative delta / (s^2 + delta) <= delta / sigma_min^2 =
    (m + 1) eps trace(J J^T) / sigma_min^2 <= (m + 1) m eps cond(J)^2 (trace <= m
    sigma_max^2). Round-off adds the normal equations' error: forming J J^T costs
    n eps |J|^2 and its Cholesky solve k (3k + 1) eps |J J^T| (k = m), both relative
    to sigma_min^2, so a relative error <= ((m + 1) m + n + m (3m + 1)) eps cond(J)^2;
    pinv's own (SVD, order eps cond(J)) is covered by the factor 2. The residual
    |J x - r| obeys the same relative bound times |r|.
    """
    rng = np.random.default_rng(seed)
    for m, n in SHAPES:
        jac, rhs = full_row_rank(rng, m, n, log_cond), rng.standard_normal(m)
        x = np.asarray(right_inverse(jac, rhs))
        cond = np.linalg.cond(jac)
        relative = 2 * ((m + 1) * m + n + m * (3 * m + 1)) * EPS * cond**2
        expected = np.linalg.pinv(jac) @ rhs
        assert np.linalg.norm(x - expected) <= relative * np.linalg.norm(expected)
        assert np.linalg.norm(jac @ x - rhs) <= relative * np.linalg.norm(rhs)
        # Minimum norm: x = J^T y lies in the row space of J; its component along the
        # null space V[:, m:] is round-off of the product J^T y, |J| |y| n eps <= n eps
        # cond(J)^2 |x| (|y| <= |r| / sigma_min^2, |x| >= |r| / sigma_max).
        null = np.linalg.svd(jac)[2][m:]
        assert np.linalg.norm(null @ x) <= 2 * n * EPS * cond**2 * np.linalg.norm(x)


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_right_inverse_is_finite_and_damped_where_j_loses_rank(seed):
    """An exactly singular J (3, 4): integer rows with row 3 = row 1 + row 2, so J,
    J J^T and its trace are exact in floating point. Along a singular value s the
    result has the component s / (s^2 + delta) u^T r, and s / (s^2 + delta) <=
    1 / (2 sqrt(delta)) (AM-GM: s^2 + delta >= 2 s sqrt(delta)); at s = 0 it is 0.
    Hence |x| <= |r| / (2 sqrt(delta)), delta = (m + 1) eps trace(J J^T), for the
    exact regularized solve; its round-off moves delta by a relative amount below 1
    (the Gram matrix is exact, the Cholesky pivots err by m (3m + 1) eps |J J^T|
    absolute, about delta), hence the margin 2."""
    rng = np.random.default_rng(seed)
    rows = rng.integers(-3, 4, size=(2, 4))
    jac = np.vstack([rows, rows.sum(axis=0)]).astype(float)
    if not np.any(jac):
        jac[0, 0] = 1.0  # J = 0 would make delta = 0 (and x = 0/0): a single nonzero row
        jac[2, 0] = 1.0
    rhs = rng.standard_normal(3)
    x = np.asarray(right_inverse(jac, rhs))
    assert np.all(np.isfinite(x))
    delta = 4 * EPS * np.trace(jac @ jac.T)
    assert np.linalg.norm(x) <= 2 * np.linalg.norm(rhs) / (2 * np.sqrt(delta))


def rank_deficient_systems(rng, batch, k, ranks):
    """A = X X^T (batch, k, k) of rank r (X (k, r) of full column rank, r drawn from
    `ranks`, one row of X zero: an identically satisfied row), b = A z in its range,
    and z."""
    X = rng.standard_normal((batch, k, k))
    X = X * (np.arange(k) < rng.choice(ranks, batch)[:, None])[:, None, :]
    X[np.arange(batch), rng.integers(k, size=batch)] = 0.0
    A = X @ np.swapaxes(X, -1, -2)
    z = rng.standard_normal((batch, k))
    return X, A, (A @ z[..., None])[..., 0], z


def semidefinite_residual_bound(A, y, z):
    """|A y - b|_inf for the pivoted Cholesky solve (Higham, Accuracy and Stability,
    theorem 10.3 with |L||L^T| <= k max_i A_ii under diagonal pivoting): (3k + 1) k^2
    eps max_i A_ii |y|_inf from the factorization and substitutions, k^2 eps max_i A_ii
    |y|_inf from the dropped Schur complement (entries <= k eps max_i A_ii), and
    k eps |A| |z|_inf from rounding b = A z off the range of A."""
    k = A.shape[-1]
    scale = np.max(np.diagonal(A, axis1=-2, axis2=-1), axis=-1)
    y_size = np.abs(y).max(axis=-1)
    z_size = np.abs(z).max(axis=-1)
    return (3 * k + 2) * k**2 * EPS * scale * np.maximum(y_size, z_size) + k * EPS * scale * z_size


@settings(max_examples=20, deadline=None)
@given(seeds, st.integers(1, UNROLL_MAX))
@example(497589467, 6)  # failed in CI before the pivoting (another draw of the ranks)
def test_semidefinite_solve_solves_consistent_rank_deficient_systems(seed, k):
    """A = X X^T of rank r <= k and b = A z in its range: the result solves A y = b to
    the backward error of pivoted Cholesky (`semidefinite_residual_bound`, independent
    of cond(A)), and X^T y equals X^T of NumPy's least-squares solution (unique for
    consistent b). Exactly zero rows are dropped exactly."""
    rng = np.random.default_rng(seed)
    X, A, b, z = rank_deficient_systems(rng, 8, k, np.arange(k + 1))
    y = np.asarray(semidefinite(A, b))
    bound = semidefinite_residual_bound(A, y, z)
    for Ai, Xi, bi, yi, bound_i in zip(A, X, b, y, bound, strict=True):
        np.testing.assert_allclose(Ai @ yi, bi, rtol=0, atol=bound_i)
        assert np.all(yi[np.all(Ai == 0, axis=1)] == 0)
        # |X^T e|^2 = e^T A e <= |e| |A e| for e = y - reference, |A e| <= 2 k bound
        reference = np.linalg.lstsq(Ai, bi, rcond=None)[0]
        gap = np.linalg.norm(yi - reference)
        np.testing.assert_allclose(
            Xi.T @ yi, Xi.T @ reference, rtol=0, atol=np.sqrt(gap * 2 * k * bound_i) + bound_i
        )


def test_semidefinite_solve_is_stable_where_a_zero_pivot_rounds_above_the_tolerance():
    """Ranks k - 2 and k - 1 of k = UNROLL_MAX, many systems at once: without pivoting
    a pivot that is zero in exact arithmetic comes out a few eps above the drop
    tolerance in some of them, and its tiny square root spoils the solve by orders of
    magnitude beyond the bound; with diagonal pivoting every residual is within it."""
    k = UNROLL_MAX
    _, A, b, z = rank_deficient_systems(np.random.default_rng(0), 4096, k, [k - 2, k - 1])
    y = np.asarray(semidefinite(A, b))
    residual = np.abs(np.einsum("bij,bj->bi", A, y) - b).max(axis=-1)
    assert np.all(residual <= semidefinite_residual_bound(A, y, z))


@settings(max_examples=20, deadline=None)
@given(seeds, st.integers(1, 3), st.integers(0, 4))
def test_null_vector_spans_the_null_space(seed, m, log_cond):
    """J (m, m + 1) = U diag(s) V^T, s from 1 down to 10^-log_cond: v is the SVD's last
    right singular vector up to sign. Each cofactor is a sum of m! products of m
    entries, off by at most about 2 m m! eps |J|^m, while |c| = s_1 ... s_m (Cauchy-Binet):
    v is off by 4 m m! eps cond(J)^(m - 1) at most (the normalization at most doubles
    it). For m = 2 it is the cross product of the rows."""
    rng = np.random.default_rng(seed)
    s = np.logspace(0, -log_cond, m)
    u, v_basis = orthogonal(rng, m), orthogonal(rng, m + 1)
    jac = u @ np.hstack([np.diag(s), np.zeros((m, 1))]) @ v_basis.T
    v = np.asarray(null(jac))
    exact = v_basis[:, -1] * np.sign(v_basis[:, -1] @ v)
    bound = 4 * m * math.factorial(m) * EPS * (s[0] / s[-1]) ** (m - 1)
    assert np.linalg.norm(v - exact) <= bound
    assert abs(np.linalg.norm(v) - 1) <= (m + 2) * EPS
    if m == 2:
        cross = np.cross(jac[0], jac[1])
        assert np.linalg.norm(v - cross / np.linalg.norm(cross)) <= bound


def test_null_vector_is_zero_where_the_cofactors_vanish_and_rejects_other_shapes():
    """A zero row puts a zero factor in every product of every minor: c = 0 exactly, and
    v = 0 (not a division by zero)."""
    rng = np.random.default_rng(7)
    for m in (1, 2, 3):
        jac = rng.standard_normal((m, m + 1))
        jac[-1] = 0.0
        assert np.array_equal(np.asarray(null(jac)), np.zeros(m + 1))
    for shape in ((2, 4), (4, 5), (3, 3)):
        with pytest.raises(ValueError, match="m x \\(m \\+ 1\\)"):
            null_vector(np.ones(shape))
