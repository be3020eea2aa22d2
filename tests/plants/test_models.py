"""The named models: their values, their closed forms, and the seeds' printed tables."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (float64)
from reachkit import plants
from reachkit.plants.models import HOAP2_LOWER_DEG, TLP_DENSITY

angles = st.floats(-np.pi, np.pi, allow_nan=False)
NF_ARM = plants.get("nori_frezza_arm")
HOAP2 = plants.get("hoap2_arm")


@jax.jit
def nf_terms(q, qd):
    """M, C, hand and g of the Nori-Frezza arm, compiled once for the property tests."""
    x = jnp.concatenate([q, qd])
    return NF_ARM.mass_matrix(q), NF_ARM.coriolis_matrix(q, qd), NF_ARM.output(x), NF_ARM.gravity(q)


hoap2_fk = jax.jit(lambda q: HOAP2.fk(q))
rates = st.floats(-5.0, 5.0, allow_nan=False)

# Nori-Frezza Table 1.
M1, C1, I1, L1 = 1.93, 0.165, 0.0141, 0.33
M2, C2, I2, L2 = 1.52, 0.19, 0.0188, 0.34


def nf_mass_matrix_from_table1(q2):
    """Textbook 2-link M(q) (inertias about the centres of mass) from Table 1's values."""
    a = I1 + I2 + M1 * C1**2 + M2 * (L1**2 + C2**2)
    b = M2 * L1 * C2
    d = I2 + M2 * C2**2
    return np.array([[a + 2 * b * np.cos(q2), d + b * np.cos(q2)], [d + b * np.cos(q2), d]])


def nf_table2_mass_matrix(q2):
    """M(q) exactly as printed in Nori-Frezza Table 2."""
    c = np.cos(q2)
    return np.array([[0.0953 * c + 0.1529, 0.0477 * c + 0.0368], [0.0477 * c + 0.0368, 0.0368]])


def nf_table2_coriolis(q2, qd1, qd2):
    """C(q, qd) as Table 2 means it (its first row is garbled: three entries are printed;
    we read the standard form -h qd2, -h (qd1 + qd2) with the printed h = 0.0477)."""
    h = 0.0477 * np.sin(q2)
    return np.array([[-h * qd2, -h * (qd1 + qd2)], [h * qd1, 0.0]])


@settings(max_examples=30, deadline=None)
@given(angles, angles, rates, rates)
def test_nori_frezza_arm_derives_from_table1(q1, q2, qd1, qd2):
    mass, coriolis, hand, gravity = nf_terms(jnp.array([q1, q2]), jnp.array([qd1, qd2]))
    np.testing.assert_allclose(mass, nf_mass_matrix_from_table1(q2), atol=1e-12)
    h = M2 * L1 * C2 * np.sin(q2)
    expected_c = np.array([[-h * qd2, -h * (qd1 + qd2)], [h * qd1, 0.0]])
    np.testing.assert_allclose(coriolis, expected_c, atol=1e-12)
    expected = [L1 * np.cos(q1) + L2 * np.cos(q1 + q2), L1 * np.sin(q1) + L2 * np.sin(q1 + q2)]
    np.testing.assert_allclose(hand, expected, atol=1e-12)
    np.testing.assert_allclose(gravity, 0.0, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(angles, rates, rates)
def test_table2_prints_m_and_c_at_half_the_table1_physics(q2, qd1, qd2):
    """Seed check: every coefficient of Table 2 is half of what Table 1 implies.

    The ratio is 2 to the printed precision (4 decimals: each doubled coefficient
    is within 1e-4 of ours, an entry with two coefficients within 2e-4 + 1e-4 |qd|
    for C): the physics of Table 1 (our model) is right and Table 2 is a misprint.
    """
    mass, c, _, _ = nf_terms(jnp.array([0.0, q2]), jnp.array([qd1, qd2]))
    np.testing.assert_allclose(mass, 2 * nf_table2_mass_matrix(q2), rtol=0, atol=2e-4)
    c_tol = 1e-4 * (abs(qd1) + abs(qd2)) + 1e-12
    np.testing.assert_allclose(c, 2 * nf_table2_coriolis(q2, qd1, qd2), rtol=0, atol=c_tol)
    # ... and it is not Table 1's physics as printed.
    assert not np.allclose(mass, nf_table2_mass_matrix(q2), rtol=0.1)


def test_table3_output_is_the_arm_with_x_and_y_exchanged():
    """Table 3's h measures the angles from the y axis: h_T3(q) = (y, x) of our hand."""
    arm = plants.get("nori_frezza_arm")
    q = jnp.array([0.4, 1.1])
    h_table3 = [
        0.33 * np.sin(q[0]) + 0.34 * np.sin(q[0] + q[1]),
        0.33 * np.cos(q[0]) + 0.34 * np.cos(q[0] + q[1]),
    ]
    np.testing.assert_allclose(np.asarray(arm.fk(q))[[1, 0]], h_table3, atol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_planar_family_matches_todorov_li_pan_5_1(n):
    arm = plants.get("planar_family", n=n)
    assert arm.nq == n and arm.ny == 2
    np.testing.assert_allclose(arm.fk(jnp.zeros(n)), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(arm.masses.sum(), 1.0)
    np.testing.assert_allclose(arm.masses, 1.0 / n)
    # Constant density: volume of link = mass / density = pi r^2 L, so r = 0.05 m for every n.
    length = 1.0 / n
    radius = np.sqrt(float(arm.masses[0]) / (TLP_DENSITY * np.pi * length))
    np.testing.assert_allclose(radius, 0.05)
    izz = arm.inertias[0, 2, 2]
    np.testing.assert_allclose(izz, (1.0 / n) * (3 * 0.05**2 + length**2) / 12)
    # A 1 m, 0.1 m diameter cylinder of that density weighs 1 kg.
    np.testing.assert_allclose(TLP_DENSITY * np.pi * 0.05**2 * 1.0, 1.0)


def test_planar_family_two_links_closed_form_inertia():
    """For n = 1 the family is one 1 m cylinder: M = I_zz + m (L/2)^2 about the joint."""
    arm = plants.planar_family(1)
    expected = (3 * 0.05**2 + 1.0) / 12 + 0.25
    np.testing.assert_allclose(arm.mass_matrix(jnp.zeros(1)), [[expected]], rtol=1e-12)


def rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


@settings(max_examples=30, deadline=None)
@given(st.lists(angles, min_size=4, max_size=4))
def test_hoap2_kinematics_follow_the_reference_formula(q):
    """p = R_y(q1) R_z(q2) R_x(q3) (T(0.101) + R_y(q4) T(0.100)) (shared/reference/hoap2_arm.md)."""
    shoulder = rot("y", q[0]) @ rot("z", q[1]) @ rot("x", q[2])
    expected = shoulder @ (np.array([0.101, 0, 0]) + rot("y", q[3]) @ np.array([0.100, 0, 0]))
    np.testing.assert_allclose(hoap2_fk(jnp.array(q)), expected, atol=1e-12)


def test_hoap2_limits_keep_the_seeds_lower_bounds():
    arm = plants.get("hoap2_arm")
    np.testing.assert_allclose(np.rad2deg(arm.lower), [-90, -180, -90, -115])
    np.testing.assert_allclose(np.rad2deg(arm.lower), HOAP2_LOWER_DEG)
    assert np.all(arm.upper > arm.lower)
    assert arm.joint_types == ("revolute",) * 4 and arm.ny == 3


def test_hoap2_mass_matrix_is_singular_only_in_the_gimbal_configuration():
    arm = plants.get("hoap2_arm")
    assert np.linalg.eigvalsh(arm.mass_matrix(jnp.array([0.3, -0.4, 0.2, -1.0]))).min() > 1e-8
    gimbal = arm.mass_matrix(jnp.array([0.3, -np.pi / 2, 0.2, -1.0]))
    assert np.linalg.eigvalsh(gimbal).min() < 1e-12


def test_telescopic_arm_dimensions_and_output():
    arm = plants.get("telescopic_arm")
    assert (arm.nx, arm.nu, arm.ny) == (9, 3, 1)
    x = jnp.array([0.2, 0.5, 0, 0, 0, 0, 0, 1.0, 0.4])
    np.testing.assert_allclose(arm.output(x), [0.7])
    # Activation dynamics: a' = (u - a) / 40 ms.
    u = jnp.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(arm.dynamics(x, u)[4:7], u / 0.04)


def test_double_integrator_is_the_linearized_chain():
    plant = plants.get("double_integrator", dim=2)
    x, u = jnp.array([1.0, 2.0, 3.0, 4.0]), jnp.array([5.0, 6.0])
    np.testing.assert_allclose(plant.dynamics(x, u), [3, 4, 5, 6])
    np.testing.assert_allclose(plant.output(x), [1, 2])


def test_unknown_model_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown model 'nope'.*nori_frezza_arm.*planar_family"):
        plants.get("nope")


def test_registry_describes_every_model():
    for name in plants.names():
        info = plants.describe(name)
        assert info["nx"] > 0 and info["nu"] > 0 and info["ny"] > 0 and info["summary"]


@pytest.mark.parametrize("bad", [0, -1, 2.5])
def test_planar_family_refuses_bad_sizes(bad):
    with pytest.raises(ValueError, match="positive integer"):
        plants.planar_family(bad)


def test_telescopic_arm_is_its_skeleton_driven_through_the_moment_arms():
    """The linear plant's accelerations are the skeleton's forward dynamics under
    tau = R f, with f_i = a_i - b qd_i - k (q_i - rest) (Todorov-Li-Pan 5.3)."""
    from reachkit.plants import AbstractMechanicalPlant
    from reachkit.plants.models import TELESCOPIC_MOMENT_ARMS

    arm, skeleton = plants.get("telescopic_arm"), plants.get("telescopic_skeleton")
    assert isinstance(skeleton, AbstractMechanicalPlant)
    np.testing.assert_allclose(skeleton.mass_matrix(jnp.zeros(2)), [[2.0, 1.0], [1.0, 1.0]])
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, a = rng.normal(size=2), rng.normal(size=2), rng.normal(size=3)
        x = np.concatenate([q, qd, a, [1.0, 0.2]])
        lengths = np.array([q[0], q[1], q[0] + q[1]])
        rates = np.array([qd[0], qd[1], qd[0] + qd[1]])
        forces = a - 10.0 * rates - 10.0 * (lengths - 0.3)
        tau = TELESCOPIC_MOMENT_ARMS @ forces
        qdd = skeleton.forward_dynamics(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau))
        np.testing.assert_allclose(arm.dynamics(jnp.asarray(x), jnp.zeros(3))[2:4], qdd, atol=1e-12)
        assert np.allclose(skeleton.output(jnp.concatenate([q, qd])), q[0] + q[1])
