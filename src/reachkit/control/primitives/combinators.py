"""Combinators of convergence points, Nori & Frezza 2005 eqs. (15)-(19).

K primitives converging to z_f^1, ..., z_f^K in R^p combine into one that converges
to z_f when the combinators lambda (K,) sum to one and weigh the points to z_f
(eq. (15)), i.e. when they solve the linear system of eq. (19),

    Lambda lambda = [z_f; 1],   Lambda = [z_f^1 ... z_f^K; 1 ... 1]   ((p + 1), K).

Every z_f has a solution iff Lambda has rank p + 1, i.e. the differences
z_f^k - z_f^K span R^p (the solvability condition (17) of Prop. 5); then K = p + 1
points give the unique lambda = Lambda^-1 [z_f; 1] and K > p + 1 points a family of
solutions, of which `affine_combinators` returns the one of minimum norm. The same
system with K < p + 1 affinely independent points (rank K) is the affine
combination of Prop. 7's vertices, mu of eq. (32) in the dynamics coordinates
theta (`parameter_invariant`): there it is solved in the least-squares sense and a
target outside the points' affine hull is refused by the rank test. One formula
covers the three cases: lambda = Lambda^+ [z_f; 1], the Moore-Penrose
pseudo-inverse, with the singular-value cutoff of reachkit's one rank test
(`reachkit._linalg`).

The rank of Lambda is the affine dimension of the points plus one
(`affine_dimension`); `check_solvability` refuses points that violate (17).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from numpy.typing import ArrayLike

from ..._linalg import numerical_rank, rank_rtol


def combinator_matrix(points: ArrayLike) -> Array:
    """Lambda = [z_f^1 ... z_f^K; 1 ... 1] ((p + 1), K) of eq. (19) for the
    points z_f^k, rows of `points` (K, p). Pure and jittable."""
    points = jnp.asarray(points, jnp.float64)
    if points.ndim != 2:
        raise ValueError(f"points must be (K, p), row k = z_f^k, got shape {points.shape}")
    return jnp.vstack([points.T, jnp.ones((1, points.shape[0]))])


def affine_combinators(points: ArrayLike, targets: ArrayLike) -> Array:
    """lambda = Lambda^+ [z_f; 1] (..., K), eq. (19), for points (K, p) and targets
    z_f (..., p) (one target (p,) or a batch): the combinators sum to one and weigh
    the points to z_f (eq. (15)).

    K = p + 1 points satisfying (17): the unique solution Lambda^-1 [z_f; 1];
    K > p + 1: the minimum-norm solution; rank Lambda = K < p + 1: the least-squares
    solution (exact when z_f lies in the points' affine hull). Pure and jittable
    (vmap over points too); the rank is not checked here (`check_solvability`).
    Units: those of z_f in the points, lambda dimensionless.

    Raises ValueError when the targets' last axis is not p.
    """
    lam = combinator_matrix(points)
    targets = jnp.asarray(targets, jnp.float64)
    p = lam.shape[0] - 1
    if targets.ndim < 1 or targets.shape[-1] != p:
        raise ValueError(f"targets must have shape ({p},) or (..., {p}), got {targets.shape}")
    rhs = jnp.concatenate([targets, jnp.ones(targets.shape[:-1] + (1,))], axis=-1)
    pseudo_inverse = jnp.linalg.pinv(lam, rtol=rank_rtol(lam.shape))
    if rhs.ndim == 1:
        return pseudo_inverse @ rhs
    return rhs @ pseudo_inverse.T


def affine_dimension(points: ArrayLike) -> int:
    """The dimension of the affine hull of the rows of `points` (K, p): rank Lambda - 1,
    by reachkit's one rank test (concrete values, not jittable). K - 1 when the
    points are affinely independent, p when they satisfy (17)."""
    return numerical_rank(combinator_matrix(points)) - 1


def check_solvability(points: ArrayLike) -> None:
    """Raise ValueError unless the K points (K, p) satisfy Prop. 5's solvability
    condition (17), so that eq. (19) has a solution for every target: K >= p + 1 and
    rank Lambda = p + 1."""
    K, p = jnp.shape(points)
    if K < p + 1:
        raise ValueError(
            f"{K} convergence points cannot reach a {p}-dimensional space: the combinator "
            f"system (15) [zf^1 ... zf^K; 1 ... 1] lambda = [zf; 1] is rank-deficient "
            f"(rank <= {K} < {p + 1} equations); with combinators that sum to one, Prop. 5 "
            f"needs K >= n + 1 = {p + 1} (Props. 1 and 8 bound any solution below by n)"
        )
    dimension = affine_dimension(points)
    if dimension < p:
        raise ValueError(
            f"the convergence points violate the solvability condition (17) of Prop. 5: "
            f"the differences zf^k - zf^K span a {dimension}-dimensional space, not R^{p} "
            f"as eq. (17) requires (the points are affinely dependent; [zf^k; 1] has rank "
            f"{dimension + 1} < {p + 1})"
        )
