"""Table 1's angle convention for hoap2_arm (plants/hoap2_conventions.py): an
offset/sign map per joint that keeps the joint box, puts Table 1's lower corner at the
arm raised with the hand behind the head, and leaves eq. (28)'s
modulation unchanged."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.control.multiref import joint_limit_modulation
from reachkit.plants.hoap2_conventions import from_table1, table1_limits, to_table1

TABLE1_LOWER_DEG = np.array([-90.0, -180.0, -90.0, -115.0])  # the seed's Table 1


@pytest.fixture(scope="module")
def arm():
    return plants.get("hoap2_arm")


def test_round_trip_and_explicit_saa_map():
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (20, 4))
    np.testing.assert_allclose(from_table1(to_table1(q)), q, atol=1e-15)
    theta = to_table1(q)
    np.testing.assert_array_equal(theta[:, [0, 2, 3]], q[:, [0, 2, 3]])
    np.testing.assert_allclose(theta[:, 1], -np.pi - q[:, 1], atol=1e-15)


def test_box_keeps_the_seeds_lower_values_and_the_ranges(arm):
    lower, upper = table1_limits(arm.lower, arm.upper)
    np.testing.assert_allclose(np.rad2deg(lower), TABLE1_LOWER_DEG, atol=1e-12)
    np.testing.assert_allclose(upper - lower, arm.upper - arm.lower, atol=1e-15)


def test_lower_corner_is_the_raised_arm_with_the_hand_behind_the_head(arm):
    """hoap2_arm's own corner (-90, -180) hangs the arm down (the open question);
    Table 1's corner raises the upper arm along +z with the hand above the shoulder,
    on the midline side (+y for the right arm) and not in front (x <= 0)."""
    own = np.deg2rad([-90.0, -180.0, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(arm.fk(jnp.asarray(own))), [0, 0, -0.201], atol=1e-12)
    corner = from_table1(np.deg2rad(TABLE1_LOWER_DEG))
    elbow = np.asarray(arm.frame_pose(jnp.asarray(corner), 3)[1])
    np.testing.assert_allclose(elbow, [0, 0, 0.101], atol=1e-12)
    hand = np.asarray(arm.fk(jnp.asarray(corner)))
    # forearm direction (sin q4 cos q3, sin q4 sin q3, cos q4) at q3 = -90, q4 = -115 deg
    q4 = np.deg2rad(-115.0)
    np.testing.assert_allclose(
        hand, elbow + 0.1 * np.array([0, -np.sin(q4), np.cos(q4)]), atol=1e-12
    )
    assert hand[0] <= 1e-12 and hand[1] > 0.05 and hand[2] > 0


def test_eq28_modulation_is_the_same_in_both_conventions(arm):
    rng = np.random.default_rng(1)
    q = rng.uniform(np.asarray(arm.lower), np.asarray(arm.upper), (50, 4))
    lower, upper = table1_limits(arm.lower, arm.upper)
    for qi in q:
        np.testing.assert_allclose(
            joint_limit_modulation(to_table1(qi), lower, upper),
            joint_limit_modulation(qi, arm.lower, arm.upper),
            atol=1e-12,
        )


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 5)), 0.0, [np.nan, 0, 0, 0]])
def test_validation(bad):
    with pytest.raises(ValueError):
        to_table1(bad)
    with pytest.raises(ValueError):
        from_table1(bad)
