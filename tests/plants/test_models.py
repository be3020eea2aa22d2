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


# --------------------------------------------------- pointer arm (Todorov-Li-Pan 2.2)
POINTER = plants.get("pointer_arm")
FAMILY3 = plants.planar_family(3)


@jax.jit
def pointer_terms(q):
    """Both tips, the task output and the mass matrices of the pointer arm and its arm."""
    x = jnp.concatenate([q, jnp.zeros(3)])
    return (
        plants.pointer_tips(POINTER, q),
        POINTER.output(x),
        FAMILY3.fk(q)[:2],
        POINTER.mass_matrix(q),
        FAMILY3.mass_matrix(q),
    )


@settings(max_examples=20, deadline=None)
@given(q=st.tuples(angles, angles, angles))
def test_pointer_tips_match_the_closed_form(q):
    """Hand h = (1/3) sum_i (cos phi_i, sin phi_i), phi_i = q1 + .. + qi; the pointer
    across the hand: TIP 1,2 = h +- 0.125 m (cos(phi_3 + pi/2), sin(phi_3 + pi/2))."""
    q = np.array(q)
    phi = np.cumsum(q)
    hand = np.array([np.cos(phi).sum(), np.sin(phi).sum()]) / 3
    across = np.array([np.cos(phi[-1] + np.pi / 2), np.sin(phi[-1] + np.pi / 2)])
    tips, output, family_hand, mass, family_mass = pointer_terms(q)
    np.testing.assert_allclose(tips, [hand + 0.125 * across, hand - 0.125 * across], atol=1e-12)
    np.testing.assert_allclose(output, tips[0], atol=1e-15)  # the task output is TIP 1
    np.testing.assert_allclose(tips.mean(axis=0), family_hand, atol=1e-12)  # centred at the hand
    np.testing.assert_allclose(mass, family_mass, rtol=1e-12)  # a massless pointer


def test_pointer_along_the_last_link_extends_the_straight_arm():
    arm = plants.pointer_arm(angle=0.0)
    np.testing.assert_allclose(plants.pointer_tips(arm, jnp.zeros(3)), [[1.125, 0], [0.875, 0]])


def test_pointer_targets_are_reached_by_tip_1():
    """Each target has a well-conditioned IK solution: TIP 1 on it to 1e-9 m."""
    from reachkit.analysis import jacobian_condition
    from reachkit.plants.inverse_kinematics import numerical_inverse_kinematics
    from reachkit.plants.models import POINTER_TARGETS

    spread = np.linalg.norm(POINTER_TARGETS[:, None] - POINTER_TARGETS[None], axis=-1)
    np.testing.assert_allclose(spread[~np.eye(3, dtype=bool)], 0.25 * np.sqrt(3), rtol=1e-12)
    seeds = jnp.array([[-0.5, 1.2, 1.2]])

    @jax.jit
    @jax.vmap
    def solve(target):
        solutions, residuals = numerical_inverse_kinematics(POINTER, target, seeds)
        tips = plants.pointer_tips(POINTER, solutions[0])
        return residuals[0], tips[0], jacobian_condition(POINTER.output_jacobian(solutions[0]))

    residuals, tip1, condition = solve(jnp.asarray(POINTER_TARGETS))
    assert np.all(residuals < 1e-9), residuals
    np.testing.assert_allclose(tip1, POINTER_TARGETS, atol=1e-9)
    assert np.all(condition < 20), condition


def test_pointer_tips_refuse_other_chains():
    with pytest.raises(ValueError, match="built by pointer_arm"):
        plants.pointer_tips(FAMILY3, jnp.zeros(3))
    with pytest.raises(TypeError, match="Chain"):
        plants.pointer_tips(plants.get("double_integrator"), jnp.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        plants.pointer_arm(angle=np.nan)


def test_planar_family_with_gravity_pulls_along_minus_y():
    """g(q) of the 2-link arm in the vertical plane against the closed form
    g1 = g (m1 c1 cos q1 + m2 (l1 cos q1 + c2 cos(q1 + q2))), g2 = g m2 c2 cos(q1 + q2)
    (links of 0.5 kg, 0.5 m, centres at 0.25 m), zero in the horizontal plane; the hand
    state is [p; J qd]."""
    arm, flat = plants.planar_family(2, gravity=9.81), plants.planar_family(2)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-np.pi, np.pi, (4, 2)):
        c1, c12 = np.cos(q[0]), np.cos(q.sum())
        expected = 9.81 * np.array(
            [0.5 * 0.25 * c1 + 0.5 * (0.5 * c1 + 0.25 * c12), 0.5 * 0.25 * c12]
        )
        np.testing.assert_allclose(arm.gravity(jnp.asarray(q)), expected, atol=1e-13)
        np.testing.assert_allclose(flat.gravity(jnp.asarray(q)), 0.0, atol=0)
    x = jnp.asarray(rng.normal(size=4))
    np.testing.assert_allclose(
        arm.hand_state(x),
        np.concatenate([arm.output(x), arm.output_jacobian(x[:2]) @ x[2:]]),
        rtol=1e-15,
    )
    with pytest.raises(ValueError, match="gravity must be"):
        plants.planar_family(2, gravity=-1.0)
