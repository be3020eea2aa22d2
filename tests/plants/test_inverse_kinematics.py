"""Analytic inverse kinematics of the planar two-link arm (reachkit.plants.inverse_kinematics):
forward kinematics of the solution returns the positions, on the elbow branch q2 > 0."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.plants.inverse_kinematics import elbow_inverse_kinematics, link_lengths


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


def test_link_lengths_of_the_table1_arm(arm):
    np.testing.assert_allclose(link_lengths(arm), (0.33, 0.34), atol=1e-12)
    grown = plants.get("nori_frezza_arm", length_scale=(2.0, 0.5))
    np.testing.assert_allclose(link_lengths(grown), (0.66, 0.17), atol=1e-12)


def test_the_nf_fig2_start_is_recovered(arm):
    q = elbow_inverse_kinematics(arm, [[-0.00707107, 0.47376154]])
    np.testing.assert_allclose(q[0], (np.pi / 4, np.pi / 2), atol=1e-7)


def test_forward_kinematics_of_the_solution_returns_the_positions(arm):
    # Random positions over the open annulus |l1 - l2| < r < l1 + l2, away from its
    # boundary (where q2 -> 0 or pi and the arccos loses digits as sqrt of round-off).
    rng = np.random.default_rng(0)
    r = rng.uniform(0.05, 0.65, 50)
    a = rng.uniform(-np.pi, np.pi, 50)
    positions = r[:, None] * np.stack([np.cos(a), np.sin(a)], -1)
    q = elbow_inverse_kinematics(arm, positions)
    assert np.all((q[:, 1] > 0) & (q[:, 1] < np.pi))
    hands = np.asarray(jax.vmap(lambda qk: arm.fk(qk)[:2])(jnp.asarray(q)))
    np.testing.assert_allclose(hands, positions, atol=1e-12)


def test_inputs_are_validated(arm):
    with pytest.raises(ValueError, match="outside the open workspace"):
        elbow_inverse_kinematics(arm, [[1.0, 0.0]])
    with pytest.raises(ValueError, match="outside the open workspace"):
        elbow_inverse_kinematics(arm, [[0.0, 0.0]])  # r < |l1 - l2|
    with pytest.raises(ValueError, match="positions"):
        elbow_inverse_kinematics(arm, [0.1, 0.4])
    with pytest.raises(ValueError, match="positions"):
        elbow_inverse_kinematics(arm, [[np.nan, 0.4]])
    with pytest.raises(ValueError, match="two-link"):
        link_lengths(plants.get("planar_family", n=3))
    with pytest.raises(TypeError, match="Chain"):
        link_lengths(plants.double_integrator(2))
