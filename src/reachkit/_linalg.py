"""The one numerical rank test of reachkit.

Every rank decision (solvability of the combinator system, affine independence of
convergence points or of dynamics, controllability, invertibility of Appendix D's
matrix) counts the singular values of a matrix A (m, n) above one tolerance,

    tol(A) = sigma_max(A) * max(m, n) * eps,        eps = 2.2e-16 (float64),

NumPy's `matrix_rank` default (also MATLAB's `rank`). The bound behind it: the
computed singular values of A are the exact singular values of some A + E with
|E|_2 <= c max(m, n) eps |A|_2 (backward stability of the SVD, Golub & Van Loan,
Matrix Computations, 4th ed., section 8.6), and by Weyl's inequality every singular
value moves by at most |E|_2: a computed singular value below tol(A) is
indistinguishable from zero at working precision. The test is relative (it does not
change when A is scaled) and treats A as exact data: a matrix that carries larger
errors than its own rounding (e.g. a matrix computed through a matrix exponential)
is rank deficient up to those errors, which the caller states as `atol`.

These functions act on concrete arrays (NumPy); rank decisions validate inputs at
the public boundary, outside `jit`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def rank_rtol(shape: tuple[int, ...]) -> float:
    """max(m, n) * eps: the tolerance of the rank test relative to sigma_max, for a
    matrix of `shape` (m, n) (also the cutoff of a pseudo-inverse that must agree
    with the rank test)."""
    return max(shape) * float(np.finfo(float).eps)


def singular_value_rank(
    singular_values: ArrayLike, shape: tuple[int, int], *, atol: float = 0.0
) -> int:
    """The number of singular values of a matrix of `shape` (m, n) above
    sigma_max * max(m, n) * eps + atol (module docstring).

    `singular_values` are those of the matrix (any order, e.g. from
    `np.linalg.svd`), for callers that need them besides the rank. atol >= 0: a bound
    on the 2-norm error of the matrix as data (e.g. a matrix computed through a matrix
    exponential); by Weyl's inequality each singular value moves by at most that.
    Raises ValueError for a negative or non-finite atol.
    """
    if not (np.ndim(atol) == 0 and np.isfinite(atol) and atol >= 0):
        raise ValueError(f"atol must be a finite bound >= 0, got {atol!r}")
    singular = np.asarray(singular_values, dtype=float)
    if singular.ndim != 1 or len(shape) != 2 or singular.size > min(shape):
        raise ValueError(
            f"need the singular values (at most min(m, n),) of a matrix of shape (m, n), "
            f"got {singular.shape} values for shape {tuple(shape)}"
        )
    if singular.size == 0:
        return 0
    tolerance = singular.max() * rank_rtol(shape) + atol
    return int(np.sum(singular > tolerance))


def numerical_rank(matrix: ArrayLike) -> int:
    """The numerical rank of `matrix` (m, n): its singular values above
    sigma_max * max(m, n) * eps (module docstring); equal to `np.linalg.matrix_rank`.

    Raises ValueError for a matrix that is not 2-D or not finite.
    """
    A = np.asarray(matrix, dtype=float)
    if A.ndim != 2:
        raise ValueError(f"the rank test needs a matrix (m, n), got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"the rank test needs a finite matrix, got {A.tolist()}")
    if A.size == 0:
        return 0
    return singular_value_rank(np.linalg.svd(A, compute_uv=False), A.shape)
