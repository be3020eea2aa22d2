"""Time-scaled motion primitives for the double integrator and kinematic chains
(Nori & Frezza 2005, section 5.2, Prop. 6, eq. (30); proof in Appendix D, eqs. (62)-(63)).

Time scaling of the double integrator qdd = v (eq. (29)), z = [q, qd] (n = 2 nq): if
v(s), s in [0, T], drives q(s) from [q_i, qd_i], then alpha^2 v(alpha t), t in
[0, T / alpha], drives q(alpha t) from [q_i, alpha qd_i] (its velocity is alpha qd).
Applied to the two-point gains of eq. (22), v = H1(t) z0 + H2(t) zf with the columns
split as H = [H_q, H_qd], this gives eq. (62):

    v(t) = [alpha^2 H1_q(alpha t), alpha H1_qd(alpha t)] z0
         + [alpha^2 H2_q(alpha t), alpha H2_qd(alpha t)] zf,   t in [0, T / alpha],

which drives z0 to zf in T / alpha. Appendix D builds K = n + 2 primitives with fixed
scales alpha_k (independent of the task and of alpha):

    phi^k(z0, z, t) = [alpha_k^2 H1_q(t), alpha_k H1_qd(t)] z0
                    + [alpha_k^2 H2_q(t), alpha_k H2_qd(t)] zf^k,       k = 1 .. n + 2,

and evaluates them at the scaled time alpha t, eq. (63):

    v(t) = sum_k lambda_k(zf, alpha) phi^k(z0, z, alpha t).

Expanding (63) and matching it with (62) term by term (q0, qd0, q_f, qd_f each multiply
one gain block) gives the n + 2 linear conditions of Appendix D's matrix equation

    [ alpha_1^2       ...  alpha_K^2       ]          [ alpha^2     ]
    [ alpha_1         ...  alpha_K         ] lambda = [ alpha       ]
    [ alpha_1^2 q_f^1 ...  alpha_K^2 q_f^K ]          [ alpha^2 q_f ]
    [ alpha_1 qd_f^1  ...  alpha_K qd_f^K  ]          [ alpha qd_f  ]

(the matrix must be invertible). The seed's choice: alpha_1 = ... = alpha_{n+1} = 1,
alpha_{n+2} = 2, zf^k = e_k for k <= n, zf^{n+1} = zf^{n+2} = 0; its determinant is
det [[1, 4], [1, 2]] = -2 (up to sign), so it is invertible for every n.

Consistency with the seed: the printed relations (62), (63) and the matrix equation
are mutually consistent and are implemented as printed. Only typos in the prose of
Appendix D were corrected: "from [q_i; q_i] to [q_f; q_f]" below (62) means from
[q_0; qd_0] to [q_f; qd_f], and "to [q_i; qd_f]" means to [q_f; qd_f]. Note that the
lambda_k do not sum to one (sum_k lambda_k alpha_k^2 = alpha^2 instead), so the chain
torque is formed as u = M(q) v + C qd + N (section 5.1, eq. (28)) rather than as
sum_k lambda_k Phi^k; Appendix D's "adding one primitive so as to force the sum of the
combinators to be one" is the zero primitive Phi^0 = C qd + N with weight
1 - sum_k lambda_k, which `chain_primitives` / `chain_combinators` expose.

Only the feedforward primitives (eq. (23)) are time-scaled here: the state z is
accepted for the signature of eq. (63) but unused (no feedback term G(z - z_d)).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._validate import check_finite, check_shape, is_concrete
from ..plants.chain import Chain
from .lq import AbstractFixedFinalState, integrator_chain


def seed_time_scales(n: int) -> Array:
    """Appendix D's scales alpha_1 = ... = alpha_{n+1} = 1, alpha_{n+2} = 2, (n + 2,)."""
    return jnp.concatenate([jnp.ones(n + 1), jnp.array([2.0])])


def seed_convergence_points(n: int) -> Array:
    """Appendix D's points zf^k = e_k (k <= n), zf^{n+1} = zf^{n+2} = 0, (n + 2, n)."""
    return jnp.vstack([jnp.eye(n), jnp.zeros((2, n))])


def time_scaled_combinator_matrix(scales: Array, convergence_points: Array) -> Array:
    """The (n + 2, K) matrix of Appendix D, rows [alpha_k^2; alpha_k; alpha_k^2 q_f^k;
    alpha_k qd_f^k], for scales (K,) and points zf^k = [q_f^k, qd_f^k] (K, n)."""
    scales = jnp.asarray(scales, jnp.float64)
    points = jnp.asarray(convergence_points, jnp.float64)
    nq = points.shape[1] // 2
    return jnp.vstack(
        [
            scales**2,
            scales,
            (scales[:, None] ** 2 * points[:, :nq]).T,
            (scales[:, None] * points[:, nq:]).T,
        ]
    )


def combinator_rhs(zf: Array, alpha: Array) -> Array:
    """The right-hand side [alpha^2; alpha; alpha^2 q_f; alpha qd_f] (n + 2,)."""
    zf = jnp.asarray(zf, jnp.float64)
    nq = zf.shape[0] // 2
    return jnp.concatenate([jnp.stack([alpha**2, alpha]), alpha**2 * zf[:nq], alpha * zf[nq:]])


def check_time_scaled_choice(scales, convergence_points, *, rcond: float = 1e-10) -> None:
    """Raise ValueError unless Appendix D's matrix is square and invertible."""
    scales = np.asarray(scales, dtype=float)
    points = np.asarray(convergence_points, dtype=float)
    if points.ndim != 2 or points.shape[1] % 2:
        raise ValueError(f"convergence points must be (K, 2 nq), got shape {points.shape}")
    n = points.shape[1]
    if scales.shape != (points.shape[0],):
        raise ValueError(
            f"need one scale alpha_k per convergence point: {scales.shape} scales for "
            f"{points.shape[0]} points"
        )
    if points.shape[0] != n + 2:
        raise ValueError(
            f"Appendix D needs K = n + 2 = {n + 2} time-scaled primitives for n = {n}, "
            f"got {points.shape[0]}"
        )
    if not np.all(np.isfinite(scales)) or not np.all(scales > 0):
        raise ValueError(f"the scales alpha_k must be finite and > 0, got {scales.tolist()}")
    matrix = np.asarray(time_scaled_combinator_matrix(scales, points))
    singular = np.linalg.svd(matrix, compute_uv=False)
    if singular.min() <= rcond * singular.max():
        raise ValueError(
            "the time-scaled combinator matrix of Appendix D "
            "[alpha_k^2; alpha_k; alpha_k^2 q_f^k; alpha_k qd_f^k] is singular "
            f"(singular values {singular.tolist()}): choose the alpha_k and zf^k so that "
            "it is invertible, e.g. alpha = (1, ..., 1, 2) with zf^k = e_k, 0, 0"
        )


def time_scaled_combinators(zf: Array, alpha: Array, scales: Array, convergence_points: Array):
    """lambda(zf, alpha) (K,) solving Appendix D's matrix equation. Pure and jittable;
    no check of invertibility (see `check_time_scaled_choice`)."""
    matrix = time_scaled_combinator_matrix(scales, convergence_points)
    return jnp.linalg.solve(matrix, combinator_rhs(zf, jnp.asarray(alpha, jnp.float64)))


def _scale_columns(H: Array, scale: Array, nq: int) -> Array:
    """[scale^2 H_q, scale H_qd] for H (m, 2 nq) and a scalar scale."""
    return jnp.concatenate([scale**2 * H[:, :nq], scale * H[:, nq:]], axis=1)


class TimeScaledPrimitives(eqx.Module):
    """The n + 2 time-scaled primitives phi^k of Appendix D for the double integrator.

    Parameters
    ----------
    problem: a two-point reaching problem on the double integrator (29) with state
        [q, qd] (e.g. `minimum_energy(*integrator_chain(2, nq), T)` or `MinimumJerk`);
        its gains H1, H2 of eq. (22) are those of the unscaled primitives on [0, T].
    scales: (n + 2,) alpha_k > 0; default `seed_time_scales(n)`.
    convergence_points: (n + 2, n) zf^k; default `seed_convergence_points(n)`.

    Raises
    ------
    ValueError: a problem not on (29), wrong shapes, K != n + 2, or a singular
        combinator matrix.
    """

    problem: AbstractFixedFinalState
    scales: Array
    convergence_points: Array
    nq: int = eqx.field(static=True)

    def __init__(self, problem: AbstractFixedFinalState, scales=None, convergence_points=None):
        n = problem.A.shape[0]
        if n % 2:
            raise ValueError(f"the double integrator has an even state dimension, got {n}")
        nq = n // 2
        A, B = integrator_chain(2, nq)
        check_shape("problem.B", problem.B, (n, nq))
        if is_concrete(problem.A, problem.B) and not (
            np.allclose(problem.A, A) and np.allclose(problem.B, B)
        ):
            raise ValueError("the problem must be posed on the double integrator (29)")
        scales = seed_time_scales(n) if scales is None else jnp.asarray(scales, jnp.float64)
        points = (
            seed_convergence_points(n)
            if convergence_points is None
            else jnp.asarray(convergence_points, jnp.float64)
        )
        check_shape("convergence_points", points, (None, n))
        check_finite("convergence_points", points)
        if is_concrete(scales, points):
            check_time_scaled_choice(scales, points)
        self.problem, self.scales, self.convergence_points, self.nq = problem, scales, points, nq

    @property
    def T(self) -> Array:
        """The unscaled movement time T; the scaled movement lasts T / alpha."""
        return self.problem.T

    def primitives(self, z0: Array, z: Array, t: Array) -> Array:
        """phi^k(z0, z, t) (K, nq) of Appendix D (z unused: feedforward primitives)."""
        H1, H2 = self.problem.gains(t)
        first = jnp.stack([_scale_columns(H1, a, self.nq) @ z0 for a in self.scales])
        second = jnp.stack(
            [
                _scale_columns(H2, a, self.nq) @ zk
                for a, zk in zip(self.scales, self.convergence_points, strict=True)
            ]
        )
        return first + second

    def combinators(self, zf: Array, alpha: Array) -> Array:
        """lambda(zf, alpha) (K,) of Appendix D's matrix equation."""
        return time_scaled_combinators(zf, alpha, self.scales, self.convergence_points)

    def control(self, z0: Array, z: Array, t: Array, zf: Array, alpha: Array) -> Array:
        """v(t) = sum_k lambda_k(zf, alpha) phi^k(z0, z, alpha t) (nq,), eq. (63);
        reaches zf at t = T / alpha."""
        return self.combinators(zf, alpha) @ self.primitives(z0, z, alpha * t)

    def scaled_direct(self, z0: Array, zf: Array, t: Array, alpha: Array) -> Array:
        """Eq. (62): [a^2 H1_q(a t), a H1_qd(a t)] z0 + [a^2 H2_q(a t), a H2_qd(a t)] zf."""
        H1, H2 = self.problem.gains(alpha * t)
        return _scale_columns(H1, alpha, self.nq) @ z0 + _scale_columns(H2, alpha, self.nq) @ zf

    def chain_combinators(self, zf: Array, alpha: Array) -> Array:
        """[lambda_1 .. lambda_K, 1 - sum_k lambda_k] (K + 1,), weights that sum to one
        for `chain_primitives` (Appendix D's extra primitive)."""
        lam = self.combinators(zf, alpha)
        return jnp.append(lam, 1.0 - jnp.sum(lam))

    def chain_primitives(self, model: Chain, x0: Array, x: Array, t: Array) -> Array:
        """Phi^k = M(q) phi^k(x0, x, t) + C qd + N (K + 1, nq) [N m], with the extra
        primitive Phi^{K+1} = C qd + N (phi = 0) last; eq. (30) is
        u = chain_combinators(xf, alpha) @ chain_primitives(model, x0, x, alpha t)."""
        q, qd = x[: self.nq], x[self.nq :]
        phi = jnp.vstack([self.primitives(x0, x, t), jnp.zeros((1, self.nq))])
        return phi @ model.mass_matrix(q).T + model.bias(q, qd)

    def chain_control(
        self, model: Chain, x0: Array, x: Array, t: Array, xf: Array, alpha: Array
    ) -> Array:
        """u = M(q) v + C qd + N (nq,), v of eq. (63): reaches xf at T / alpha, eq. (30)."""
        q, qd = x[: self.nq], x[self.nq :]
        return model.mass_matrix(q) @ self.control(x0, x, t, xf, alpha) + model.bias(q, qd)


__all__ = [
    "TimeScaledPrimitives",
    "check_time_scaled_choice",
    "time_scaled_combinator_matrix",
    "combinator_rhs",
    "seed_convergence_points",
    "seed_time_scales",
    "time_scaled_combinators",
]
