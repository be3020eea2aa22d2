"""Minimum-jerk quintics: boundary conditions, the Flash-Hogan closed form, re-planning."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit.control.optimal.minimum_jerk import (
    follow_schedule,
    minimum_jerk,
    plan_toward,
    quintic_coefficients,
    quintic_state,
    reference_at,
)
from reachkit.task import Task

STATE = st.floats(-2.0, 2.0, allow_nan=False)


def boundary_values(coefficients, duration):
    """(p, v, a) at t = 0 and t = T, evaluated from the monomial form with NumPy."""
    c = np.asarray(coefficients)

    def at(t):
        p = sum(c[k] * t**k for k in range(6))
        v = sum(k * c[k] * t ** (k - 1) for k in range(1, 6))
        a = sum(k * (k - 1) * c[k] * t ** (k - 2) for k in range(2, 6))
        return np.array([p, v, a])

    return at(0.0), at(duration)


def check_boundary(start, end, duration, coefficients):
    got0, got1 = boundary_values(coefficients, duration)
    scale = 1.0 + np.abs(np.array([start, end])).max()
    np.testing.assert_allclose(got0, np.array(start), atol=1e-9 * scale, err_msg="at t = 0")
    np.testing.assert_allclose(got1, np.array(end), atol=1e-9 * scale, err_msg="at t = T")
    # quintic_state evaluates the same polynomial.
    state = np.array(quintic_state(coefficients, duration))
    np.testing.assert_allclose(state, got1, atol=1e-9 * scale, err_msg="quintic_state at T")


# ---------------------------------------------------------------- boundary conditions


@settings(max_examples=25, deadline=None)
@given(p0=STATE, v0=STATE, p1=STATE, v1=STATE, a=STATE, duration=st.floats(0.2, 3.0))
def test_quintic_meets_boundary_conditions_with_equal_end_accelerations(
    p0, v0, p1, v1, a, duration
):
    start, end = (p0, v0, a), (p1, v1, a)
    c = quintic_coefficients(
        tuple(jnp.array([s]) for s in start), tuple(jnp.array([e]) for e in end), duration
    )
    check_boundary(start, end, duration, c[:, 0])


@settings(max_examples=25, deadline=None)
@given(p0=STATE, v0=STATE, a0=STATE, p1=STATE, v1=STATE, a1=STATE, duration=st.floats(0.2, 3.0))
def test_quintic_meets_all_six_boundary_conditions(p0, v0, a0, p1, v1, a1, duration):
    start, end = (p0, v0, a0), (p1, v1, a1)
    c = quintic_coefficients(
        tuple(jnp.array([s]) for s in start), tuple(jnp.array([e]) for e in end), duration
    )
    check_boundary(start, end, duration, c[:, 0])


def test_quintic_reaches_a_nonzero_final_acceleration():
    zero = jnp.zeros(1)
    c = quintic_coefficients((zero, zero, zero), (zero, zero, jnp.ones(1)), 1.0)
    p, v, a = quintic_state(c, 1.0)
    np.testing.assert_allclose([p[0], v[0], a[0]], [0.0, 0.0, 1.0], atol=1e-12)


def test_quintic_is_vectorised_over_dimensions():
    rng = np.random.default_rng(0)
    start = tuple(jnp.asarray(rng.normal(size=3)) for _ in range(3))
    end = (jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3)), start[2])
    c = quintic_coefficients(start, end, 0.7)
    assert c.shape == (6, 3)
    for i in range(3):
        check_boundary(
            tuple(float(s[i]) for s in start), tuple(float(e[i]) for e in end), 0.7, c[:, i]
        )


def test_quintic_state_derivatives_match_autodiff():
    rng = np.random.default_rng(1)
    c = jnp.asarray(rng.normal(size=(6, 2)))
    t = 0.37
    position = lambda s: quintic_state(c, s)[0]  # noqa: E731
    _, velocity, acceleration = quintic_state(c, t)
    np.testing.assert_allclose(jax.jit(jax.jacfwd(position))(t), velocity, rtol=1e-12)
    second = jax.jit(jax.jacfwd(jax.jacfwd(position)))(t)
    np.testing.assert_allclose(second, acceleration, rtol=1e-12)


# ---------------------------------------------------------------- Flash-Hogan closed form


def test_rest_to_rest_equals_flash_hogan_closed_form():
    start, goal, duration = np.array([0.1, -0.3]), np.array([0.4, 0.2]), 0.8
    distance = goal - start
    for t in np.linspace(0.0, duration, 17):
        s = t / duration
        p, v, a = minimum_jerk(start, goal, duration, t)
        expected_p = start + distance * (10 * s**3 - 15 * s**4 + 6 * s**5)
        expected_v = distance * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        expected_a = distance * (60 * s - 180 * s**2 + 120 * s**3) / duration**2
        np.testing.assert_allclose(p, expected_p, atol=1e-14)
        np.testing.assert_allclose(v, expected_v, atol=1e-13)
        np.testing.assert_allclose(a, expected_a, atol=1e-12)


def test_minimum_jerk_holds_the_goal_after_the_movement_time():
    for t in (0.8, 1.0, 5.0):
        p, v, a = minimum_jerk(np.array([0.0]), np.array([0.5]), 0.8, t)
        np.testing.assert_array_equal([p[0], v[0], a[0]], [0.5, 0.0, 0.0])


def test_peak_speed_is_15_over_8_of_the_mean_speed():
    """The bell-shaped profile peaks at s = 1/2 with speed 1.875 D / T."""
    _, v, _ = minimum_jerk(np.array([0.0]), np.array([0.3]), 0.6, 0.3)
    assert float(v[0]) == pytest.approx(1.875 * 0.3 / 0.6, rel=1e-13)


# ---------------------------------------------------------------- plans and re-planning


def rest(d=1):
    return (jnp.zeros(d), jnp.zeros(d), jnp.zeros(d))


def test_plan_toward_a_moving_target_arrives_with_its_position_and_velocity():
    task = Task.moving([0.2], [0.5], 0.6)
    plan = plan_toward(task, jnp.asarray(0), jnp.asarray(0.0), rest())
    p, v, a = quintic_state(plan.coefficients, 0.6)
    np.testing.assert_allclose([p[0], v[0], a[0]], [0.2 + 0.5 * 0.6, 0.5, 0.0], atol=1e-12)
    # After T the reference is the target itself.
    for t in (0.6, 0.9):
        r, rd, rdd = reference_at(task, plan, t)
        np.testing.assert_allclose(r, task.target_at(t), atol=1e-12)
        np.testing.assert_allclose([rd[0], rdd[0]], [0.5, 0.0], atol=1e-15)


def reference_samples(task, times):
    """Follow the schedule step by step (as the controller does); stack (p, v, a)."""
    plan = plan_toward(task, jnp.asarray(0), jnp.asarray(0.0), rest(task.dim))

    def step(plan, t):
        plan = follow_schedule(task, plan, t)
        return plan, jnp.stack(reference_at(task, plan, t))

    _, samples = jax.lax.scan(step, plan, jnp.asarray(times))
    return np.asarray(samples)[:, :, 0]


DT = 1e-3


def test_follow_schedule_keeps_position_and_velocity_continuous_across_a_jump():
    # The jump happens at the peak speed of the first reach (zero acceleration there).
    task = Task.jumps([[0.1], [0.3]], [0.0, 0.25], 0.5)
    times = DT * np.arange(1001)
    samples = reference_samples(task, times)
    p, v, a = samples.T
    k = 250  # index of the jump
    # Increments across the jump are as small as elsewhere (O(dt) with bounded derivatives).
    assert abs(p[k + 1] - p[k]) <= DT * np.abs(v).max() * 1.01
    assert abs(p[k] - p[k - 1]) <= DT * np.abs(v).max() * 1.01
    assert abs(v[k + 1] - v[k - 1]) <= 2 * DT * np.abs(a).max() * 1.01
    # It re-planned: the second goal is reached T after the jump and held.
    np.testing.assert_allclose(p[750:], 0.3, atol=1e-12)
    np.testing.assert_allclose(v[750:], 0.0, atol=1e-12)
    # Before the jump it is the first minimum-jerk reach.
    s = times[:250] / 0.5
    np.testing.assert_allclose(p[:250], 0.1 * (10 * s**3 - 15 * s**4 + 6 * s**5), atol=1e-13)


def test_replanned_reference_is_continuous_at_arrival_after_a_jump_during_acceleration():
    # At s = 1/4 the first reach accelerates (a0 = 5.625 D / T^2).
    task = Task.jumps([[0.1], [0.3]], [0.0, 0.125], 0.5)
    samples = reference_samples(task, DT * np.arange(1001))
    p = samples[:, 0]
    arrival = 625
    assert abs(p[arrival] - p[arrival - 1]) < 1e-3
    assert p.max() < 0.3 + 1e-3


def test_follow_schedule_keeps_the_plan_while_the_segment_is_unchanged():
    task = Task.jumps([[0.1], [0.3]], [0.0, 0.5], 0.4)
    plan = plan_toward(task, jnp.asarray(0), jnp.asarray(0.0), rest())
    same = follow_schedule(task, plan, 0.3)
    np.testing.assert_array_equal(same.coefficients, plan.coefficients)
    assert int(same.segment) == 0
    switched = follow_schedule(task, plan, 0.5)
    assert int(switched.segment) == 1 and float(switched.start_time) == 0.5
