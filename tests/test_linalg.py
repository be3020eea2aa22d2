"""The one rank test (reachkit._linalg): against NumPy's matrix_rank on random
low-rank matrices, its scale invariance, and the tolerance it states."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit._linalg import numerical_rank, rank_rtol, singular_value_rank

EPS = np.finfo(float).eps


@st.composite
def low_rank_matrices(draw):
    """(A, r): A = L R (m, n) with L (m, r), R (r, n) standard normal, r <= min(m, n),
    scaled by 10^e so that the test sees matrices of every magnitude."""
    m, n = draw(st.integers(1, 7)), draw(st.integers(1, 7))
    r = draw(st.integers(0, min(m, n)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = 10.0 ** draw(st.integers(-8, 8))
    return scale * rng.standard_normal((m, r)) @ rng.standard_normal((r, n)), r


@settings(max_examples=300, deadline=None)
@given(low_rank_matrices())
def test_rank_equals_numpy_matrix_rank_on_random_low_rank_matrices(case):
    A, r = case
    assert numerical_rank(A) == np.linalg.matrix_rank(A)
    # generic factors: the product has the rank of its factors, however it is scaled
    assert numerical_rank(A) == r


@settings(max_examples=100, deadline=None)
@given(low_rank_matrices(), st.floats(1e-6, 1e6))
def test_rank_is_invariant_under_scaling_and_transposition(case, scale):
    A, _ = case
    assert numerical_rank(scale * A) == numerical_rank(A) == numerical_rank(A.T)


@pytest.mark.parametrize(("m", "n"), [(3, 3), (5, 2), (2, 6)])
def test_a_singular_value_counts_above_sigma_max_max_mn_eps_only(m, n):
    # A = U diag(1, ..., 1, s) V^T: its last singular value s is counted iff
    # s > 1 * max(m, n) * eps, the stated tolerance.
    rng = np.random.default_rng(0)
    U, _ = np.linalg.qr(rng.standard_normal((m, m)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    k = min(m, n)
    tolerance = max(m, n) * EPS
    assert rank_rtol((m, n)) == tolerance
    for factor, expected in ((100.0, k), (0.01, k - 1)):
        singular = np.ones(k)
        singular[-1] = factor * tolerance
        A = U[:, :k] @ np.diag(singular) @ V[:, :k].T
        assert numerical_rank(A) == expected
        assert singular_value_rank(singular, (m, n)) == expected


def test_zero_and_empty_matrices_have_rank_zero():
    assert numerical_rank(np.zeros((3, 2))) == 0
    assert numerical_rank(np.zeros((0, 4))) == 0
    assert singular_value_rank([], (0, 4)) == 0


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match=r"matrix \(m, n\)"):
        numerical_rank(np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        numerical_rank([[1.0, np.nan]])
    with pytest.raises(ValueError, match="at most min"):
        singular_value_rank([1.0, 1.0, 1.0], (2, 5))
    for atol in (-1e-3, np.inf, np.nan):
        with pytest.raises(ValueError, match="atol"):
            singular_value_rank([1.0], (1, 1), atol=atol)


@pytest.mark.parametrize("atol", [1e-10, 1e-3, 0.5])
def test_atol_raises_the_threshold_by_the_stated_data_error(atol):
    # Singular values just above and just below sigma_max * max(m, n) * eps + atol.
    threshold = 1.0 * rank_rtol((4, 4)) + atol
    singular = np.array([1.0, 2.0 * threshold, 1.01 * threshold, 0.99 * threshold])
    assert singular_value_rank(singular, (4, 4), atol=atol) == 3
    assert singular_value_rank(singular, (4, 4)) == 4
