"""Force fields at the hand (reachkit.analysis.fields): the spinal field of eq. (43)
against its closed form on the Table 1 arm, its operational-space form with gravity,
and the field measures on synthetic fields."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.analysis.fields import (
    angle_to_convergence_point,
    centre_jacobian,
    field_over_grid,
    operational_space_field,
    pairwise_direction_change,
    primitive_field,
)
from reachkit.control.primitives.primitive_set import TABLE4_GAIN, spinal_primitive_sets

T = 0.5
Y_C = (0.0, 0.45)


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


@pytest.fixture(scope="module")
def constant_set():
    return spinal_primitive_sets(Y_C, T)["constant"]


def _table1_start():
    """q0 = (pi/4, pi/2), its hand y0 and Lambda(q0) = (J M^-1 J^T)^-1 from Table 1:
    at q2 = pi/2 (cos q2 = 0) M11 = I1 + I2 + m1 c1^2 + m2 (l1^2 + c2^2), M12 = M22 =
    I2 + m2 c2^2; J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]]."""
    m1, m2, c1, c2, i1, i2, l1, l2 = 1.93, 1.52, 0.165, 0.19, 0.0141, 0.0188, 0.33, 0.34
    q1, q12 = np.pi / 4, 3 * np.pi / 4
    M = np.array(
        [
            [i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2), i2 + m2 * c2**2],
            [i2 + m2 * c2**2, i2 + m2 * c2**2],
        ]
    )
    J = np.array(
        [
            [-l1 * np.sin(q1) - l2 * np.sin(q12), -l2 * np.sin(q12)],
            [l1 * np.cos(q1) + l2 * np.cos(q12), l2 * np.cos(q12)],
        ]
    )
    y0 = np.array([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)])
    return np.array([q1, np.pi / 2]), y0, np.linalg.inv(J @ np.linalg.solve(M, J.T))


@pytest.mark.slow
def test_clamped_field_is_lambda_times_the_quintic_and_the_stiffness(arm, constant_set):
    # The limb held at x0: z = z0 = [y0, 0], z_d = [y0 + s d, s' d], d = y_c - y0 (Table 4's
    # quintic s), so phi = s'' d + G (z0 - z_d) = [s'' I - G_p s - G_v s'] d, [G_p, G_v] =
    # Table 4's G (eq. (26)),
    # and F = Lambda(q0) phi (eq. (43), no bias at rest without gravity). At t = 0 all of
    # s, s', s'' vanish; at T/2, s = 1/2, s' = 15 / (8 T), s'' = 0; at T, s = 1, s' = s'' = 0.
    q0, y0, lam = _table1_start()
    d = np.asarray(Y_C) - y0
    Gp, Gv = TABLE4_GAIN[:, :2], TABLE4_GAIN[:, 2:]
    times = np.array([0.0, T / 2, T])
    profiles = [(0.0, 0.0), (0.5, 15 / (8 * T)), (1.0, 0.0)]
    forces, operational, phis = field_over_grid(
        arm, constant_set, 0, jnp.asarray(q0[None]), jnp.asarray(times)
    )
    for n, (s, sd) in enumerate(profiles):
        phi = -(Gp * s + Gv * sd) @ d
        np.testing.assert_allclose(phis[n, 0], phi, rtol=1e-9, atol=1e-12)
        # Round-off of the 2 x 2 solves, relative to |F| ~ 1 N: 1e-12; the closed-form
        # Lambda and q0's trigonometry agree with the chain to 1e-15.
        np.testing.assert_allclose(forces[n, 0], lam @ phi, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(operational[n, 0], lam @ phi, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_with_gravity_eq_43_adds_the_static_force_to_lambda_phi(constant_set):
    # The Table 1 arm in a vertical plane (gravity along -y). beta(x0) = g(q0) at rest,
    # so J^-T (alpha phi + beta) = Lambda phi + J^-T g: the operational-space form is the
    # field of the movement, eq. (43) adds the weight.
    horizontal = plants.get("nori_frezza_arm")
    arm = eqx.tree_at(lambda c: c.gravity_vector, horizontal, jnp.array([0.0, -9.81, 0.0]))
    q0 = jnp.array([0.3, 1.4])
    force, phi = primitive_field(arm, constant_set, 0, q0, jnp.asarray(0.3 * T))
    static = np.linalg.solve(np.asarray(arm.output_jacobian(q0)).T, np.asarray(arm.gravity(q0)))
    assert np.linalg.norm(static) > 1.0  # the weight matters here
    expected = np.asarray(arm.operational_space_inertia(q0)) @ np.asarray(phi) + static
    np.testing.assert_allclose(force, expected, rtol=1e-10)
    np.testing.assert_allclose(operational_space_field(arm, q0, phi), expected - static, rtol=1e-10)


def test_field_inputs_are_validated(arm, constant_set):
    q0, t = jnp.array([0.8, 1.6]), jnp.asarray(0.1)
    with pytest.raises(ValueError, match="k must be"):
        primitive_field(arm, constant_set, 3, q0, t)
    with pytest.raises(ValueError, match="q0"):
        primitive_field(arm, constant_set, 0, jnp.zeros(3), t)
    with pytest.raises(TypeError, match="PrimitiveSet"):
        primitive_field(arm, TABLE4_GAIN, 0, q0, t)
    with pytest.raises(TypeError, match="mechanical"):
        operational_space_field(plants.double_integrator(2), q0, jnp.zeros(2))
    with pytest.raises(ValueError, match="phi"):
        operational_space_field(arm, q0, jnp.zeros(3))
    with pytest.raises(ValueError, match="times"):
        field_over_grid(arm, constant_set, 0, q0[None], jnp.zeros((2, 2)))
    with pytest.raises(ValueError, match="q0s"):
        field_over_grid(arm, constant_set, 0, q0, jnp.zeros(2))


# ----------------------------------------------------------------- measures


def test_pairwise_direction_change_is_the_largest_angle_between_valid_times():
    # Directions rotating by 0, 30, 90 deg: the largest pairwise change is 90.
    angles = np.radians([0.0, 30.0, 90.0])
    forces = np.stack([np.cos(angles), np.sin(angles)], -1)[:, None, :]
    valid = np.ones((3, 1), bool)
    np.testing.assert_allclose(pairwise_direction_change(forces, valid), [90.0])
    valid[2] = False
    np.testing.assert_allclose(pairwise_direction_change(forces, valid), [30.0])
    valid[1] = False  # one valid time: no change; none: no direction at all
    np.testing.assert_array_equal(pairwise_direction_change(forces, valid), [0.0])
    valid[0] = False
    assert np.isnan(pairwise_direction_change(forces, valid)[0])
    with pytest.raises(ValueError, match="valid"):
        pairwise_direction_change(forces, valid[:2])


def test_angle_to_convergence_point_of_fields_towards_away_and_across():
    positions = np.array([[1.0, 0.0], [0.0, 2.0], [-3.0, -3.0]])
    towards = -positions  # y_c = 0
    across = towards @ np.array([[0.0, -1.0], [1.0, 0.0]])
    forces = np.stack([towards, -towards, across, np.zeros_like(towards)])
    angle = angle_to_convergence_point(forces, positions, np.zeros(2))
    np.testing.assert_allclose(angle, [[0.0] * 3, [180.0] * 3, [90.0] * 3, [90.0] * 3])
    with pytest.raises(ValueError, match="y_c"):
        angle_to_convergence_point(forces, positions, np.zeros(3))


def test_centre_jacobian_recovers_a_linear_field():
    # A linear field F = A (y - y_c) on a grid: the central differences recover A exactly.
    A = np.array([[-3.0, 1.0], [0.5, -2.0]])
    xs = np.linspace(-1, 1, 5)
    gx, gy = np.meshgrid(xs, xs)
    positions = np.stack([gx.ravel(), gy.ravel()], -1)
    field = (positions @ A.T)[None]
    np.testing.assert_allclose(centre_jacobian(field, positions, 12)[0], A, atol=1e-12)
    with pytest.raises(ValueError, match="neighbour on both sides"):
        centre_jacobian(field, positions, 0)  # a corner
    with pytest.raises(ValueError, match="centre must be"):
        centre_jacobian(field, positions, 25)
