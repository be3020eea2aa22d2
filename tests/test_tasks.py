"""Centre-out reaching setups (reachkit.tasks.CentreOut) and batches of reaches
(reachkit.task.stack_reaches): the targets, tasks and initial states that the
reaching experiments and the benchmark hand to simulate_batch."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.task import Task, stack_reaches, stack_tasks
from reachkit.tasks import CentreOut

Q0 = (np.pi / 4, np.pi / 2)
T = 0.5


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


def test_circle_targets_lie_every_2pi_over_n_around_the_start(arm):
    reaches = CentreOut.circle(arm, Q0, 8, 0.12, T)
    # The Table 1 arm at q0 = (pi/4, pi/2): l1 (cos, sin)(pi/4) + l2 (cos, sin)(3 pi/4).
    hand = 0.33 * np.array([1, 1]) / np.sqrt(2) + 0.34 * np.array([-1, 1]) / np.sqrt(2)
    np.testing.assert_allclose(reaches.start, hand, atol=1e-15)
    np.testing.assert_array_equal(reaches.start_state, [*Q0, 0.0, 0.0])
    offsets = reaches.targets - reaches.start
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=-1), 0.12, rtol=1e-14)
    np.testing.assert_allclose(
        np.arctan2(offsets[:, 1], offsets[:, 0]) % (2 * np.pi),
        np.radians(45.0 * np.arange(8)),
        atol=1e-14,
    )
    assert len(reaches) == 8


def test_tasks_and_states_are_those_of_one_reach_per_target(arm):
    reaches = CentreOut.circle(arm, Q0, 5, 0.1, T)
    stacked = stack_tasks([Task.reach(t, T) for t in reaches.targets])
    for got, expected in zip(
        jax.tree.leaves(reaches.tasks()), jax.tree.leaves(stacked), strict=True
    ):
        assert got.dtype == expected.dtype
        np.testing.assert_array_equal(got, expected)
    assert reaches.tasks().space == "output"
    np.testing.assert_array_equal(reaches.initial_states(), np.tile(reaches.start_state, (5, 1)))


def test_repeat_repeats_each_reach_in_a_row(arm):
    reaches = CentreOut.circle(arm, Q0, 3, 0.1, T)
    twice = reaches.repeat(2)
    assert len(twice) == 6
    np.testing.assert_array_equal(twice.targets, np.repeat(reaches.targets, 2, axis=0))


def test_random_targets_follow_the_seed_and_the_radii(arm):
    reaches = CentreOut.random(arm, Q0, 500, (0.05, 0.15), T, seed=3)
    distance = np.linalg.norm(reaches.targets - reaches.start, axis=-1)
    assert 0.05 <= distance.min() and distance.max() <= 0.15
    np.testing.assert_allclose(distance, reaches.radii, rtol=1e-13)
    same = CentreOut.random(arm, Q0, 500, (0.05, 0.15), T, seed=3)
    np.testing.assert_array_equal(same.targets, reaches.targets)
    other = CentreOut.random(arm, Q0, 500, (0.05, 0.15), T, seed=4)
    assert not np.array_equal(other.targets, reaches.targets)


def test_stack_reaches_is_traceable():
    durations = jax.jit(lambda y: stack_reaches(y, T).duration)(jnp.zeros((3, 2)))
    np.testing.assert_array_equal(durations, [T] * 3)
    with pytest.raises(ValueError, match="batch, d"):
        stack_reaches(jnp.zeros(2), T)


@pytest.mark.parametrize(
    ("build", "error", "message"),
    [
        (lambda arm: CentreOut.circle(arm, Q0, 0, 0.1, T), ValueError, "n must be"),
        (lambda arm: CentreOut.circle(arm, Q0, 4, -0.1, T), ValueError, "radii must be"),
        (lambda arm: CentreOut.circle(arm, Q0, 4, 0.1, 0.0), ValueError, "movement_time"),
        (lambda arm: CentreOut.circle(arm, (0.1,), 4, 0.1, T), ValueError, "q0"),
        (lambda arm: CentreOut.circle(arm, Q0, 4, 0.5, T), ValueError, "beyond the reach"),
        (lambda arm: CentreOut.random(arm, Q0, 0, (0.05, 0.1), T), ValueError, "count must be"),
        (lambda arm: CentreOut.random(arm, Q0, 4, (0.1, 0.05), T), ValueError, "radii must be"),
        (lambda arm: CentreOut(arm, Q0, [0.0, 1.0], [0.1], T), ValueError, "radii"),
        (
            lambda arm: CentreOut.circle(plants.get("hoap2_arm"), np.zeros(4), 4, 0.1, T),
            ValueError,
            "planar",
        ),
        (lambda arm: CentreOut.circle("arm", Q0, 4, 0.1, T), TypeError, "limb"),
    ],
)
def test_bad_setups_are_refused(arm, build, error, message):
    with pytest.raises(error, match=message):
        build(arm)


def test_the_muscle_arm_starts_at_rest_with_zero_activation():
    muscle = plants.get("muscle_arm")
    reaches = CentreOut.circle(muscle, muscle.start_state()[:2], 8, 0.15, T)
    np.testing.assert_array_equal(reaches.start_state, muscle.start_state())
    distances = np.linalg.norm(reaches.targets - reaches.start, axis=1)
    np.testing.assert_allclose(distances, 0.15, rtol=1e-14)
