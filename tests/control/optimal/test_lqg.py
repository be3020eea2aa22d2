"""LQG with control-multiplicative noise (Todorov 2005), full state observation: the
exact expected cost of a linear law against Monte Carlo, optimality of the noise-aware
Riccati law, the noise-free limit, and the noise convention of `reachkit.sim`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64)
from reachkit.control.optimal import (
    DiscreteLQ,
    discrete_lqr,
    expected_cost,
    moments,
    multiplicative_noise,
    sample_rollouts,
)

# The shapes of tlp-fig2's problems and Monte Carlo batch: in one pytest process the
# solve, moment and sampling compilations are shared with that experiment's test.
N, NX, NU, SAMPLES = 5, 2, 2, 2000


@pytest.fixture(scope="module")
def setup():
    """A time-varying noisy problem (multiplicative sigma = 0.8 and additive noise, a
    target), its optimal law, and an initial state distribution."""
    rng = np.random.default_rng(0)
    A = np.eye(NX) + 0.3 * rng.normal(size=(N, NX, NX))
    B = rng.normal(size=(N, NX, NU))
    factor = rng.normal(size=(NX, NX))
    problem = DiscreteLQ(
        A,
        B,
        0.1 * np.eye(NX),
        0.5 * np.eye(NU),
        factor @ factor.T,
        target=rng.normal(size=NX),
        noise_matrices=multiplicative_noise(B, 0.8),
        noise_cov=0.01 * np.eye(NX),
    )
    mean0, cov0 = rng.normal(size=NX), 0.05 * np.eye(NX)
    return problem, problem.solve(), mean0, cov0


def test_multiplicative_noise_is_the_simulators_convention():
    """sum_i C_i u eps_i = B (sigma u * eps): u_i (1 + sigma eps_i), per component."""
    rng = np.random.default_rng(1)
    B, u, eps = rng.normal(size=(NX, NU)), rng.normal(size=NU), rng.normal(size=NU)
    C = multiplicative_noise(B, 0.7)
    assert C.shape == (NU, NX, NU)
    np.testing.assert_allclose(np.einsum("iab,b,i->a", C, u, eps), B @ (0.7 * u * eps), rtol=1e-14)
    assert multiplicative_noise(np.stack([B, B]), 0.7).shape == (2, NU, NX, NU)


def test_exact_cost_matches_monte_carlo(setup):
    """2000 rollouts of the optimal law and of a perturbed one (x0 ~ N(mean0, cov0)):
    each Monte Carlo mean cost is within 4 standard errors of the exact expected cost
    (the CLT's z-score: P(|z| > 4) = 6e-5), and the sampled final covariance agrees with
    the exact one within 5 standard errors of each entry's estimate."""
    problem, solution, mean0, cov0 = setup
    x0 = np.random.default_rng(2).multivariate_normal(mean0, cov0, size=SAMPLES)
    laws = [(solution.gains, solution.feedforward), (1.3 * solution.gains, solution.feedforward)]
    for i, law in enumerate(laws):
        exact = moments(problem, *law, mean0, cov0)
        rollouts = sample_rollouts(problem, *law, x0, jax.random.key(i))
        error = rollouts.cost.std(ddof=1) / np.sqrt(x0.shape[0])
        assert abs(rollouts.cost.mean() - exact.cost) <= 4 * error, (exact.cost, error)
        deviation = np.asarray(rollouts.states[:, -1] - exact.mean[-1])
        products = deviation[:, :, None] * deviation[:, None, :]
        sampled = products.mean(0)
        spread = products.std(0, ddof=1) / np.sqrt(x0.shape[0])
        assert np.all(np.abs(sampled - exact.cov[-1]) <= 5 * spread)


def test_optimal_law_cost_equals_riccati_cost_to_go(setup):
    """E[V_0(x0)] = m' S_0 m - 2 s_0' m + c_0 + tr(S_0 Sigma_0) equals the moment
    propagation's expected cost to round-off (two algorithms, one number)."""
    problem, solution, mean0, cov0 = setup
    exact = expected_cost(problem, solution.gains, solution.feedforward, mean0, cov0)
    riccati = solution.expected_cost_to_go(jnp.asarray(mean0), cov0)
    np.testing.assert_allclose(exact, riccati, rtol=1e-12)


def test_optimal_law_is_optimal(setup):
    """The exact cost of every randomly perturbed law exceeds the optimal law's, and its
    gradient with respect to (L, l) vanishes at the optimum (relative to the gradient's
    size at a perturbed law, round-off 1e-10); the noise-free LQR gains, applied under
    the noise, cost strictly more."""
    problem, solution, mean0, cov0 = setup

    def cost(L, l):  # moments' compiled propagation, reused
        return moments(problem, L, l, mean0, cov0).cost

    best = cost(solution.gains, solution.feedforward)
    rng = np.random.default_rng(3)
    for _ in range(8):
        dL = 0.05 * rng.normal(size=solution.gains.shape)
        dl = 0.05 * rng.normal(size=solution.feedforward.shape)
        assert cost(solution.gains + dL, solution.feedforward + dl) > best
    gradient = jax.jit(jax.grad(cost, argnums=(0, 1)))
    at_optimum = gradient(solution.gains, solution.feedforward)
    elsewhere = gradient(solution.gains + dL, solution.feedforward + dl)
    for g, g_far in zip(at_optimum, elsewhere, strict=True):
        assert np.abs(g).max() <= 1e-10 * np.abs(g_far).max()
    noiseless = DiscreteLQ(
        *(problem.A, problem.B, problem.Q, problem.R, problem.Qf),
        target=problem.target,
        noise_matrices=multiplicative_noise(problem.B, 0.0),  # the shapes of `problem`
    ).solve()
    assert cost(noiseless.gains, noiseless.feedforward) > best * (1 + 1e-3)


def test_zero_noise_gives_the_lqr_gains(setup):
    """With C_i = 0 (sigma = 0) the noisy recursion's gains are the LQR gains of item 1,
    and additive noise changes only the constant c_k (certainty equivalence)."""
    problem, _, _, _ = setup
    arguments = (problem.A, problem.B, problem.Q, problem.R, problem.Qf)
    lqr = discrete_lqr(*arguments, target=problem.target)
    silent = DiscreteLQ(
        *arguments,
        target=problem.target,
        noise_matrices=multiplicative_noise(problem.B, 0.0),
        noise_cov=0.3 * np.eye(NX),
    ).solve()
    for name in ("gains", "feedforward", "S", "s"):
        np.testing.assert_allclose(getattr(silent, name), getattr(lqr, name), rtol=1e-13)
    assert np.all(np.asarray(silent.c[:-1]) > np.asarray(lqr.c[:-1]))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"gains": np.zeros((N, NU, NX + 1))}, "gains"),
        ({"feedforward": np.zeros((N + 1, NU))}, "feedforward"),
        ({"mean0": np.zeros(NX + 1)}, "mean0"),
        ({"cov0": -np.eye(NX)}, "positive semidefinite"),
        ({"mean0": None}, "give the initial state's mean"),
        ({"gains": np.full((N, NU, NX), np.nan)}, "finite"),
    ],
)
def test_moments_validation(setup, arguments, message):
    problem = setup[0]
    law = {"gains": np.zeros((N, NU, NX)), "feedforward": None, "mean0": np.zeros(NX)}
    law |= {"cov0": None} | arguments
    with pytest.raises(ValueError, match=message):
        moments(problem, **law)


@pytest.mark.parametrize(("B", "sigma"), [(np.ones(3), 0.5), (np.ones((3, 2)), -0.1)])
def test_multiplicative_noise_validation(B, sigma):
    with pytest.raises(ValueError):
        multiplicative_noise(B, sigma)
