"""Time-scaled motion primitives (Nori & Frezza section 5.2, Prop. 6, eq. (30);
Appendix D, eqs. (62)-(63)): one fixed set of n + 2 primitives phi^k reaches any zf in
T / alpha with combinators lambda(zf, alpha)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64)
from reachkit import plants
from reachkit.control.lq import MinimumJerk, integrator_chain, minimum_energy
from reachkit.control.time_scaling import (
    TimeScaledPrimitives,
    check_time_scaled_choice,
    combinator_rhs,
    seed_convergence_points,
    seed_time_scales,
    time_scaled_combinator_matrix,
    time_scaled_combinators,
)

T = 1.0
NQ = 2
N = 2 * NQ
ALPHAS = (0.5, 1.0, 1.7, 3.0)
ENERGY = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, NQ), T))
JERK = TimeScaledPrimitives(MinimumJerk(NQ, T))

# Gauss-Legendre on [0, tau] is exact for the polynomial integrands below (v is linear
# for minimum energy, cubic for minimum jerk, so (tau - s) v(s) has degree <= 4).
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(8)


def _final_state(v_of_t, z0, tau):
    """z(tau) of qdd = v from z0, exactly for polynomial v of degree <= 14:
    q(tau) = q0 + qd0 tau + int_0^tau (tau - s) v(s) ds, qd(tau) = qd0 + int v."""
    s = 0.5 * tau * (_NODES + 1.0)
    w = 0.5 * tau * _WEIGHTS
    v = jax.vmap(v_of_t)(jnp.asarray(s))  # (nodes, nq)
    q0, qd0 = z0[:NQ], z0[NQ:]
    q = q0 + qd0 * tau + ((tau - s) * w) @ v
    qd = qd0 + w @ v
    return jnp.concatenate([q, qd])


@eqx.filter_jit
def _reach(prims, z0, zf, alpha):
    """z(T / alpha) under eq. (63)'s v(t) = sum_k lambda_k(zf, alpha) phi^k(z0, z, alpha t)."""
    return _final_state(lambda t: prims.control(z0, z0, t, zf, alpha), z0, T / alpha)


@pytest.mark.parametrize("prims", [ENERGY, JERK], ids=["min_energy", "min_jerk"])
@pytest.mark.parametrize("alpha", ALPHAS)
def test_same_primitives_reach_random_targets_in_T_over_alpha(prims, alpha):
    rng = np.random.default_rng(int(10 * alpha))
    for _ in range(3):
        z0, zf = rng.normal(size=N), rng.normal(size=N)
        zT = _reach(prims, jnp.asarray(z0), jnp.asarray(zf), jnp.asarray(alpha))
        np.testing.assert_allclose(zT, zf, atol=1e-9)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_combined_control_equals_eq62(alpha):
    rng = np.random.default_rng(3)
    z0, zf = rng.normal(size=N), rng.normal(size=N)
    t = jnp.linspace(0.0, T / alpha, 7)
    combined = jax.vmap(lambda t: JERK.control(z0, z0, t, zf, alpha))(t)
    direct = jax.vmap(lambda t: JERK.scaled_direct(z0, zf, t, alpha))(t)
    np.testing.assert_allclose(combined, direct, atol=1e-9)


@eqx.filter_jit
def _alone(prims, z0, a, k):
    """z(T / a) under phi^k(z0, z, a t) alone (a and k traced: one compilation)."""
    return _final_state(lambda t: prims.primitives(z0, z0, a * t)[k], z0, T / a)


def test_each_primitive_at_its_own_scale_reaches_its_point():
    """phi^k(alpha_k t) alone drives z0 to zf^k in T / alpha_k (Appendix D)."""
    z0 = np.random.default_rng(4).normal(size=N)
    for k, (a, zk) in enumerate(zip(ENERGY.scales, ENERGY.convergence_points, strict=True)):
        zT = _alone(ENERGY, jnp.asarray(z0), a, jnp.asarray(k))
        np.testing.assert_allclose(zT, zk, atol=1e-9)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_combinators_solve_appendix_d_matrix_equation(alpha):
    rng = np.random.default_rng(5)
    zf = rng.normal(size=N)
    lam = ENERGY.combinators(zf, alpha)
    scales, points = np.asarray(ENERGY.scales), np.asarray(ENERGY.convergence_points)
    np.testing.assert_allclose(np.sum(lam * scales**2), alpha**2, atol=1e-12)
    np.testing.assert_allclose(np.sum(lam * scales), alpha, atol=1e-12)
    np.testing.assert_allclose((lam * scales**2) @ points[:, :NQ], alpha**2 * zf[:NQ], atol=1e-12)
    np.testing.assert_allclose((lam * scales) @ points[:, NQ:], alpha * zf[NQ:], atol=1e-12)
    matrix = time_scaled_combinator_matrix(scales, points)
    np.testing.assert_allclose(matrix @ lam, combinator_rhs(zf, alpha), atol=1e-12)
    # seed choice in closed form: lambda_k = alpha^2 q_f,k, alpha qd_f,k for k <= n; the
    # last two solve [[1, 4], [1, 2]] [l_{n+1}, l_{n+2}] = [alpha^2 (1 - S_q), alpha - a S_qd].
    np.testing.assert_allclose(lam[:NQ], alpha**2 * zf[:NQ], atol=1e-12)
    np.testing.assert_allclose(lam[NQ:N], alpha * zf[NQ:], atol=1e-12)
    jitted = jax.jit(time_scaled_combinators)(zf, alpha, scales, points)
    np.testing.assert_allclose(jitted, lam, atol=1e-12)


def test_seed_choice_defaults():
    np.testing.assert_array_equal(seed_time_scales(N), [1, 1, 1, 1, 1, 2])
    np.testing.assert_array_equal(seed_convergence_points(N)[N:], np.zeros((2, N)))
    assert (
        abs(
            np.linalg.det(
                np.asarray(
                    time_scaled_combinator_matrix(seed_time_scales(N), seed_convergence_points(N))
                )
            )
        )
        > 1
    )


def test_singular_or_malformed_choice_raises():
    problem = minimum_energy(*integrator_chain(2, NQ), T)
    points = seed_convergence_points(N)
    with pytest.raises(ValueError, match="singular"):
        TimeScaledPrimitives(problem, scales=np.ones(N + 2))  # rows alpha^2, alpha equal
    with pytest.raises(ValueError, match="singular"):
        check_time_scaled_choice(seed_time_scales(N), np.zeros((N + 2, N)))
    with pytest.raises(ValueError, match="n \\+ 2"):
        check_time_scaled_choice(np.ones(N + 1), points[: N + 1])
    with pytest.raises(ValueError, match="> 0"):
        check_time_scaled_choice(-seed_time_scales(N), points)
    with pytest.raises(ValueError, match="double integrator"):
        A, B = integrator_chain(2, NQ)
        TimeScaledPrimitives(minimum_energy(A - 0.5 * jnp.eye(N), B, T))  # damped, not (29)


@eqx.filter_jit
def _rk4_chain(arm, prims, x0, xf, alpha, steps=200):
    """x(T / alpha) of the arm under u = M v + C qd + N, RK4 with u at every stage."""
    dt = T / alpha / steps

    def f(x, t):
        return arm.dynamics(x, prims.chain_control(arm, x0, x, t, xf, alpha))

    def step(x, i):
        t = i * dt
        k1 = f(x, t)
        k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = f(x + dt * k3, t + dt)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

    return jax.lax.scan(step, x0, jnp.arange(steps))[0]


@eqx.filter_jit
def _chain_checks(arm, prims, x0, xf, alpha):
    """(sum of the chain weights, eq. (30) as sum_k w_k Phi^k, as M v + C qd + N, x(T/a))."""
    w = prims.chain_combinators(xf, alpha)
    x, t = x0 + 0.1, 0.2 / alpha
    superposed = w @ prims.chain_primitives(arm, x0, x, alpha * t)
    direct = prims.chain_control(arm, x0, x, t, xf, alpha)
    return jnp.sum(w), superposed, direct, _rk4_chain(arm, prims, x0, xf, alpha)


def test_chain_version_reaches_target_and_weights_sum_to_one():
    arm = plants.get("nori_frezza_arm")
    assert arm.nq == NQ
    rng = np.random.default_rng(6)
    x0, xf = jnp.asarray(0.3 * rng.normal(size=N)), jnp.asarray(0.3 * rng.normal(size=N))
    for alpha in (0.5, 3.0):
        total, superposed, direct, xT = _chain_checks(arm, ENERGY, x0, xf, jnp.asarray(alpha))
        np.testing.assert_allclose(total, 1.0, atol=1e-12)
        np.testing.assert_allclose(superposed, direct, atol=1e-9)
        np.testing.assert_allclose(xT, xf, atol=1e-6)
