"""Partially observed LQG with control- and state-dependent noise (Todorov 2005).

The system, sensory feedback, estimator and controller of Todorov (2005):

    x_{t+1}    = A x_t + B u_t + xi_t + sum_i eps_t^i C_i u_t,
    y_t        = H x_t + omega_t + sum_j epsd_t^j D_j x_t,
    xhat_{t+1} = A xhat_t + B u_t + K_t (y_t - H xhat_t) + eta_t,
    u_t        = -L_t xhat_t,
    J = E[ sum_{t<N} (x_t' Q_t x_t + u_t' R_t u_t) + x_N' Q_f x_N ]   (no factor 1/2),

all matrices time-varying (index t omitted), eps and epsd independent standard normal
(p and q of them per step), xi ~ N(0, Omega^xi) (`DiscreteLQ.noise_cov`),
omega ~ N(0, Omega^omega), eta ~ N(0, Omega^eta) (internal noise), all independent;
x_0 ~ N(m_0, Sigma_0) and xhat_0 = m_0. The controller sees only xhat (a predictor:
xhat_t uses y_0 .. y_{t-1}). DiscreteLQ's target must be zero: the model regulates to
the origin (shift the state to reach another point).

Derivation (the paper's controller and estimator, re-derived in our notation). With the
estimation error e = x - xhat,

    e_{t+1} = (A - K H) e - K omega - K sum_j epsd^j D_j x + xi - eta + sum_i eps^i C_i u.

Controller for fixed K (backward). Suppose v_{t+1}(x, e) = x' S^x x + e' S^e e + s.
Then E[v_{t+1}] + x'Q x + u'R u = u' M u + 2 u' B' S^x A x + x'(Q + A'S^x A +
sum_j D_j' K' S^e K D_j) x + e'(A - KH)' S^e (A - KH) e + const, with
M = R + B' S^x B + sum_i C_i' (S^x + S^e) C_i. With L = M^-1 B' S^x A and u = -L xhat =
-L (x - e) the cross terms x'e cancel (L' M L = A' S^x B L), so v_t keeps the form:

    L_t   = M_t^-1 B' S^x_{t+1} A,
    S^x_t = Q + A' S^x_{t+1} (A - B L_t) + sum_j D_j' K_t' S^e_{t+1} K_t D_j,
    S^e_t = A' S^x_{t+1} B L_t + (A - K_t H)' S^e_{t+1} (A - K_t H),
    s_t   = s_{t+1} + tr(S^x_{t+1} Omega^xi)
            + tr(S^e_{t+1} (Omega^xi + Omega^eta + K_t Omega^omega K_t')),

S^x_N = Q_f, S^e_N = 0, s_N = 0, and v_0 is the EXACT cost of the pair (L, K) for any K:
J = m_0' S^x_0 m_0 + tr((S^x_0 + S^e_0) Sigma_0) + s_0. L_t minimizes the expected
cost-to-go among laws of xhat when E[e_t xhat_t'] = 0 (the estimator is unbiased).

Filter for fixed L (forward). From the joint second moments at t (E[e e'] = Sigma^e,
E[x x'] = P^x; second moments, not covariances, because the multiplicative noise acts
on the whole state), the gain minimizing E[e_{t+1} e_{t+1}'] is

    K_t = A Sigma^e H' (H Sigma^e H' + Omega^omega + sum_j D_j P^x D_j')^-1,

which also makes E[xhat_{t+1} e_{t+1}'] = (A - B L) E[xhat e'] (A - K H)' - Omega^eta.

Algorithm (Todorov's coordinate descent): from the fully observed Riccati gains L^0
(`DiscreteLQ.solve`), alternate K^i = filter(L^{i-1}), L^i = controller(K^i), until the
exact cost J(L^i, K^i) changes by at most `tolerance` relative. Without control- or
state-dependent noise (C = D = 0) the filter is the Kalman predictor, independent of L,
the controller is the LQR law, and the loop stops after two iterations (the separation
principle). What holds in general:

- with Omega^eta = 0, K = filter(L) makes the estimator unbiased under L
  (E[xhat_t e_t'] = 0 for every t), and for L = controller(K) completing the square
  gives J(L', K) - J(L, K) = sum_t E[xhat' (L - L')' M (L - L') xhat] >= 0 for every
  L' under which K is unbiased: the controller half-step never raises J, and a fixed
  point is stationary in L;
- the filter half-step minimizes each E[e_{t+1} e_{t+1}'] given the past: a descent
  step on every random problem of the tests, but not a theorem;
- with internal noise the estimator is biased (E[xhat e'] is driven by -Omega^eta),
  the controller half-step can raise J slightly and the fixed point is not stationary
  in L (the pitfall that Damiano et al. 2023 point out).

`costs` and `filter_costs` record J after each half-step, and `observed_moments`
computes J of any pair independently, by exact propagation of the joint second moment
of w = [x; xhat]:

    w_{t+1} = F_t w_t + noise,  F_t = [[A, -B L], [K H, A - B L - K H]],
    W_{t+1} = F W F' + [[sum_i C_i U C_i' + Omega^xi, 0],
                        [0, K (Omega^omega + sum_j D_j W^x D_j') K' + Omega^eta]],

U = L W^xhat L' = E[u u'], W^x and W^xhat the diagonal blocks of W; the stage cost is
tr(Q W^x) + tr(R U).

Why our own code: python-control's `lqe`/`dlqe` and `lqg` are the additive-noise,
infinite-horizon separation case; no maintained package implements Todorov's
alternation with multiplicative noise. The recursions are a few `lax.scan`s, so they
jit, vmap and differentiate.

Units are the plant's (x in the state's units, u in the control's, y in the sensor's).

References
----------
Todorov, E. (2005). Stochastic optimal control and estimation methods adapted to the
    noise characteristics of the sensorimotor system. Neural Computation 17, 1084-1108.
Damiano, F., et al. (2023). Stochastic optimal control and estimation with
    multiplicative and internal noise. NeurIPS 2023.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jax import Array

from ..._validate import check_finite, check_shape, check_symmetric_positive_definite, is_concrete
from .lqr import DiscreteLQ, _stack


class PartiallyObservedLQ(eqx.Module):
    """A `DiscreteLQ` (dynamics, cost, control-multiplicative noise C_i, process noise
    Omega^xi) observed through noisy sensory feedback (the module docstring's model).

    Parameters
    ----------
    lq: a `DiscreteLQ` with zero target.
    H: (ny, nx) or (N, ny, nx), the observation matrix.
    observation_cov: Omega^omega, (ny, ny) or (N, ny, ny), symmetric positive definite.
    state_noise_matrices: D, (q, ny, nx) or (N, q, ny, nx): state-dependent observation
        noise sum_j epsd_j D_j x; none by default.
    internal_cov: Omega^eta, (nx, nx) or (N, nx, nx), symmetric PSD, of the estimator's
        internal noise; zero by default.

    Raises
    ------
    TypeError: lq not a `DiscreteLQ`.
    ValueError: a nonzero target, a shape, a non-finite value, Omega^omega not SPD or
        Omega^eta not symmetric PSD.
    """

    lq: DiscreteLQ
    H: Array
    observation_cov: Array
    state_noise_matrices: Array
    internal_cov: Array

    def __init__(self, lq, H, observation_cov, *, state_noise_matrices=None, internal_cov=None):
        if not isinstance(lq, DiscreteLQ):
            raise TypeError(f"lq must be a DiscreteLQ, got {type(lq).__name__}")
        if is_concrete(lq.target) and np.any(np.asarray(lq.target) != 0):
            raise ValueError(
                "the partially observed model regulates to the origin: lq's target must be "
                "zero (shift the state to reach another point)"
            )
        N, nx = lq.horizon, lq.A.shape[-1]
        H0 = np.shape(H)
        if len(H0) not in (2, 3) or H0[-1] != nx:
            raise ValueError(f"H must have shape (ny, {nx}) or (N, ny, {nx}), got {H0}")
        ny = H0[-2]
        self.lq = lq
        self.H = _stack("H", H, (ny, nx), N)
        self.observation_cov = _stack("observation_cov (Omega^omega)", observation_cov, (ny, ny), N)
        D = jnp.zeros((0, ny, nx)) if state_noise_matrices is None else state_noise_matrices
        q = np.shape(D)[-3] if np.ndim(D) >= 3 else 0
        self.state_noise_matrices = _stack("state_noise_matrices (D_j)", D, (q, ny, nx), N)
        eta = jnp.zeros((nx, nx)) if internal_cov is None else internal_cov
        self.internal_cov = _stack("internal_cov (Omega^eta)", eta, (nx, nx), N)
        check_symmetric_positive_definite("observation_cov (Omega^omega)", self.observation_cov)
        check_symmetric_positive_definite("internal_cov (Omega^eta)", self.internal_cov, semi=True)

    def stages(self) -> tuple[Array, ...]:
        """(A, B, Q, R, C, Omega^xi, H, Omega^omega, D, Omega^eta), each stacked over the
        N steps: what a `lax.scan` over the horizon reads at each step."""
        A, B, Q, R, _, C, Omega = self.lq.stages()
        observation = (self.H, self.observation_cov, self.state_noise_matrices)
        return (A, B, Q, R, C, Omega, *observation, self.internal_cov)


def _block(top_left: Array, bottom_right: Array) -> Array:
    """[[top_left, 0], [0, bottom_right]] (2 nx, 2 nx)."""
    zero = jnp.zeros_like(top_left)
    return jnp.block([[top_left, zero], [zero, bottom_right]])


def _propagate(W: Array, stage: tuple[Array, ...], L: Array, K: Array) -> tuple[Array, Array]:
    """One step t -> t+1 of the joint second moment W = E[w w'], w = [x; xhat]
    (2 nx, 2 nx), under u = -L xhat and the filter gain K; and the stage's expected
    cost tr(Q W^x) + tr(R U) (module docstring)."""
    A, B, Q, R, C, Omega, H, Omega_omega, D, Omega_eta = stage
    nx = A.shape[0]
    F = jnp.block([[A, -B @ L], [K @ H, A - B @ L - K @ H]])
    Wx, Wxhat = W[:nx, :nx], W[nx:, nx:]
    U = L @ Wxhat @ L.T
    process = jnp.einsum("iab,bc,idc->ad", C, U, C) + Omega
    sensory = Omega_omega + jnp.einsum("jab,bc,jdc->ad", D, Wx, D)
    W_next = F @ W @ F.T + _block(process, K @ sensory @ K.T + Omega_eta)
    return 0.5 * (W_next + W_next.T), jnp.trace(Q @ Wx) + jnp.trace(R @ U)


def _initial_moment(mean0: Array, cov0: Array) -> Array:
    """W_0 = E[w_0 w_0'] for x_0 ~ (m_0, Sigma_0) and xhat_0 = m_0."""
    mm = jnp.outer(mean0, mean0)
    return jnp.block([[cov0 + mm, mm], [mm, mm]])


def _final_cost(problem: PartiallyObservedLQ, W_N: Array) -> Array:
    nx = problem.lq.A.shape[-1]
    return jnp.trace(problem.lq.Qf @ W_N[:nx, :nx])


class ObservedMoments(eqx.Module):
    """The exact second moments of a closed loop (L, K): second_moment (N + 1, 2 nx, 2 nx)
    E[w_t w_t'] of w = [x; xhat]; cost (): the expected cost J (no factor 1/2)."""

    second_moment: Array
    cost: Array


@jax.jit
def _moments(problem: PartiallyObservedLQ, L, K, mean0, cov0) -> ObservedMoments:
    def step(W, stage):
        W_next, cost = _propagate(W, stage[:-2], *stage[-2:])
        return W_next, (W_next, cost)

    W0 = _initial_moment(mean0, cov0)
    W_N, (W, costs) = jax.lax.scan(step, W0, (*problem.stages(), L, K))
    return ObservedMoments(
        jnp.concatenate([W0[None], W]), jnp.sum(costs) + _final_cost(problem, W_N)
    )


def _filter(problem: PartiallyObservedLQ, L, mean0, cov0) -> tuple[Array, Array]:
    """Todorov's optimal filter gains K (N, nx, ny) for the controller gains L (module
    docstring), computed along the exact moment propagation; and the cost J(L, K)."""

    def step(W, stage):
        A, _, _, _, _, _, H, Omega_omega, D, _ = stage[:-1]
        nx = A.shape[0]
        T = jnp.concatenate([jnp.eye(nx), -jnp.eye(nx)], axis=1)
        Sigma_e = T @ W @ T.T
        innovation = H @ Sigma_e @ H.T + Omega_omega
        innovation += jnp.einsum("jab,bc,jdc->ad", D, W[:nx, :nx], D)
        K = jnp.linalg.solve(innovation, H @ Sigma_e @ A.T).T  # innovation symmetric
        W_next, cost = _propagate(W, stage[:-1], stage[-1], K)
        return W_next, (K, cost)

    W_N, (K, costs) = jax.lax.scan(step, _initial_moment(mean0, cov0), (*problem.stages(), L))
    return K, jnp.sum(costs) + _final_cost(problem, W_N)


def _controller(problem: PartiallyObservedLQ, K, mean0, cov0) -> tuple[Array, Array]:
    """Todorov's optimal controller gains L (N, nu, nx) for the filter gains K, by the
    backward recursion of S^x, S^e, s (module docstring); and the exact cost J(L, K)."""

    def step(carry, stage):
        Sx, Se, s = carry
        A, B, Q, R, C, Omega, H, Omega_omega, D, Omega_eta, K_t = stage
        M = R + B.T @ Sx @ B + jnp.einsum("iab,ac,icd->bd", C, Sx + Se, C)
        L = jsl.cho_solve(jsl.cho_factor(M), B.T @ Sx @ A)
        KD = jnp.einsum("ab,jbc->jac", K_t, D)
        Sx_t = Q + A.T @ Sx @ (A - B @ L) + jnp.einsum("jba,bc,jcd->ad", KD, Se, KD)
        closed = A - K_t @ H
        Se_t = A.T @ Sx @ B @ L + closed.T @ Se @ closed
        noise = Omega + Omega_eta + K_t @ Omega_omega @ K_t.T
        s_t = s + jnp.trace(Sx @ Omega) + jnp.trace(Se @ noise)
        return (0.5 * (Sx_t + Sx_t.T), 0.5 * (Se_t + Se_t.T), s_t), L

    final = (problem.lq.Qf, jnp.zeros_like(problem.lq.Qf), jnp.zeros(()))
    stages = (*problem.stages(), K)
    (Sx, Se, s), L = jax.lax.scan(step, final, stages, reverse=True)
    return L, mean0 @ Sx @ mean0 + jnp.trace((Sx + Se) @ cov0) + s


class ObservedLQGSolution(eqx.Module):
    """The result of `observed_lqg`.

    gains L (N, nu, nx): u_t = -L_t xhat_t; filter_gains K (N, nx, ny); costs
    (iterations,): the exact expected cost J(L^i, K^i) after iteration i (NaN after the
    last); filter_costs (iterations,): J(L^{i-1}, K^i), after the filter half of
    iteration i (the controller half never raises it when Omega^eta = 0: with K^i
    unbiased for L^{i-1}, L^i minimizes J(., K^i) there); iterations (): the number of
    iterations done; converged (): True when the last
    relative change of J was <= tolerance; ok (): False when a value is not finite (a
    failed factorization inside jit).
    """

    gains: Array
    filter_gains: Array
    costs: Array
    filter_costs: Array
    iterations: Array
    converged: Array
    ok: Array

    @property
    def cost(self) -> Array:
        """The final pair's exact expected cost ()."""
        return self.costs[self.iterations - 1]


def _check_start(problem: PartiallyObservedLQ, mean0, cov0) -> tuple[Array, Array]:
    nx = problem.lq.A.shape[-1]
    if mean0 is None:
        raise ValueError("give the initial state's mean mean0 (nx,)")
    mean0 = jnp.asarray(mean0, jnp.float64)
    cov0 = jnp.zeros((nx, nx)) if cov0 is None else jnp.asarray(cov0, jnp.float64)
    check_shape("mean0", mean0, (nx,))
    check_shape("cov0", cov0, (nx, nx))
    check_finite("mean0", mean0)
    check_finite("cov0", cov0)
    check_symmetric_positive_definite("cov0", cov0, semi=True)
    return mean0, cov0


def _check_array(name: str, value, shape) -> Array:
    """`value` as float64 of `shape`, finite; ValueError otherwise."""
    value = jnp.asarray(value, jnp.float64)
    check_shape(name, value, shape)
    check_finite(name, value)
    return value


def _shapes(problem: PartiallyObservedLQ) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The shapes of the controller gains L (N, nu, nx) and filter gains K (N, nx, ny)."""
    N, nx, nu = problem.lq.horizon, problem.lq.A.shape[-1], problem.lq.B.shape[-1]
    return (N, nu, nx), (N, nx, problem.H.shape[-2])


def observed_moments(
    problem: PartiallyObservedLQ, gains, filter_gains, mean0=None, cov0=None
) -> ObservedMoments:
    """The exact joint second moments of [x; xhat] and expected cost of any pair
    u_t = -L_t xhat_t, K_t (module docstring), without sampling.

    gains L (N, nu, nx); filter_gains K (N, nx, ny); mean0 (nx,) and cov0 (nx, nx),
    symmetric PSD (zero by default): x_0 ~ (m_0, Sigma_0), xhat_0 = m_0. Pure: jit, vmap
    and differentiate.

    Raises ValueError for a shape, a non-finite value or cov0 not symmetric PSD."""
    mean0, cov0 = _check_start(problem, mean0, cov0)
    L_shape, K_shape = _shapes(problem)
    L = _check_array("gains (L)", gains, L_shape)
    K = _check_array("filter_gains (K)", filter_gains, K_shape)
    return _moments(problem, L, K, mean0, cov0)


def observed_lqg(
    problem: PartiallyObservedLQ,
    mean0=None,
    cov0=None,
    *,
    gains=None,
    iterations: int = 100,
    tolerance: float = 1e-12,
) -> ObservedLQGSolution:
    """Todorov's (2005) coordinate descent between the optimal filter for fixed
    controller gains and the optimal controller for fixed filter gains (module
    docstring), until the exact cost changes by at most `tolerance` relative.

    Main arguments: problem; mean0 (nx,) and cov0 (nx, nx) symmetric PSD (zero by
    default), the initial state's mean and covariance (xhat_0 = mean0). Other: gains,
    the starting controller gains L^0 (N, nu, nx), by default the fully observed Riccati
    gains of `problem.lq`; iterations, the most alternations (a positive int, static:
    one compilation per value); tolerance >= 0. Pure: jit and vmap (the loop is a
    `lax.while_loop`).

    Raises ValueError for a shape, a non-finite value, cov0 not symmetric PSD,
    iterations not a positive integer or tolerance negative."""
    mean0, cov0 = _check_start(problem, mean0, cov0)
    if not (isinstance(iterations, int | np.integer) and iterations >= 1):
        raise ValueError(f"iterations must be a positive integer, got {iterations!r}")
    if not (np.ndim(tolerance) == 0 and np.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite scalar >= 0, got {tolerance!r}")
    L_shape, _ = _shapes(problem)
    L0 = problem.lq.solve().gains if gains is None else gains
    L0 = _check_array("gains (L)", L0, L_shape)
    return _alternate(problem, L0, mean0, cov0, jnp.asarray(tolerance, jnp.float64), iterations)


def optimal_filter(
    problem: PartiallyObservedLQ, gains, mean0=None, cov0=None
) -> tuple[Array, Array]:
    """Todorov's filter half-step: the gains K (N, nx, ny) of the estimator for the fixed
    controller gains L (N, nu, nx) (module docstring, forward), and the exact cost
    J(L, K) (). mean0, cov0 as `observed_moments`. Raises ValueError as it does."""
    mean0, cov0 = _check_start(problem, mean0, cov0)
    L = _check_array("gains (L)", gains, _shapes(problem)[0])
    return _jit_filter(problem, L, mean0, cov0)


def optimal_controller(
    problem: PartiallyObservedLQ, filter_gains, mean0=None, cov0=None
) -> tuple[Array, Array]:
    """Todorov's controller half-step: the gains L (N, nu, nx) of u = -L xhat for the
    fixed filter gains K (N, nx, ny) (module docstring, backward), and the exact cost
    J(L, K) (). mean0, cov0 as `observed_moments`. Raises ValueError as it does."""
    mean0, cov0 = _check_start(problem, mean0, cov0)
    K = _check_array("filter_gains (K)", filter_gains, _shapes(problem)[1])
    return _jit_controller(problem, K, mean0, cov0)


_jit_filter = jax.jit(_filter)
_jit_controller = jax.jit(_controller)


@eqx.filter_jit
def _alternate(problem, L0, mean0, cov0, tolerance, iterations) -> ObservedLQGSolution:
    _, K_shape = _shapes(problem)

    def body(carry):
        i, L, _, costs, filter_costs, _ = carry
        K, filter_cost = _filter(problem, L, mean0, cov0)
        L, cost = _controller(problem, K, mean0, cov0)
        previous = costs[jnp.maximum(i - 1, 0)]
        done = (i > 0) & (jnp.abs(cost - previous) <= tolerance * jnp.abs(previous))
        return i + 1, L, K, costs.at[i].set(cost), filter_costs.at[i].set(filter_cost), done

    def cond(carry):
        i, *_, done = carry
        return (i < iterations) & ~done

    nan = jnp.full(iterations, jnp.nan)
    start = (0, L0, jnp.zeros(K_shape), nan, nan, jnp.array(False))
    i, L, K, costs, filter_costs, done = jax.lax.while_loop(cond, body, start)
    ok = jnp.isfinite(costs[i - 1]) & jnp.all(jnp.isfinite(L)) & jnp.all(jnp.isfinite(K))
    return ObservedLQGSolution(L, K, costs, filter_costs, i, done, ok)


class ObservedRollouts(eqx.Module):
    """Sampled closed-loop trajectories of a partially observed problem: states and
    estimates (M, N + 1, nx), controls (M, N, nu), cost (M,) each rollout's realized
    cost (no factor 1/2)."""

    states: Array
    estimates: Array
    controls: Array
    cost: Array


def _root(cov: Array) -> Array:
    """A symmetric square root of a stack of PSD matrices (..., n, n), by eigh."""
    eigenvalues, vectors = jnp.linalg.eigh(cov)
    return vectors * jnp.sqrt(jnp.clip(eigenvalues, 0.0))[..., None, :]


def sample_observed(
    problem: PartiallyObservedLQ, gains, filter_gains, mean0, x0, key
) -> ObservedRollouts:
    """Monte Carlo rollouts of the closed loop u_t = -L_t xhat_t with the filter K_t
    under every noise of the model (module docstring), one `lax.scan` per rollout,
    vmapped over the initial states x0 (M, nx); xhat_0 = mean0 (nx,) in every rollout.
    gains (N, nu, nx); filter_gains (N, nx, ny); key: a JAX PRNG key.

    Raises ValueError for a shape or a non-finite value."""
    mean0, _ = _check_start(problem, mean0, None)
    x0 = _check_array("x0 (M, nx)", x0, (None, mean0.shape[0]))
    L_shape, K_shape = _shapes(problem)
    L = _check_array("gains (L)", gains, L_shape)
    K = _check_array("filter_gains (K)", filter_gains, K_shape)
    return _sample(problem, L, K, mean0, x0, key)


@jax.jit
def _sample(problem: PartiallyObservedLQ, L, K, mean0, x0, key) -> ObservedRollouts:
    A, B, Q, R, C, Omega, H, Omega_omega, D, Omega_eta = problem.stages()
    roots = (_root(Omega), _root(Omega_omega), _root(Omega_eta))
    sizes = (C.shape[1], D.shape[1], A.shape[-1], H.shape[-2], A.shape[-1])
    splits = np.cumsum(sizes)[:-1]

    def one(x_start, key):
        noise = jax.random.normal(key, (problem.lq.horizon, sum(sizes)))

        def step(carry, stage):
            x, xhat = carry
            A, B, Q, R, C, H, D, root_xi, root_omega, root_eta, L_t, K_t, e = stage
            eps, epsd, xi, omega, eta = jnp.split(e, splits)
            u = -L_t @ xhat
            y = H @ x + root_omega @ omega + jnp.einsum("jab,b,j->a", D, x, epsd)
            x_next = A @ x + B @ u + root_xi @ xi + jnp.einsum("iab,b,i->a", C, u, eps)
            xhat_next = A @ xhat + B @ u + K_t @ (y - H @ xhat) + root_eta @ eta
            return (x_next, xhat_next), (x_next, xhat_next, u, x @ Q @ x + u @ R @ u)

        stages = (A, B, Q, R, C, H, D, *roots, L, K, noise)
        (x_N, _), (xs, xhats, us, costs) = jax.lax.scan(step, (x_start, mean0), stages)
        states = jnp.concatenate([x_start[None], xs])
        estimates = jnp.concatenate([mean0[None], xhats])
        return states, estimates, us, jnp.sum(costs) + x_N @ problem.lq.Qf @ x_N

    keys = jax.random.split(key, x0.shape[0])
    return ObservedRollouts(*jax.vmap(one)(x0, keys))
