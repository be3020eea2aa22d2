"""Optimal positioning of the convergence points (Nori-Frezza 2005, section 7).

With K = n + 1 motion primitives converging to z_f^1, ..., z_f^{n+1} in R^n, the
combinators that drive the system to z_f are unique (eq. 19):

    lambda(z_f) = Lambda^{-1} [z_f; 1],   Lambda = [[z_f^1 ... z_f^{n+1}], [1 ... 1]].

If primitive k actually converges to z_f^k + Delta_k, the system ends at
z_f + e with e = sum_k lambda_k(z_f) Delta_k (eq. 37). For targets z_f
independent of the i.i.d. zero-mean errors Delta_k (covariance Sigma_Delta),
E[e] = 0 and E[e e^T] = Sigma_Delta E[lambda^T lambda] (Prop. 9, eq. 38). Under
the normalisation |det Lambda^{-1}| = 1 (Note 11) and isotropic targets centred
at the origin, E[lambda^T lambda] is minimised by the regular simplex of eq. (39).

Conventions and choices (the seed is ambiguous on these):

- A placement is an array ``points`` of shape (n + 1, n): row k is z_f^k.
- Target distribution. Prop. 9 says "uniformly distributed on a unitary sphere";
  section 8 says the reachable set (l1 = l2 = 0.5) is a disk, i.e. the unit
  *ball*. We default to the uniform unit ball (``distribution="ball"``) and
  offer the sphere surface (``"sphere"``). Only the second moments enter the
  cost, and both are isotropic about the centre, so the optimal placement is the
  same for both and for any radius: the scale of the simplex is fixed by
  |det Lambda| = 1 alone; the distribution changes only the minimum cost.
- The factor L with L^T L = M in eq. (39) is the upper Cholesky factor of M;
  any other choice gives the same points up to an orthogonal transformation
  (Note 12).

These are NumPy functions: a placement is designed once, offline.

References
----------
F. Nori, R. Frezza, "Biologically inspired control of a kinematic chain using
the superposition of motion primitives", 2005: section 7, Note 11, Prop. 9,
eqs. (37)-(39), Notes 12-13, Appendix F; section 8 and Table 5.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .combinators import affine_combinators, check_solvability
from .combinators import combinator_matrix as any_combinator_matrix

Distribution = Literal["ball", "sphere"]

__all__ = [
    "PlacementInvariants",
    "combinator_matrix",
    "combinators",
    "convergence_error",
    "error_covariance",
    "expected_combinator_energy",
    "minimum_combinator_energy",
    "normalize_placement",
    "optimal_convergence_points",
    "placement_invariants",
    "random_placement",
    "same_up_to_orthogonal",
    "sample_targets",
    "table5_points",
    "target_second_moment",
]


# --------------------------------------------------------------------------- validation


def _check_dimension(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise TypeError(f"n must be an integer dimension, got {type(n).__name__}")
    if n < 1:
        raise ValueError(f"n must be >= 1 (dimension of z_f), got {n}")
    return int(n)


def _check_points(points: ArrayLike) -> NDArray[np.float64]:
    """A placement: finite array of shape (n + 1, n) with n >= 1."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] < 1 or p.shape[0] != p.shape[1] + 1:
        raise ValueError(
            f"points must have shape (n + 1, n) with n >= 1 (row k = z_f^k), got {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    return p


def _check_square(matrix: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    m = np.asarray(matrix, dtype=float)
    if m.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n}, {n}), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be finite")
    return m


# --------------------------------------------------------------------------- eqs. 19, 37


def combinator_matrix(points: ArrayLike) -> NDArray[np.float64]:
    """Lambda = [[z_f^1 ... z_f^{n+1}], [1 ... 1]], shape (n + 1, n + 1) (eq. 19).

    Invertible iff z_f^k - z_f^{n+1}, k = 1..n, is a basis of R^n (eq. 17).
    """
    return np.asarray(any_combinator_matrix(_check_points(points)))


def combinators(points: ArrayLike, targets: ArrayLike) -> NDArray[np.float64]:
    """Combinators lambda(z_f) = Lambda^{-1} [z_f; 1] (eq. 19); they sum to one.

    ``targets`` has shape (n,) or (batch, n); the result has shape (n + 1,) or
    (batch, n + 1) (`affine_combinators` on a placement). Raises ValueError if the
    points violate eq. (17) (`check_solvability`, reachkit's one rank test).
    """
    p = _check_points(points)
    n = p.shape[1]
    z = np.asarray(targets, dtype=float)
    if z.shape[-1:] != (n,) or z.ndim not in (1, 2):
        raise ValueError(f"targets must have shape ({n},) or (batch, {n}), got {z.shape}")
    check_solvability(p)
    return np.asarray(affine_combinators(p, z))


def convergence_error(weights: ArrayLike, errors: ArrayLike) -> NDArray[np.float64]:
    """Final-state error e = sum_k lambda_k Delta_k (eq. 37).

    ``weights`` (the combinators) has shape (K,) or (batch, K); ``errors`` (the
    convergence-point errors Delta_k as rows) has shape (K, n) or (batch, K, n).
    Returns e of shape (n,) or (batch, n).
    """
    w = np.asarray(weights, dtype=float)
    d = np.asarray(errors, dtype=float)
    if d.ndim != w.ndim + 1 or d.shape[:-1] != w.shape:
        raise ValueError(
            f"errors must have shape weights.shape + (n,) = {w.shape} + (n,), got {d.shape}"
        )
    return np.einsum("...k,...kn->...n", w, d)


# --------------------------------------------------------------------------- targets


def target_second_moment(
    n: int, *, radius: float = 1.0, distribution: Distribution = "ball"
) -> NDArray[np.float64]:
    """E[z z^T] for z uniform in the ball (r^2/(n+2) I) or on the sphere (r^2/n I)."""
    n = _check_dimension(n)
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if distribution == "ball":
        return radius**2 / (n + 2) * np.eye(n)
    if distribution == "sphere":
        return radius**2 / n * np.eye(n)
    raise ValueError(f"distribution must be 'ball' or 'sphere', got {distribution!r}")


def sample_targets(
    rng: np.random.Generator,
    n: int,
    size: int,
    *,
    radius: float = 1.0,
    distribution: Distribution = "ball",
) -> NDArray[np.float64]:
    """``size`` targets z_f of shape (size, n), uniform in the ball or on the sphere
    of ``radius`` centred at the origin (Prop. 9's z_f ~ U(S_0^1))."""
    n = _check_dimension(n)
    target_second_moment(n, radius=radius, distribution=distribution)  # validates
    g = rng.standard_normal((size, n))
    u = g / np.linalg.norm(g, axis=1, keepdims=True)
    if distribution == "ball":
        u *= rng.random((size, 1)) ** (1.0 / n)
    return radius * u


# --------------------------------------------------------------------------- eq. 38


def expected_combinator_energy(
    points: ArrayLike,
    *,
    target_mean: ArrayLike | None = None,
    target_second_moment: ArrayLike | None = None,
) -> float:
    """E[lambda^T lambda] over the targets, in closed form (Appendix F).

    lambda^T lambda is quadratic in z_f, so only the mean mu and the second moment
    S = E[z_f z_f^T] of the targets enter:

        E[lambda^T lambda] = tr(W S) + 2 w^T mu + c,   [z; 1] -> Lambda^{-T} Lambda^{-1},

    with W, w, c the blocks of Lambda^{-T} Lambda^{-1}. Equivalently (Appendix F)
    tr(D Cov) + (mu - z_c)^T D (mu - z_c) + 1/(n+1) with D = Lambda_hat^{-T} M
    Lambda_hat^{-1} and z_c the centroid of the points. Defaults: mu = 0 and the
    unit ball's S = I/(n+2).
    """
    lam = combinator_matrix(points)
    n = lam.shape[0] - 1
    mu = np.zeros(n) if target_mean is None else np.asarray(target_mean, dtype=float)
    if mu.shape != (n,):
        raise ValueError(f"target_mean must have shape ({n},), got {mu.shape}")
    if target_second_moment is None:
        s = np.eye(n) / (n + 2)
    else:
        s = _check_square(target_second_moment, n, "target_second_moment")
    inv = np.linalg.inv(lam)
    g = inv.T @ inv
    return float(np.trace(g[:n, :n] @ s) + 2.0 * g[:n, n] @ mu + g[n, n])


def error_covariance(
    points: ArrayLike,
    sigma_delta: ArrayLike,
    *,
    target_mean: ArrayLike | None = None,
    target_second_moment: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """E[e e^T] = Sigma_Delta E[lambda^T lambda] (Prop. 9, eq. 38), shape (n, n)."""
    p = _check_points(points)
    sigma = _check_square(sigma_delta, p.shape[1], "sigma_delta")
    energy = expected_combinator_energy(
        p, target_mean=target_mean, target_second_moment=target_second_moment
    )
    return sigma * energy


# --------------------------------------------------------------------------- eq. 39


def optimal_convergence_points(
    n: int, *, rotation: ArrayLike | None = None, center: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Minimum-variance convergence points (Prop. 9, eq. 39), shape (n + 1, n).

        z_f^k = (n+1)^{-1/(2n)} Q L^{-T} (M v^k - v),   k = 1..n+1,

    with v^k the canonical basis, v^{n+1} = 0, v = [1 ... 1]^T, M = I + v v^T,
    L^T L = M (we take L = upper Cholesky factor), Q = ``rotation`` (orthogonal,
    default I; Note 12) and a translation by ``center`` (default 0; Note 13).

    The points form a regular simplex centred at ``center`` with every edge
    sqrt(2) (n+1)^{-1/(2n)} and |det Lambda| = 1 (Note 11); D = Lambda_hat^{-T} M
    Lambda_hat^{-1} = (n+1)^{1/n} I (Appendix F). The placement does not depend
    on the radius of the target ball nor on ball vs sphere: only on |det Lambda|.
    """
    n = _check_dimension(n)
    v = np.ones(n)
    m = np.eye(n) + np.outer(v, v)
    upper = np.linalg.cholesky(m).T  # upper^T upper = M
    basis = np.vstack([np.eye(n), np.zeros((1, n))])  # rows v^1..v^n, v^{n+1} = 0
    # columns L^{-T}(M v^k - v) for k = 1..n+1
    cols = np.linalg.solve(upper.T, m @ basis.T - v[:, None])
    points = (n + 1) ** (-1.0 / (2 * n)) * cols.T
    if rotation is not None:
        q = _check_square(rotation, n, "rotation")
        if not np.allclose(q.T @ q, np.eye(n), atol=1e-9):
            raise ValueError("rotation must be orthogonal (Q^T Q = I)")
        points = points @ q.T
    if center is not None:
        c = np.asarray(center, dtype=float)
        if c.shape != (n,):
            raise ValueError(f"center must have shape ({n},), got {c.shape}")
        points = points + c
    return points


def minimum_combinator_energy(
    n: int, *, radius: float = 1.0, distribution: Distribution = "ball"
) -> float:
    """The minimum of E[lambda^T lambda] under |det Lambda| = 1 (Appendix F):

    sigma^2 n (n+1)^{1/n} + 1/(n+1), with E[z z^T] = sigma^2 I for the targets.
    """
    s = target_second_moment(n, radius=radius, distribution=distribution)
    return float(s[0, 0] * n * (n + 1) ** (1.0 / n) + 1.0 / (n + 1))


# --------------------------------------------------------------------------- baselines


def normalize_placement(points: ArrayLike) -> NDArray[np.float64]:
    """Scale a placement about its centroid so that |det Lambda^{-1}| = 1 (Note 11).

    |det Lambda| = |det Lambda_hat|, Lambda_hat = [z^k - z^{n+1}], scales as s^n.
    """
    p = _check_points(points)
    n = p.shape[1]
    check_solvability(p)
    det = abs(np.linalg.det(combinator_matrix(p)))
    c = p.mean(axis=0)
    return c + (p - c) * det ** (-1.0 / n)


def random_placement(
    rng: np.random.Generator, n: int, *, centroid_scale: float = 0.5
) -> NDArray[np.float64]:
    """A random placement with |det Lambda^{-1}| = 1: Gaussian points, rescaled
    about their centroid, then the centroid moved to N(0, centroid_scale^2 I)."""
    n = _check_dimension(n)
    p = normalize_placement(rng.standard_normal((n + 1, n)))
    return p - p.mean(axis=0) + centroid_scale * rng.standard_normal(n)


# --------------------------------------------------------------------------- Table 5


def table5_points() -> NDArray[np.float64]:
    """Table 5 of the seed as printed: three points z_f^k = [y_f^k, 0] in R^4,
    rows k = 1..3, for the planar arm with l1 = l2 = 0.5 (section 8)."""
    s = 3.0**-0.25
    return s * np.array(
        [
            [0.0, -np.sqrt(2.0 / 3.0), 0.0, 0.0],
            [-1.0 / np.sqrt(2.0), 1.0 / np.sqrt(6.0), 0.0, 0.0],
            [1.0 / np.sqrt(2.0), 1.0 / np.sqrt(6.0), 0.0, 0.0],
        ]
    )


class PlacementInvariants(NamedTuple):
    """Invariants of a point set under orthogonal maps about the origin."""

    distances: NDArray[np.float64]  # sorted pairwise distances
    norms: NDArray[np.float64]  # sorted distances of the points from the origin
    centroid_norm: float  # distance of the centroid from the origin
    volume: float  # |det Lambda| (the Gram volume of Lambda_hat's columns)


def placement_invariants(points: ArrayLike) -> PlacementInvariants:
    """Orthogonal invariants of K points in R^d (rows), K - 1 <= d.

    ``volume`` is sqrt(det(Lambda_hat^T Lambda_hat)), Lambda_hat = [z^k - z^K],
    which equals |det Lambda| when d = K - 1 and is unchanged when the points are
    embedded in a larger space (e.g. Table 5's [y, 0] in R^4).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[0] < 2 or p.shape[0] - 1 > p.shape[1]:
        raise ValueError(f"points must have shape (K, d) with 2 <= K <= d + 1, got {p.shape}")
    i, j = np.triu_indices(p.shape[0], k=1)
    distances = np.sort(np.linalg.norm(p[i] - p[j], axis=1))
    edges = (p[:-1] - p[-1]).T
    volume = float(np.sqrt(max(np.linalg.det(edges.T @ edges), 0.0)))
    return PlacementInvariants(
        distances=distances,
        norms=np.sort(np.linalg.norm(p, axis=1)),
        centroid_norm=float(np.linalg.norm(p.mean(axis=0))),
        volume=volume,
    )


def same_up_to_orthogonal(a: ArrayLike, b: ArrayLike, *, atol: float = 1e-9) -> bool:
    """True when two point sets (rows, in correspondence up to order) have equal
    orthogonal invariants within ``atol``: sorted pairwise distances, sorted
    norms, centroid distance from the origin and |det Lambda|.

    The sets may live in spaces of different dimension (the smaller is compared
    as embedded in the larger, e.g. R^2 in R^4 with zero velocities).
    """
    ia, ib = placement_invariants(a), placement_invariants(b)
    if ia.distances.shape != ib.distances.shape:
        return False
    return bool(
        np.allclose(ia.distances, ib.distances, rtol=0.0, atol=atol)
        and np.allclose(ia.norms, ib.norms, rtol=0.0, atol=atol)
        and abs(ia.centroid_norm - ib.centroid_norm) <= atol
        and abs(ia.volume - ib.volume) <= atol
    )
