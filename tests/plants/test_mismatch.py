"""Model mismatches (reachkit.plants.mismatch): every inertial parameter scaled, and
what a controller built on the scaled model does to the true arm's hand."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.control.baselines.feedback_linearization import io_linearization
from reachkit.plants.mismatch import scaled_inertia


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


def random_states(arm, count, seed):
    """Arm states around the reaching workspace (elbow 40-140 degrees, away from J's
    singularities) with joint velocities up to 2 rad/s."""
    rng = np.random.default_rng(seed)
    q = np.stack([rng.uniform(0, np.pi / 2, count), rng.uniform(0.7, 2.4, count)], -1)
    qd = rng.uniform(-2, 2, (count, arm.nq))
    return np.concatenate([q, qd], -1)


@eqx.filter_jit
def _dynamics_terms(chain, x):
    """M(q), C qd and y = h(q) of a batch of states, compiled once per chain structure."""
    q, qd = x[:, :2], x[:, 2:]
    return jax.vmap(chain.mass_matrix)(q), jax.vmap(chain.bias)(q, qd), jax.vmap(chain.output)(x)


def test_scaled_inertia_scales_every_inertial_parameter_and_the_dynamics(arm):
    heavy = scaled_inertia(arm, 1.2)
    # m, m c and the rotational inertia at the joint (eq. (64)'s parameters), all x 1.2.
    np.testing.assert_allclose(heavy.link_parameters(), 1.2 * arm.link_parameters(), rtol=1e-14)
    x = jnp.asarray(random_states(arm, 5, seed=1))
    (M_heavy, bias_heavy, y_heavy), (M, bias, y) = (_dynamics_terms(c, x) for c in (heavy, arm))
    np.testing.assert_allclose(M_heavy, 1.2 * M, rtol=1e-13)
    np.testing.assert_allclose(bias_heavy, 1.2 * bias, rtol=1e-12)
    np.testing.assert_array_equal(y_heavy, y)
    assert heavy.name == arm.name


def test_scaling_the_table1_arm_is_its_uniform_growth_in_mass(arm):
    # nori_frezza_arm(mass_scale=s) scales masses and inertias about the centres of mass
    # by s and keeps the lengths: the same inertial parameters.
    np.testing.assert_allclose(
        scaled_inertia(arm, 1.2).link_parameters(),
        plants.get("nori_frezza_arm", mass_scale=1.2).link_parameters(),
        rtol=1e-14,
    )


@pytest.mark.parametrize("factor", [0.0, -1.2, float("nan"), float("inf"), "1.2"])
def test_scaled_inertia_refuses_a_bad_factor(arm, factor):
    with pytest.raises(ValueError, match="positive"):
        scaled_inertia(arm, factor)


def test_scaled_inertia_refuses_a_plant_that_is_not_a_chain():
    with pytest.raises(TypeError, match="Chain"):
        scaled_inertia(plants.double_integrator(2), 1.2)


@eqx.filter_jit
def _hand_acceleration(arm, model, x, v):
    """y'' of the true arm under u = alpha_hat v + beta_hat from `model`, the applied u,
    and the hand mobility J M^-1 of the true arm, for a batch of states."""

    def one(x, v):
        alpha, beta = io_linearization(model, x)
        u = alpha @ v + beta
        q, qd = x[:2], x[2:]
        qdd = arm.dynamics(x, u)[2:]
        J = arm.output_jacobian(q)
        hand = J @ qdd + arm.jdot_qdot(q, qd)[:2]
        return hand, J @ jnp.linalg.solve(arm.mass_matrix(q), u)

    return jax.vmap(one)(x, v)


@pytest.mark.parametrize("scale", [0.8, 1.2, 2.0])
def test_a_uniform_mass_mismatch_is_a_hand_acceleration_disturbance(arm, scale):
    # u = alpha_hat v + beta_hat from a model with M, C scaled by s gives, on the true arm,
    # y'' = v + (1 - 1/s) J M^-1 u: the disturbance that the error dynamics (27) see.
    x = jnp.asarray(random_states(arm, 6, seed=3))
    v = jnp.asarray(np.random.default_rng(2).normal(0, 2, (6, 2)))
    hand, mobility_u = _hand_acceleration(arm, scaled_inertia(arm, scale), x, v)
    np.testing.assert_allclose(hand, v + (1 - 1 / scale) * mobility_u, rtol=1e-10, atol=1e-10)
    # The exact model gives y'' = v (eq. (35)).
    hand, _ = _hand_acceleration(arm, arm, x, v)
    np.testing.assert_allclose(hand, v, rtol=1e-10, atol=1e-10)
