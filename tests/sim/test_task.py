"""Tasks and target schedules: closed forms of `target_at`, stacking, validation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit.task import Task, stack_tasks

# ---------------------------------------------------------------- closed forms


def test_reach_is_one_constant_segment():
    task = Task.reach([0.3, -0.1], 0.5)
    assert task.targets.shape == (1, 2) and task.switch_times.shape == (1,)
    assert task.dim == 2 and task.space == "output"
    for t in (0.0, 0.2, 0.5, 3.0):
        np.testing.assert_array_equal(task.target_at(t), [0.3, -0.1])
        assert int(task.segment_at(t)) == 0


def test_reach_accepts_a_scalar_target():
    task = Task.reach(0.25, 1.0, space="joint")
    assert task.targets.shape == (1, 1) and task.space == "joint"
    np.testing.assert_array_equal(task.target_at(0.7), [0.25])


def test_jumps_switch_at_the_given_times_right_continuous():
    targets = np.array([[0.0, 1.0], [2.0, 3.0], [-1.0, 0.5]])
    task = Task.jumps(targets, [0.0, 0.3, 0.8], 0.4)
    cases = [(0.0, 0), (0.29999, 0), (0.3, 1), (0.5, 1), (0.79999, 1), (0.8, 2), (10.0, 2)]
    for t, k in cases:
        assert int(task.segment_at(t)) == k, t
        np.testing.assert_array_equal(task.target_at(t), targets[k])
    # Before the schedule starts the first segment holds.
    assert int(task.segment_at(-1.0)) == 0


def test_moving_target_is_start_plus_velocity_times_t():
    start, velocity = np.array([0.1, 0.2]), np.array([0.05, -0.3])
    task = Task.moving(start, velocity, 0.5)
    times = np.linspace(0.0, 2.0, 9)
    got = jax.vmap(task.target_at)(jnp.asarray(times))
    np.testing.assert_allclose(got, start + velocity * times[:, None], rtol=0, atol=1e-15)


def test_moving_broadcasts_a_scalar_velocity():
    task = Task.moving([0.0, 1.0, 2.0], 0.5, 1.0)
    np.testing.assert_allclose(task.target_at(2.0), [1.0, 2.0, 3.0], atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(
    times=st.lists(st.floats(0.01, 5.0, allow_nan=False), min_size=1, max_size=4, unique=True).map(
        sorted
    ),
    seed=st.integers(0, 2**31 - 1),
    probe=st.floats(-1.0, 6.0, allow_nan=False),
)
def test_piecewise_linear_schedule_matches_a_python_reference(times, seed, probe):
    """target_at equals the piecewise definition evaluated by plain Python."""
    rng = np.random.default_rng(seed)
    switch = np.array([0.0, *times])
    targets = rng.normal(size=(switch.size, 3))
    velocities = rng.normal(size=(switch.size, 3))
    task = Task(
        jnp.asarray(targets), jnp.asarray(switch), jnp.asarray(velocities), jnp.asarray(0.5)
    )
    k = max([i for i, s in enumerate(switch) if s <= probe], default=0)
    expected = targets[k] + velocities[k] * (probe - switch[k])
    np.testing.assert_allclose(task.target_at(probe), expected, rtol=1e-13, atol=1e-13)
    assert int(task.segment_at(probe)) == k


def test_target_at_jits_and_vmaps():
    task = Task.jumps([[0.0], [1.0]], [0.0, 0.5], 0.3)
    times = jnp.array([0.0, 0.49, 0.5, 0.9])
    got = jax.jit(jax.vmap(task.target_at))(times)
    np.testing.assert_array_equal(got[:, 0], [0.0, 0.0, 1.0, 1.0])


# ---------------------------------------------------------------- stacking


def test_stack_tasks_adds_a_leading_batch_axis():
    tasks = [Task.jumps([[0.1 * i], [0.2 * i]], [0.0, 0.4], 0.5 + i) for i in range(3)]
    batch = stack_tasks(tasks)
    assert batch.targets.shape == (3, 2, 1)
    assert batch.switch_times.shape == (3, 2)
    assert batch.velocities.shape == (3, 2, 1)
    assert batch.duration.shape == (3,)
    np.testing.assert_array_equal(batch.duration, [0.5, 1.5, 2.5])
    # vmapping target_at over the batch gives each task's own schedule.
    got = jax.vmap(lambda task: task.target_at(0.45))(batch)
    np.testing.assert_allclose(got[:, 0], [0.0, 0.2, 0.4], atol=1e-15)


def test_stack_tasks_rejects_mixed_spaces_and_empty_lists():
    with pytest.raises(ValueError, match="one space"):
        stack_tasks([Task.reach([0.0], 1.0), Task.reach([0.0], 1.0, space="joint")])
    with pytest.raises(ValueError, match="non-empty"):
        stack_tasks([])


# ---------------------------------------------------------------- errors


def test_decreasing_or_repeated_switch_times_are_rejected():
    with pytest.raises(ValueError, match="switch times must start at 0 and increase"):
        Task.jumps([[0.0], [1.0], [2.0]], [0.0, 0.5, 0.3], 1.0)
    with pytest.raises(ValueError, match="switch times must start at 0 and increase"):
        Task.jumps([[0.0], [1.0]], [0.0, 0.0], 1.0)


def test_schedule_must_start_at_zero():
    with pytest.raises(ValueError, match="start at 0"):
        Task.jumps([[0.0], [1.0]], [0.1, 0.5], 1.0)


@pytest.mark.parametrize("duration", [0.0, -0.5])
def test_non_positive_duration_is_rejected(duration):
    with pytest.raises(ValueError, match="duration must be positive"):
        Task.reach([0.1, 0.2], duration)


def test_mismatched_shapes_are_rejected():
    with pytest.raises(ValueError, match="switch_times"):
        Task.jumps([[0.0], [1.0]], [0.0], 1.0)
    with pytest.raises(ValueError, match=r"targets must be \(segments, d\)"):
        Task.jumps([0.0, 1.0], [0.0, 0.5], 1.0)
    with pytest.raises(ValueError, match="velocities must have the targets' shape"):
        Task(jnp.zeros((2, 2)), jnp.array([0.0, 1.0]), jnp.zeros((2, 3)), jnp.asarray(1.0))


def test_unknown_space_and_non_finite_values_are_rejected():
    with pytest.raises(ValueError, match="task space must be one of"):
        Task.reach([0.0], 1.0, space="cartesian")
    with pytest.raises(ValueError, match="targets must be finite"):
        Task.reach([np.nan], 1.0)
    with pytest.raises(ValueError, match="velocities must be finite"):
        Task.moving([0.0], np.inf, 1.0)
