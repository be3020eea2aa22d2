"""Joint-limit weight modulation (Hersch-Billard eq. 28), lever lengths of the joint
weights, and the conditioning of J_m^# (eqs. 31-32).

Tolerances: the modulation is sin^2(pi s) to a few eps; eigvalsh and the SVD of a
symmetric positive definite A agree to c k eps cond(A) relative (Weyl's inequality
and backward stability); TOL_FACTOR is the c.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reachkit.plants as plants
from reachkit.control.multiref.coherence import coherence
from reachkit.control.multiref.weights import (
    inverse_joint_weights,
    jm_condition_bound,
    jm_condition_number,
    joint_limit_modulation,
    lever_lengths,
)

EPS = float(np.finfo(float).eps)
TOL_FACTOR = 20.0
ARM = plants.get("hoap2_arm")
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
L1, L2 = 0.101, 0.100  # shared/reference/hoap2_arm.md

modulation = jax.jit(joint_limit_modulation)
weights = jax.jit(inverse_joint_weights)
jacobian = jax.jit(lambda q: ARM.jacobian(q))
cond_jm = jax.jit(jm_condition_number)
bound_jm = jax.jit(jm_condition_bound)

fractions = arrays(float, (4,), elements=st.floats(0.0, 1.0, allow_subnormal=False))


def test_modulation_vanishes_at_the_limits_and_is_one_mid_range():
    np.testing.assert_allclose(modulation(LOWER, LOWER, UPPER), 0.0, atol=4 * EPS)
    np.testing.assert_allclose(modulation(UPPER, LOWER, UPPER), 0.0, atol=4 * EPS)
    np.testing.assert_allclose(modulation((LOWER + UPPER) / 2, LOWER, UPPER), 1.0, rtol=4 * EPS)


@settings(max_examples=50, deadline=None)
@given(fractions)
def test_modulation_is_sin_squared_symmetric_and_bounded(s):
    """(1 - cos 2 pi s) / 2 = sin^2(pi s): in [0, 1], symmetric about mid-range."""
    q = LOWER + s * (UPPER - LOWER)
    mirrored = UPPER - s * (UPPER - LOWER)
    value = np.asarray(modulation(q, LOWER, UPPER))
    np.testing.assert_allclose(value, np.sin(np.pi * s) ** 2, rtol=0, atol=16 * EPS)
    np.testing.assert_allclose(modulation(mirrored, LOWER, UPPER), value, rtol=0, atol=16 * EPS)
    assert np.all((value >= 0) & (value <= 1))


@settings(max_examples=30, deadline=None)
@given(fractions, st.just(0.0) | st.floats(1e-6, 1.0))  # no underflow to subnormals
def test_inverse_weights_scale_with_gamma_and_base(s, gamma):
    q = LOWER + s * (UPPER - LOWER)
    base = 1 / lever_lengths(ARM)
    w = np.asarray(weights(q, LOWER, UPPER, gamma, base))
    assert np.all(np.abs(w - gamma * base * np.sin(np.pi * s) ** 2) <= 16 * EPS * gamma * base)
    assert np.all(w <= gamma * base.max())


def test_gamma_zero_is_pure_joint_control():
    """gamma = 0: W_theta^-1 = 0, so the coherent velocity is the joint VITE's."""
    q = (LOWER + UPPER) / 2
    w = weights(q, LOWER, UPPER, 0.0, 1.0)
    np.testing.assert_array_equal(w, np.zeros(4))
    thd = jnp.array([0.1, -0.2, 0.3, -0.4])
    theta, _ = coherence(ARM.jacobian(q), thd, jnp.ones(3), w, jnp.ones(3))
    np.testing.assert_array_equal(theta, thd)


def test_hoap2_lever_lengths_are_the_reference_lengths_and_attained():
    """(l1 + l2, l1 + l2, l2, l2), and |J[:, i]| reaches l_i: SFE and SAA with the arm
    straight (q = 0), SHR with the elbow at -90 deg, EB anywhere."""
    levers = lever_lengths(ARM)
    np.testing.assert_allclose(levers, [L1 + L2, L1 + L2, L2, L2], rtol=1e-15)
    straight = np.linalg.norm(np.asarray(jacobian(jnp.zeros(4))), axis=0)
    bent = np.linalg.norm(np.asarray(jacobian(jnp.array([0.0, 0.0, 0.0, -np.pi / 2]))), axis=0)
    np.testing.assert_allclose(straight[[0, 1, 3]], levers[[0, 1, 3]], rtol=1e-14)
    np.testing.assert_allclose(bent[2], levers[2], rtol=1e-14)


def test_lever_lengths_bound_the_jacobian_columns_of_random_chains(random_chain):
    """The last joint attains its lever at every q; the columns are computed through
    n rotations and a cross product, each rounding by a few eps: 16 n eps relative."""
    rng = np.random.default_rng(3)
    chain = random_chain(rng, ("revolute",) * 5)
    levers = lever_lengths(chain)
    columns = jax.vmap(lambda q: jnp.linalg.norm(chain.jacobian(q), axis=0))
    speeds = np.asarray(columns(jnp.asarray(rng.uniform(-np.pi, np.pi, (200, 5)))))
    assert np.all(speeds <= levers * (1 + 16 * 5 * EPS))


@settings(max_examples=60, deadline=None)
@given(fractions, fractions, st.floats(0.0, 1.0), st.booleans())
def test_eq_32_bounds_the_condition_number(s, s_weights, gamma, scaled):
    """cond(J_m^#) <= 1 + gamma max(base) sigma_1^2 at random configurations q and
    modulation states, with W_x^-1 = I; cond equals np.linalg.cond of eq. 31's matrix."""
    q = LOWER + s * (UPPER - LOWER)
    base = 1 / lever_lengths(ARM) if scaled else np.ones(4)
    w = weights(LOWER + s_weights * (UPPER - LOWER), LOWER, UPPER, gamma, base)
    J = np.asarray(jacobian(jnp.asarray(q)))
    matrix = np.eye(3) + J @ np.diag(np.asarray(w)) @ J.T
    expected = np.linalg.cond(matrix)
    actual = float(cond_jm(J, w, jnp.ones(3)))
    rounding = TOL_FACTOR * 3 * EPS * expected
    assert abs(actual - expected) <= rounding * expected
    bound = float(bound_jm(J, gamma, base))
    assert actual <= bound * (1 + rounding)
    assert bound == pytest.approx(1 + gamma * base.max() * np.linalg.norm(J, 2) ** 2, rel=1e-14)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.zeros(3), LOWER, UPPER, 0.1), "lower must have shape"),
        ((np.zeros(4), UPPER, LOWER, 0.1), "lower < upper"),
        ((np.zeros(4), LOWER, UPPER, -0.1), "gamma must be >= 0"),
        ((np.zeros(4), LOWER, UPPER, np.ones(4)), "gamma must be a scalar"),
        ((np.zeros(4), LOWER, UPPER, 0.1, np.zeros(4)), "base must be finite and > 0"),
        ((np.full(4, np.nan), LOWER, UPPER, 0.1), "q must be finite"),
    ],
)
def test_invalid_weight_inputs_raise(args, message):
    with pytest.raises(ValueError, match=message):
        inverse_joint_weights(*args)


def test_lever_lengths_reject_non_chains_and_prismatic_joints(random_chain):
    with pytest.raises(TypeError, match="Chain"):
        lever_lengths("hoap2_arm")
    chain = random_chain(np.random.default_rng(0), ("revolute", "prismatic"))
    with pytest.raises(ValueError, match="revolute"):
        lever_lengths(chain)


def test_condition_functions_validate_inputs():
    with pytest.raises(ValueError, match="jacobian must be a matrix"):
        jm_condition_bound(np.ones(3), 0.1)
    with pytest.raises(ValueError, match="gamma must be >= 0"):
        jm_condition_bound(np.ones((3, 4)), -1.0)
    with pytest.raises(ValueError, match="w_theta_inv must have shape"):
        jm_condition_number(np.ones((3, 4)), np.ones(3), np.ones(3))
