"""Joint-limit margin and Jacobian condition: closed forms, numpy reference, jit/vmap, errors."""

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit.analysis import jacobian_condition, joint_limit_margin

INF = np.inf


def two_link_jacobian(q, l1=0.3, l2=0.3):
    """Hand Jacobian of the planar 2-link arm, y = (l1 c1 + l2 c12, l1 s1 + l2 s12)."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


# ---------------------------------------------------------------- joint-limit margin

LOWER = np.array([-1.0, 0.0])
UPPER = np.array([1.0, 2.0])


@pytest.mark.parametrize(
    ("q", "expected"),
    [
        ([0.0, 1.0], 0.5),  # middle of both ranges
        ([0.5, 1.0], 0.25),
        ([1.0, 1.0], 0.0),  # at the upper limit of joint 0
        ([0.0, 0.0], 0.0),  # at the lower limit of joint 1
        ([1.5, 1.0], -0.25),  # outside by a quarter of the range
        ([0.0, -1.0], -0.5),
    ],
)
def test_joint_limit_margin_closed_forms(q, expected):
    assert float(joint_limit_margin(np.array(q), LOWER, UPPER)) == pytest.approx(expected)


def test_joint_limit_margin_is_the_minimum_over_the_trajectory():
    trajectory = np.array([[0.0, 1.0], [0.6, 1.0], [0.0, 1.9], [-0.2, 1.2]])
    assert float(joint_limit_margin(trajectory, LOWER, UPPER)) == pytest.approx(0.05)


def test_infinite_limits_give_an_infinite_margin_for_that_joint():
    lower, upper = np.array([-INF, -1.0]), np.array([INF, 1.0])
    assert float(joint_limit_margin(np.array([100.0, 0.5]), lower, upper)) == pytest.approx(0.25)
    assert float(joint_limit_margin(np.array([3.0]), np.array([-INF]), np.array([INF]))) == INF


@pytest.mark.parametrize(("q", "expected"), [(3.0, INF), (0.0, 0.0), (-1.0, -INF)])
def test_one_sided_limit_is_signed_infinity_or_zero(q, expected):
    assert float(joint_limit_margin(np.array([q]), np.array([0.0]), np.array([INF]))) == expected


@pytest.mark.parametrize(("q", "expected"), [(1.0, 0.0), (1.5, -INF)])
def test_fixed_joint_is_zero_at_its_value_and_minus_infinity_elsewhere(q, expected):
    assert float(joint_limit_margin(np.array([q]), np.array([1.0]), np.array([1.0]))) == expected


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-3.0, 3.0),
    st.floats(0.01, 5.0),
    st.floats(0.0, 1.0),
)
def test_margin_is_between_zero_and_one_half_inside_the_limits(lower, span, fraction):
    q = np.array([lower + fraction * span])
    margin = float(joint_limit_margin(q, np.array([lower]), np.array([lower + span])))
    assert -1e-12 <= margin <= 0.5 + 1e-12
    assert margin == pytest.approx(min(fraction, 1 - fraction), abs=1e-9)


# ---------------------------------------------------------------- Jacobian condition


@pytest.mark.parametrize("shape", [(2, 2), (2, 4), (3, 7), (6, 6)])
def test_jacobian_condition_matches_numpy(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(5):
        jacobian = rng.normal(size=shape)
        expected = np.linalg.cond(jacobian)
        assert float(jacobian_condition(jacobian)) == pytest.approx(expected, rel=1e-10)


def test_jacobian_condition_of_orthogonal_matrices_is_one():
    rng = np.random.default_rng(3)
    square, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    wide = np.linalg.qr(rng.normal(size=(5, 3)))[0].T  # 3 orthonormal rows in R^5
    assert float(jacobian_condition(square)) == pytest.approx(1.0, abs=1e-12)
    assert float(jacobian_condition(2.5 * wide)) == pytest.approx(1.0, abs=1e-12)


def test_two_link_arm_is_singular_when_stretched():
    condition = float(jacobian_condition(two_link_jacobian([0.4, 0.0])))
    assert condition > 1e12  # inf, or huge in floating point


def test_two_link_arm_at_right_angle_has_golden_ratio_squared_condition():
    # l1 = l2 = l, q2 = pi/2: J^T J = l^2 [[2, 1], [1, 1]], eigenvalues l^2 (3 +- sqrt 5)/2.
    golden = (1 + np.sqrt(5)) / 2
    for q1 in (0.0, 0.7, -2.0):
        condition = float(jacobian_condition(two_link_jacobian([q1, np.pi / 2])))
        assert condition == pytest.approx(golden**2, rel=1e-12)


def test_exactly_singular_jacobian_gives_infinity():
    assert float(jacobian_condition(np.zeros((2, 3)))) == INF
    assert float(jacobian_condition(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))) == INF


# ---------------------------------------------------------------- transformations


def test_jit_and_vmap_agree_with_eager_calls():
    rng = np.random.default_rng(4)
    trajectories = rng.uniform(-1.2, 1.2, size=(6, 10, 2))
    lower, upper = np.array([-1.0, -INF]), np.array([1.0, INF])
    margins = jax.jit(jax.vmap(joint_limit_margin, in_axes=(0, None, None)))(
        trajectories, lower, upper
    )
    postures = rng.uniform(-np.pi, np.pi, size=(6, 2))
    jacobians = np.stack([two_link_jacobian(q) for q in postures])
    conditions = jax.jit(jax.vmap(jacobian_condition))(jacobians)
    for k in range(6):
        assert float(margins[k]) == float(joint_limit_margin(trajectories[k], lower, upper))
        assert np.isfinite(float(margins[k]))
        eager = float(jacobian_condition(jacobians[k]))
        assert float(conditions[k]) == pytest.approx(eager, rel=1e-12)


def test_margin_gradient_is_finite_with_infinite_limits():
    lower, upper = np.array([-1.0, -INF]), np.array([1.0, INF])
    gradient = jax.grad(joint_limit_margin)(np.array([0.6, 3.0]), lower, upper)
    np.testing.assert_allclose(gradient, [-0.5, 0.0])


# ---------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: joint_limit_margin(np.zeros((2, 3, 2)), LOWER, UPPER), r"q must have shape"),
        (lambda: joint_limit_margin(np.zeros(3), LOWER, UPPER), r"lower must have shape \(3\)"),
        (lambda: joint_limit_margin(np.zeros(2), LOWER, UPPER[:1]), r"upper must have shape"),
        (lambda: joint_limit_margin(np.zeros(2), UPPER, LOWER), "lower <= upper"),
        (lambda: joint_limit_margin(np.zeros(2), [np.nan, 0.0], UPPER), "must not be NaN"),
        (lambda: joint_limit_margin([np.nan, 0.0], LOWER, UPPER), "q must be finite"),
        (lambda: jacobian_condition(np.zeros(3)), r"shape \(m, n\) with 1 <= m <= n"),
        (lambda: jacobian_condition(np.zeros((3, 2))), r"m <= n"),
        (lambda: jacobian_condition(np.full((2, 2), np.inf)), "jacobian must be finite"),
    ],
)
def test_invalid_arguments_raise_value_errors(call, message):
    with pytest.raises(ValueError, match=message):
        call()
