"""Linear feedback under control-multiplicative noise: exact moments and expected cost.

For the system and cost of `DiscreteLQ` (Todorov 2005's model, the state fully
observed; the partially observed case is `reachkit.control.optimal.observed_lqg`),

    x_{k+1} = A_k x_k + B_k u_k + sum_i C_{k,i} u_k eps_{i,k} + xi_k,

and ANY affine feedback law u_k = -L_k x_k + l_k (optimal or not), the mean m_k and
second moment P_k = E[x_k x_k'] propagate exactly, without sampling. With the
augmented state z = [x; 1], Z_k = E[z z'] = [[P_k, m_k], [m_k', 1]], the control
u = G_k z, G_k = [-L_k, l_k], and M_k = [A_k - B_k L_k, B_k l_k] (nx, nx + 1):

    E[u_k u_k'] = U_k = G_k Z_k G_k',
    P_{k+1} = M_k Z_k M_k' + sum_i C_{k,i} U_k C_{k,i}' + Omega_k,
    m_{k+1} = M_k [m_k; 1],

because eps and xi are zero-mean, independent of x_k and of each other. The expected
cost is the sum of tr(Qz_k Z_k) + tr(R_k U_k), Qz_k = [[Q, -Q r], [-r'Q, r'Q r]]
the stage weight of z (no factor 1/2, as `DiscreteLQ`), plus the final tr(Qz_N Z_N).
For the optimal law it equals the Riccati cost-to-go E[V_0(x_0)].

References
----------
Todorov, E. (2005). Stochastic optimal control and estimation methods adapted to the
    noise characteristics of the sensorimotor system. Neural Computation 17, 1084-1108.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_finite, check_shape, check_symmetric_positive_definite
from .lqr import DiscreteLQ


def multiplicative_noise(B, sigma) -> Array:
    """The noise matrices C_i = sigma B e_i e_i' (i = 1..nu) of per-component
    control-multiplicative noise u_i (1 + sigma eps_i), `reachkit.sim.simulate`'s
    `noise`: B (nx, nu) -> (nu, nx, nu), or B (N, nx, nu) -> (N, nu, nx, nu).
    sigma: the noise's standard deviation relative to the control (>= 0, 1 = 100 %).

    Raises ValueError for B not of those shapes or sigma negative or not finite."""
    B = jnp.asarray(B, jnp.float64)
    if B.ndim not in (2, 3):
        raise ValueError(f"B must have shape (nx, nu) or (N, nx, nu), got {B.shape}")
    if not (np.ndim(sigma) == 0 and np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite scalar >= 0, got {sigma!r}")
    nu = B.shape[-1]
    # C[..., i, :, j] = sigma B[..., :, i] delta_ij
    return sigma * jnp.einsum("...ai,ij->...iaj", B, jnp.eye(nu))


class Moments(eqx.Module):
    """The exact moments of the closed loop of an affine law under the noise.

    mean (N + 1, nx) and cov (N + 1, nx, nx): E[x_k] and Cov[x_k]; control_mean
    (N, nu) and control_second (N, nu, nu): E[u_k] and E[u_k u_k']; cost (): the
    expected cost (no factor 1/2); control_energy (): E[sum_k u_k' u_k].
    """

    mean: Array
    cov: Array
    control_mean: Array
    control_second: Array
    cost: Array
    control_energy: Array


def _weight_of_z(Q: Array, r: Array) -> Array:
    """Qz = [[Q, -Q r], [-r'Q, r'Q r]] (nx + 1, nx + 1): (x - r)'Q(x - r) = z'Qz z."""
    Qr = Q @ r
    return jnp.block([[Q, -Qr[:, None]], [-Qr[None, :], (r @ Qr)[None, None]]])


def _second_moment(mean: Array, cov: Array) -> Array:
    """Z = E[z z'] = [[cov + m m', m], [m', 1]] (nx + 1, nx + 1) for z = [x; 1]."""
    P = cov + jnp.outer(mean, mean)
    return jnp.block([[P, mean[:, None]], [mean[None, :], jnp.ones((1, 1))]])


def _check_law(problem: DiscreteLQ, gains, feedforward, mean0, cov0) -> tuple[Array, ...]:
    N, nx = problem.horizon, problem.A.shape[-1]
    nu = problem.B.shape[-1]
    arrays = []
    for name, value, shape in (
        ("gains (L)", gains, (N, nu, nx)),
        ("feedforward (l)", jnp.zeros((N, nu)) if feedforward is None else feedforward, (N, nu)),
        ("mean0", mean0, (nx,)),
        ("cov0", jnp.zeros((nx, nx)) if cov0 is None else cov0, (nx, nx)),
    ):
        value = jnp.asarray(value, jnp.float64)
        check_shape(name, value, shape)
        check_finite(name, value)
        arrays.append(value)
    check_symmetric_positive_definite("cov0", arrays[-1], semi=True)
    return tuple(arrays)


def moments(problem: DiscreteLQ, gains, feedforward=None, mean0=None, cov0=None) -> Moments:
    """The exact moments and expected cost of u_k = -L_k x_k + l_k (module docstring).

    problem: a `DiscreteLQ` (its noise_matrices and noise_cov are the noise);
    gains L (N, nu, nx); feedforward l (N, nu), zero by default; mean0 (nx,) and cov0
    (nx, nx), symmetric PSD, the initial state's mean and covariance (a fixed x0:
    cov0 = 0, the default). Pure: jit, vmap and differentiate (`jax.grad` of `.cost`
    with respect to the gains is the optimality test of a law).

    Raises ValueError for a shape, a non-finite value or cov0 not symmetric PSD.
    """
    if mean0 is None:
        raise ValueError("give the initial state's mean mean0 (nx,)")
    return _moments(problem, *_check_law(problem, gains, feedforward, mean0, cov0))


@jax.jit
def _moments(problem: DiscreteLQ, L, l, mean0, cov0) -> Moments:
    def step(Z, stage):
        A, B, Q, R, r, C, Omega, L_k, l_k = stage
        G = jnp.concatenate([-L_k, l_k[:, None]], axis=1)
        M = jnp.concatenate([A - B @ L_k, (B @ l_k)[:, None]], axis=1)
        U = G @ Z @ G.T
        P = M @ Z @ M.T + jnp.einsum("iab,bc,idc->ad", C, U, C) + Omega
        m = M[:, :-1] @ Z[:-1, -1] + M[:, -1]
        P = 0.5 * (P + P.T)
        Z_next = _second_moment(m, P - jnp.outer(m, m))
        cost = jnp.trace(_weight_of_z(Q, r) @ Z) + jnp.trace(R @ U)
        return Z_next, (Z_next, G @ Z[:, -1], U, cost)

    Z0 = _second_moment(mean0, cov0)
    Z_N, (Z, u_mean, U, stage_costs) = jax.lax.scan(step, Z0, (*problem.stages(), L, l))
    Z = jnp.concatenate([Z0[None], Z])
    mean = Z[:, :-1, -1]
    cov = Z[:, :-1, :-1] - jnp.einsum("ka,kb->kab", mean, mean)
    final = jnp.trace(_weight_of_z(problem.Qf, problem.target[-1]) @ Z_N)
    energy = jnp.sum(jnp.trace(U, axis1=-2, axis2=-1))
    return Moments(mean, cov, u_mean, U, jnp.sum(stage_costs) + final, energy)


def expected_cost(problem: DiscreteLQ, gains, feedforward=None, mean0=None, cov0=None) -> Array:
    """The exact expected cost () of u_k = -L_k x_k + l_k: `moments(...).cost`."""
    return moments(problem, gains, feedforward, mean0, cov0).cost


class Rollouts(eqx.Module):
    """Sampled closed-loop trajectories: states (M, N + 1, nx), controls (M, N, nu),
    cost (M,) each rollout's realized cost (no factor 1/2)."""

    states: Array
    controls: Array
    cost: Array


def sample_rollouts(problem: DiscreteLQ, gains, feedforward, x0, key) -> Rollouts:
    """Monte Carlo rollouts of u_k = -L_k x_k + l_k under the problem's noise: eps
    standard normal (p per step), xi ~ N(0, Omega_k) (by its symmetric square root),
    one `lax.scan` per rollout, vmapped over the initial states x0 (M, nx).
    gains (N, nu, nx); feedforward (N, nu) or None; key: a JAX PRNG key.

    Raises ValueError for a shape or a non-finite value."""
    x0 = jnp.asarray(x0, jnp.float64)
    check_shape("x0 (M, nx)", x0, (None, problem.A.shape[-1]))
    L, l, _, _ = _check_law(problem, gains, feedforward, x0[0], None)
    p, nx = problem.noise_matrices.shape[1], problem.A.shape[-1]
    eps = jax.random.normal(key, (x0.shape[0], problem.horizon, p + nx))
    eigenvalues, vectors = jnp.linalg.eigh(problem.noise_cov)
    roots = vectors * jnp.sqrt(jnp.clip(eigenvalues, 0.0))[:, None, :]  # Omega^(1/2)
    return _sample(problem, L, l, roots, x0, eps)


@jax.jit
def _sample(problem: DiscreteLQ, L, l, roots, x0, eps) -> Rollouts:
    p = problem.noise_matrices.shape[1]

    def one(x_start, e_all):
        def step(x, stage):
            A, B, Q, R, r, C, root, L_k, l_k, e = stage
            u = -L_k @ x + l_k
            x_next = A @ x + B @ u + jnp.einsum("iab,b,i->a", C, u, e[:p]) + root @ e[p:]
            return x_next, (x_next, u, (x - r) @ Q @ (x - r) + u @ R @ u)

        stages = (*problem.stages()[:-1], roots, L, l, e_all)
        x_N, (xs, us, costs) = jax.lax.scan(step, x_start, stages)
        e_N = x_N - problem.target[-1]
        states = jnp.concatenate([x_start[None], xs])
        return states, us, jnp.sum(costs) + e_N @ problem.Qf @ e_N

    states, controls, cost = jax.vmap(one)(x0, eps)
    return Rollouts(states, controls, cost)
