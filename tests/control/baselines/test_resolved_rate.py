"""Moore-Penrose resolved rate on the Cartesian VITE (the baseline of Hersch-Billard
sections 3.7, 5.3): one step against np.linalg.pinv, a reach away from
singularities, the singular flag at the stretched arm, validation."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.control.baselines.resolved_rate import ResolvedRate, ResolvedRateState
from reachkit.plants import get

ARM = get("hoap2_arm")
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
CONTROLLER = ResolvedRate(ARM)
STEPS = 1000  # 0.959^1000 < 1e-18 of the VITE's transient


def inside(fraction):
    return LOWER + np.asarray(fraction) * (UPPER - LOWER)


# The controller's functions, jitted (eager chain kinematics dispatch op by op).
step = eqx.filter_jit(lambda controller, state, x_target: controller.step(state, x_target))
init = eqx.filter_jit(lambda controller, theta0, x_target: controller.init(theta0, x_target))
default = eqx.filter_jit(lambda controller, state, policy: controller.default_target(state, policy))
rollout = eqx.filter_jit(lambda controller, state, x_targets: controller.rollout(state, x_targets))
_KINEMATICS = jax.jit(lambda q: (ARM.fk(q), ARM.output_jacobian(q)))


def output(theta):
    """K(theta) (3,) [m]."""
    return np.asarray(_KINEMATICS(jnp.asarray(theta))[0])


def jac(theta):
    """J(theta) (3, 4) [m/rad]."""
    return np.asarray(_KINEMATICS(jnp.asarray(theta))[1])


def test_one_step_is_the_minimum_norm_solution():
    """theta_dot = J^+ x_dot_d (eqs. 21-22, then eq. 25): it solves J theta_dot = x_dot_d
    and is the least-norm solution, the one np.linalg.pinv gives."""
    rng = np.random.default_rng(0)
    vite = CONTROLLER.vite
    alpha, beta, tau = float(vite.alpha), float(vite.beta), float(vite.tau)
    for _ in range(3):
        theta = inside(rng.uniform(0.3, 0.7, 4))
        x_dot = rng.normal(0, 0.002, 3)
        x_target = output(inside(rng.uniform(0.3, 0.7, 4)))
        state = ResolvedRateState(
            jnp.asarray(theta),
            jnp.asarray(np.linalg.pinv(jac(theta)) @ x_dot),
            jnp.asarray(x_dot),
            jnp.asarray(x_target),
            jnp.asarray(False),
            jnp.asarray(0, jnp.int32),
        )
        after = step(CONTROLLER, state, jnp.asarray(x_target))
        x_dot_d = x_dot + tau * alpha * (-x_dot + beta * (x_target - output(theta)))
        J = jac(theta)
        # Round-off: cond(J) < 30 here (sigma_min > 0.01 m), times eps on 0.01 rad.
        np.testing.assert_allclose(after.theta_dot, np.linalg.pinv(J) @ x_dot_d, atol=1e-15)
        np.testing.assert_allclose(J @ np.asarray(after.theta_dot), x_dot_d, atol=1e-15)
        np.testing.assert_allclose(after.x_dot, x_dot_d, atol=1e-15)
        np.testing.assert_allclose(
            after.theta, theta + tau * np.asarray(after.theta_dot), atol=1e-15
        )
        assert not bool(after.singular)


def test_reaches_away_from_singularities():
    theta0 = inside([0.4, 0.75, 0.5, 0.5])
    x_target = output(inside([0.55, 0.7, 0.6, 0.4]))
    state = init(CONTROLLER, theta0, x_target)
    states = rollout(CONTROLLER, state, jnp.broadcast_to(jnp.asarray(x_target), (STEPS, 3)))
    error = np.linalg.norm(output(np.asarray(states.theta[-1])) - x_target)
    # The hand follows the Cartesian VITE up to the second-order error of the
    # linearized step, which the VITE's attractor removes: round-off of fk is left.
    assert error < 1e-12
    assert not np.any(np.asarray(states.singular))
    assert np.linalg.norm(output(theta0) - x_target) > 0.05


def test_the_stretched_arm_is_singular():
    """EB = 0: upper arm and forearm aligned, J loses the radial direction (rank 2)."""
    stretched = np.array([0.3, -0.5, 0.2, 0.0])
    assert np.linalg.matrix_rank(jac(stretched)) == 2
    state = init(CONTROLLER, stretched, output(stretched) + np.array([-0.02, 0.01, 0.0]))
    assert bool(step(CONTROLLER, state, state.x_target).singular)


def test_default_targets_and_validation():
    theta = inside([0.4, 0.6, 0.5, 0.5])
    state = init(CONTROLLER, theta, np.array([0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(default(CONTROLLER, state, "last"), [0.1, 0.0, 0.0])
    np.testing.assert_allclose(default(CONTROLLER, state, "current"), output(theta))
    np.testing.assert_allclose(default(CONTROLLER, state, "rest"), output((LOWER + UPPER) / 2))
    with pytest.raises(ValueError, match="policy must be one of"):
        CONTROLLER.default_target(state, "home")
    with pytest.raises(TypeError, match="Chain"):
        ResolvedRate("hoap2_arm")
    with pytest.raises(ValueError, match="rest"):
        ResolvedRate(ARM, rest=np.zeros(3))
    with pytest.raises(ValueError, match="theta0"):
        CONTROLLER.init(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="x_target"):
        CONTROLLER.init(np.zeros(4), np.zeros(2))
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        CONTROLLER.reach(np.zeros(4), np.zeros(3), 0)
