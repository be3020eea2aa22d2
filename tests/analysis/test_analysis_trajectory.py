"""Trajectory metrics: closed forms, convergence, invariants, jit/vmap/grad, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.signal import find_peaks

import reachkit  # noqa: F401  (enables float64)
from reachkit.analysis import (
    VelocityProfile,
    control_energy,
    endpoint_error,
    integrated_squared_jerk,
    path_length,
    straightness,
    tangential_velocity,
    velocity_profile,
)

START = np.array([0.1, -0.2, 0.3])
AMPLITUDE = np.array([0.3, 0.1, -0.2])  # m
DURATION = 0.6  # s


def minimum_jerk(steps, start=START, amplitude=AMPLITUDE, duration=DURATION):
    """Minimum-jerk reach y(t) = y0 + D (10 s^3 - 15 s^4 + 6 s^5), s = t/T, sampled at steps+1."""
    s = np.linspace(0.0, 1.0, steps + 1)[:, None]
    return start + amplitude * (10 * s**3 - 15 * s**4 + 6 * s**5)


def semicircle(radius, points):
    angle = np.linspace(0.0, np.pi, points)
    return radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def rotation(angle, tilt):
    """A 3-D rotation: about z by `angle`, then about x by `tilt`."""
    c, s = np.cos(angle), np.sin(angle)
    ct, st_ = np.cos(tilt), np.sin(tilt)
    about_z = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    about_x = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st_], [0.0, st_, ct]])
    return about_x @ about_z


# ---------------------------------------------------------------- closed forms


def test_endpoint_error_is_distance_of_final_sample():
    positions = minimum_jerk(50)
    target = START + AMPLITUDE + np.array([0.03, 0.0, -0.04])
    assert float(endpoint_error(positions, target)) == pytest.approx(0.05, rel=1e-12)
    assert float(endpoint_error(positions, START + AMPLITUDE)) == pytest.approx(0.0, abs=1e-15)


def test_control_energy_of_a_constant_control_is_u_squared_times_duration():
    u = np.array([1.5, -2.0, 0.5])
    steps, duration = 40, 0.8
    controls = np.tile(u, (steps, 1))
    energy = control_energy(controls, duration / steps)
    assert float(energy) == pytest.approx(u @ u * duration, rel=1e-12)


def test_control_energy_is_exact_for_zero_order_hold():
    controls = np.random.default_rng(0).normal(size=(7, 2))
    dt = 0.01
    held = np.repeat(controls, 1000, axis=0)  # the same signal sampled 1000 times finer
    assert float(control_energy(controls, dt)) == pytest.approx(
        float(control_energy(held, dt / 1000)), rel=1e-12
    )


def test_semicircle_has_length_pi_r_and_straightness_one_half():
    radius = 0.25
    path = semicircle(radius, 2001)
    assert float(path_length(path)) == pytest.approx(np.pi * radius, rel=1e-6)
    assert float(straightness(path)) == pytest.approx(0.5, abs=1e-12)


def test_straightness_measures_distance_to_the_segment_not_the_line():
    # Overshoot along the line: 0 from the line, 0.5 from the segment's end.
    path = np.array([[0.0, 0.0], [1.5, 0.0], [1.0, 0.0]])
    assert float(straightness(path)) == pytest.approx(0.5, abs=1e-15)


def test_straightness_of_closed_and_stationary_paths():
    loop = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    assert float(straightness(loop)) == np.inf
    assert float(straightness(np.zeros((5, 2)))) == 0.0


def test_minimum_jerk_is_straight_single_peaked_and_symmetric():
    steps = 400
    dt = DURATION / steps
    positions = minimum_jerk(steps)
    distance = np.linalg.norm(AMPLITUDE)
    assert float(straightness(positions)) < 1e-12
    profile = velocity_profile(tangential_velocity(positions, dt), dt)
    assert isinstance(profile, VelocityProfile)
    assert int(profile.peak_count) == 1
    assert float(profile.symmetry) == pytest.approx(0.5, abs=1e-12)
    assert float(profile.asymmetry) < 1e-10
    assert float(profile.peak_time) == pytest.approx(DURATION / 2, abs=1e-12)
    assert float(profile.peak_speed) == pytest.approx(1.875 * distance / DURATION, rel=1e-4)


def test_symmetry_is_within_half_a_step_for_an_odd_number_of_steps():
    steps = 201
    dt = DURATION / steps
    profile = velocity_profile(tangential_velocity(minimum_jerk(steps), dt), dt)
    assert abs(float(profile.symmetry) - 0.5) <= 0.5 / steps + 1e-12
    assert float(profile.asymmetry) < 1e-10


def test_tangential_velocity_converges_at_second_order():
    errors = []
    for steps in (50, 100, 200):
        dt = DURATION / steps
        s = np.linspace(0.0, 1.0, steps + 1)
        exact = np.linalg.norm(AMPLITUDE) * 30 * s**2 * (1 - s) ** 2 / DURATION
        speed = tangential_velocity(minimum_jerk(steps), dt)
        errors.append(np.max(np.abs(np.asarray(speed) - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9), orders


def test_tangential_velocity_matches_numpy_gradient():
    positions = np.random.default_rng(1).normal(size=(9, 3))
    expected = np.linalg.norm(np.gradient(positions, 0.02, axis=0, edge_order=2), axis=1)
    np.testing.assert_allclose(tangential_velocity(positions, 0.02), expected, rtol=1e-12)


def test_integrated_squared_jerk_of_minimum_jerk_converges_to_720_d2_over_t5():
    exact = 720 * np.sum(AMPLITUDE**2) / DURATION**5
    errors = []
    for steps in (100, 200, 400):
        value = integrated_squared_jerk(minimum_jerk(steps), DURATION / steps)
        errors.append(abs(float(value) - exact))
    assert errors[-1] < 1e-3 * exact
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9), orders


def test_integrated_squared_jerk_is_exact_for_a_cubic():
    steps, duration = 10, 2.0
    t = np.linspace(0.0, duration, steps + 1)[:, None]
    coefficient = np.array([0.5, -1.0])  # y = c t^3, jerk 6c
    value = integrated_squared_jerk(coefficient * t**3, duration / steps)
    assert float(value) == pytest.approx(36 * coefficient @ coefficient * duration, rel=1e-10)


# ---------------------------------------------------------------- peak counting


def bumps(t, centres, heights, width=0.07):
    return sum(h * np.exp(-(((t - c) / width) ** 2)) for c, h in zip(centres, heights, strict=True))


def test_two_bump_profile_has_two_peaks():
    t = np.linspace(0.0, 1.0, 501)
    speed = bumps(t, [0.3, 0.7], [1.0, 0.6])
    profile = velocity_profile(speed, t[1])
    assert int(profile.peak_count) == 2
    assert float(profile.peak_time) == pytest.approx(0.3, abs=1e-12)
    assert float(profile.symmetry) == pytest.approx(0.3, abs=1e-12)
    assert float(profile.asymmetry) > 0.1


def test_ripples_below_the_threshold_are_not_peaks():
    t = np.linspace(0.0, 1.0, 1001)
    ripple = 0.01 * np.sin(2 * np.pi * 40 * t) ** 2
    one = velocity_profile(bumps(t, [0.5], [1.0]) + ripple, t[1])
    two = velocity_profile(bumps(t, [0.3, 0.7], [1.0, 0.8]) + ripple, t[1])
    assert int(one.peak_count) == 1
    assert int(two.peak_count) == 2
    assert (
        int(velocity_profile(bumps(t, [0.5], [1.0]) + ripple, t[1], threshold=0.0).peak_count) > 1
    )


def test_small_second_bump_counts_only_above_the_threshold():
    t = np.linspace(0.0, 1.0, 501)
    speed = bumps(t, [0.3, 0.7], [1.0, 0.03])
    assert int(velocity_profile(speed, t[1], threshold=0.05).peak_count) == 1
    assert int(velocity_profile(speed, t[1], threshold=0.01).peak_count) == 2


def test_two_submovements_give_two_peaks_in_tangential_velocity():
    steps = 200
    first = minimum_jerk(steps)
    second = minimum_jerk(steps, start=first[-1], amplitude=np.array([-0.1, 0.2, 0.1]))
    path = np.concatenate([first, np.repeat(first[-1:], 20, axis=0), second[1:]])
    dt = DURATION / steps
    assert int(velocity_profile(tangential_velocity(path, dt), dt).peak_count) == 2


def test_stationary_profile_has_no_peak():
    profile = velocity_profile(np.zeros(11), 0.1)
    assert int(profile.peak_count) == 0
    assert float(profile.asymmetry) == 0.0


@settings(max_examples=60, deadline=None)
@given(
    arrays(float, 30, elements=st.floats(0.0, 1.0)),
    st.floats(0.01, 0.9),
)
def test_peak_count_agrees_with_scipy_prominence(speed, threshold):
    height = threshold * speed.max()
    peaks, properties = find_peaks(speed, prominence=0.0)
    prominences = properties["prominences"]
    # Generic profiles only: no equal peaks, no prominence within rounding of the threshold.
    assume(len(np.unique(speed[peaks])) == len(peaks))
    assume(np.all(np.abs(prominences - height) > 1e-9))
    expected = int(np.sum(prominences > height))
    assert int(velocity_profile(speed, 0.01, threshold=threshold).peak_count) == expected


# ---------------------------------------------------------------- invariants

# One path shape, so that the eager calls compile once; coordinates on a 1e-3 grid,
# so that translation does not swamp them.

paths = arrays(
    float,
    (12, 3),
    elements=st.integers(-1000, 1000).map(lambda k: k / 1000),
)
transforms = st.tuples(
    st.floats(-np.pi, np.pi),
    st.floats(-np.pi, np.pi),
    st.floats(0.1, 10.0),
    arrays(float, 3, elements=st.floats(-5.0, 5.0)),
)


@settings(max_examples=40, deadline=None)
@given(paths, transforms)
def test_straightness_is_invariant_under_rotation_translation_and_scaling(path, transform):
    angle, tilt, scale, shift = transform
    assume(np.linalg.norm(path[-1] - path[0]) > 1e-3)
    moved = scale * path @ rotation(angle, tilt).T + shift
    assert float(straightness(moved)) == pytest.approx(float(straightness(path)), rel=1e-8)


@settings(max_examples=40, deadline=None)
@given(paths, transforms)
def test_profile_shape_is_invariant_under_rotation_translation_and_scaling(path, transform):
    angle, tilt, scale, shift = transform
    dt = 0.01
    speed = np.asarray(tangential_velocity(path, dt))
    top = np.sort(speed)[-2:]
    assume(top[1] - top[0] > 1e-6 * top[1] > 0)  # a unique sample maximum
    moved = scale * path @ rotation(angle, tilt).T + shift
    before = velocity_profile(speed, dt)
    after = velocity_profile(tangential_velocity(moved, dt), dt)
    assert float(after.symmetry) == float(before.symmetry)
    assert float(after.asymmetry) == pytest.approx(float(before.asymmetry), rel=1e-8, abs=1e-12)
    assert float(after.peak_speed) == pytest.approx(scale * float(before.peak_speed), rel=1e-8)


@settings(max_examples=40, deadline=None)
@given(paths)
def test_path_length_is_at_least_the_distance_between_endpoints(path):
    distance = np.linalg.norm(path[-1] - path[0])
    assert float(path_length(path)) >= distance * (1 - 1e-12)


# ---------------------------------------------------------------- transformations


def _batch():
    rng = np.random.default_rng(2)
    positions = np.cumsum(rng.normal(size=(5, 30, 2)), axis=1)
    positions[:, :4] = positions[:, :1]  # stationary start: zero-length segments
    controls = rng.normal(size=(5, 29, 2))
    targets = rng.normal(size=(5, 2))
    return positions, controls, targets


METRICS = {
    "endpoint_error": lambda p, u, y: endpoint_error(p, y),
    "control_energy": lambda p, u, y: control_energy(u, 0.01),
    "path_length": lambda p, u, y: path_length(p),
    "straightness": lambda p, u, y: straightness(p),
    "tangential_velocity": lambda p, u, y: tangential_velocity(p, 0.01),
    "velocity_profile": lambda p, u, y: velocity_profile(tangential_velocity(p, 0.01), 0.01),
    "integrated_squared_jerk": lambda p, u, y: integrated_squared_jerk(p, 0.01),
}


@pytest.mark.parametrize("name", METRICS)
def test_jit_and_vmap_agree_with_eager_calls(name):
    metric = METRICS[name]
    positions, controls, targets = _batch()
    batched = jax.jit(jax.vmap(metric))(positions, controls, targets)
    for k in range(len(positions)):
        eager = metric(positions[k], controls[k], targets[k])
        for got, expected in zip(jax.tree.leaves(batched), jax.tree.leaves(eager), strict=True):
            assert np.all(np.isfinite(got[k]))
            np.testing.assert_allclose(got[k], expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "name", ["endpoint_error", "path_length", "straightness", "integrated_squared_jerk"]
)
def test_gradients_are_finite_through_stationary_segments(name):
    metric = METRICS[name]
    positions, controls, targets = _batch()
    positions[0, -1] = targets[0]  # endpoint error at its minimum, zero distance
    gradient = jax.grad(metric)(positions[0], controls[0], targets[0])
    assert np.all(np.isfinite(gradient))
    speed_gradient = jax.grad(lambda p: jnp.sum(tangential_velocity(p, 0.01)))(positions[0])
    assert np.all(np.isfinite(speed_gradient))


def test_dt_can_be_traced():
    positions = minimum_jerk(40)
    value = jax.jit(integrated_squared_jerk)(positions, DURATION / 40)
    assert float(value) == pytest.approx(float(integrated_squared_jerk(positions, DURATION / 40)))


# ---------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: path_length(np.zeros(5)), r"positions must have shape \(steps\+1, d\)"),
        (lambda: straightness(np.zeros((2, 3, 4))), "positions must have shape"),
        (lambda: tangential_velocity(np.zeros((2, 3)), 0.1), "at least 3 samples"),
        (lambda: integrated_squared_jerk(np.zeros((3, 3)), 0.1), "at least 4 samples"),
        (lambda: endpoint_error(np.zeros((5, 3)), np.zeros(2)), r"target must have shape \(3\)"),
        (lambda: control_energy(np.zeros(5), 0.1), r"controls must have shape \(steps, nu\)"),
        (lambda: control_energy(np.zeros((5, 2)), 0.0), "dt must be positive"),
        (lambda: tangential_velocity(np.zeros((5, 2)), -0.1), "dt must be positive"),
        (lambda: integrated_squared_jerk(np.zeros((5, 2)), np.ones(2)), "dt must be a scalar"),
        (lambda: path_length(np.array([[0.0], [np.nan]])), "positions must be finite"),
        (lambda: velocity_profile(np.zeros((5, 2)), 0.1), r"speed must have shape \(steps\+1,\)"),
        (lambda: velocity_profile(np.zeros(1), 0.1), "at least 2 samples"),
        (lambda: velocity_profile(np.zeros(5), 0.0), "dt must be positive"),
        (
            lambda: velocity_profile(np.zeros(5), 0.1, threshold=1.0),
            r"threshold must be in \[0, 1\)",
        ),
    ],
)
def test_invalid_arguments_raise_value_errors(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_shape_errors_are_raised_under_jit():
    with pytest.raises(ValueError, match="at least 4 samples"):
        jax.jit(integrated_squared_jerk)(np.zeros((3, 2)), 0.1)
