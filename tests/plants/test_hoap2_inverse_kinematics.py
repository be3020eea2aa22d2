"""Inverse kinematics of the 4-DOF HOAP-2 arm (geometric, over the swivel angle) and
the numerical damped-Newton inverse kinematics, on that arm and on a 7-DOF Panda."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit.plants import get, load_urdf
from reachkit.plants.inverse_kinematics import (
    elbow_signs_within,
    hoap2_inverse_kinematics,
    numerical_inverse_kinematics,
    swivel_basis,
)
from reachkit.plants.urdf import example_robot_urdf

ARM = get("hoap2_arm")
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
SWIVEL = jnp.arange(200) * jnp.pi / 100
#: fk(IK(x)) - x in units of eps times the reach 0.201 m, times |cos q2|: fk and the
#: geometric solution are a few dozen backward-stable operations, and near the gimbal
#: configuration (q2 = -90 deg) the solution's angles are amplified by 1 / |cos q2|
#: (only q1 + q3 is well determined there).
ROUND_OFF = 100 * np.finfo(float).eps * 0.201


@jax.jit
def analytic(position, swivel):
    return hoap2_inverse_kinematics(ARM, position, swivel)


fk = jax.jit(lambda q: ARM.fk(q))
fk_batch = jax.jit(jax.vmap(lambda q: ARM.fk(q)))


@jax.jit
def swivel_angle(q):
    """The swivel angle of configuration q: its elbow's angle about the shoulder-hand axis."""
    hand = ARM.fk(q)
    axis = hand / jnp.linalg.norm(hand)
    a, b = swivel_basis(axis)
    elbow = ARM.frame_pose(q, 3)[1]
    return jnp.arctan2(elbow @ b, elbow @ a)


def configurations(draw_fraction):
    return LOWER + np.asarray(draw_fraction) * (UPPER - LOWER)


fractions = st.lists(st.floats(0.02, 0.98), min_size=4, max_size=4)


@settings(max_examples=25, deadline=None)
@given(fractions)
def test_every_valid_sample_reaches_the_target_within_the_limits(fraction):
    q = configurations(fraction)
    target = fk(jnp.asarray(q))
    solutions, valid = analytic(target, SWIVEL)
    solutions, valid = np.asarray(solutions).reshape(-1, 4), np.asarray(valid).reshape(-1)
    assert valid.any()
    reached = np.asarray(fk_batch(jnp.asarray(solutions)))[valid]
    error = np.abs(reached - np.asarray(target)).max(axis=-1)
    assert np.all(error * np.abs(np.cos(solutions[valid, 1])) < ROUND_OFF)
    inside = solutions[valid]
    assert np.all((inside >= LOWER) & (inside <= UPPER))


#: SAA at least 9 deg from the gimbal configuration SAA = -90 deg (fraction 0.5),
#: where only q1 + q3 is determined and the solver sets q1 = 0.
away_from_gimbal = st.tuples(
    st.floats(0.02, 0.98),
    st.one_of(st.floats(0.02, 0.45), st.floats(0.55, 0.98)),
    st.floats(0.02, 0.98),
    st.floats(0.02, 0.98),
)


@settings(max_examples=25, deadline=None)
@given(away_from_gimbal)
def test_the_configuration_is_among_the_solutions_at_its_own_swivel_angle(fraction):
    q = jnp.asarray(configurations(fraction))
    solutions, valid = analytic(fk(q), swivel_angle(q)[None])
    distances = np.linalg.norm(np.asarray(solutions[0]) - np.asarray(q), axis=-1)
    best = int(np.argmin(distances))
    # arccos/arctan2 of data exact to round-off: the angles agree to about
    # eps / (sin|q4| cos q2), with |q4| >= 2.3 deg and |cos q2| >= 0.15 here.
    assert distances[best] < 1e-10
    assert bool(valid[0, best])


def test_unreachable_targets_have_no_valid_sample():
    for target in ([0.3, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -0.201]):
        assert not np.asarray(analytic(jnp.asarray(target), SWIVEL)[1]).any()


def test_numerical_solutions_lie_on_the_analytic_manifold():
    q = jnp.asarray(configurations([0.4, 0.6, 0.3, 0.5]))
    target = ARM.fk(q)
    seeds = jax.random.uniform(jax.random.key(0), (16, 4), minval=LOWER, maxval=UPPER)
    solutions, residuals = numerical_inverse_kinematics(ARM, target, seeds)
    converged = np.asarray(solutions)[np.asarray(residuals) < 1e-12]
    assert len(converged) >= 8
    for solution in converged:
        at_swivel = np.asarray(analytic(target, swivel_angle(jnp.asarray(solution))[None])[0][0])
        assert np.linalg.norm(at_swivel - solution, axis=-1).min() < 1e-8
    # Different seeds reach different points of the manifold.
    assert np.ptp(converged, axis=0).max() > 0.2


def test_numerical_inverse_kinematics_on_a_7_dof_chain():
    try:
        path = example_robot_urdf("panda_description/urdf/panda.urdf")
    except ModuleNotFoundError as error:
        pytest.skip(str(error))
    panda = load_urdf(path, tip="panda_hand", lock_branches=True)
    lower, upper = np.asarray(panda.lower), np.asarray(panda.upper)
    target = panda.fk(jnp.asarray(lower + 0.4 * (upper - lower)))
    seeds = jax.random.uniform(jax.random.key(1), (8, 7), minval=lower, maxval=upper)
    solutions, residuals = numerical_inverse_kinematics(panda, target, seeds)
    converged = np.asarray(solutions)[np.asarray(residuals) < 1e-12]
    assert len(converged) >= 4
    assert np.all((converged >= lower) & (converged <= upper))
    assert np.ptp(converged, axis=0).max() > 0.2


@jax.jit
def one_elbow(position, swivel):
    return hoap2_inverse_kinematics(ARM, position, swivel, (-1,))


def test_the_elbow_branches_the_limits_exclude_hold_no_valid_solution():
    """hoap2_arm's EB range [-115, 0] deg allows q4 <= 0 only: solving for that sign
    alone gives the first two solutions of each swivel angle exactly, and the other
    two (q4 >= 0) are never valid, over random reachable targets. An elbow range on
    both sides keeps both signs."""
    assert elbow_signs_within(ARM) == (-1,)
    both = eqx.tree_at(lambda c: c.upper, ARM, ARM.upper.at[3].set(1.0))
    assert elbow_signs_within(both) == (-1, 1)
    rng = np.random.default_rng(4)
    for q in configurations(rng.uniform(0.02, 0.98, (6, 4))):
        target = fk(jnp.asarray(q))
        full, valid = (np.asarray(a) for a in analytic(target, SWIVEL))
        part, part_valid = (np.asarray(a) for a in one_elbow(target, SWIVEL))
        np.testing.assert_array_equal(part, full[:, :2])
        np.testing.assert_array_equal(part_valid, valid[:, :2])
        assert valid[:, :2].any() and not valid[:, 2:].any()
    with pytest.raises(ValueError, match="elbow_signs"):
        hoap2_inverse_kinematics(ARM, jnp.ones(3), SWIVEL, (2,))


def test_validation():
    with pytest.raises(ValueError, match="hoap2_arm's structure"):
        hoap2_inverse_kinematics(
            eqx.tree_at(lambda c: c.axes, ARM, ARM.axes[::-1]), jnp.ones(3), SWIVEL
        )
    with pytest.raises(ValueError, match="4-DOF"):
        hoap2_inverse_kinematics(get("nori_frezza_arm"), jnp.zeros(3), SWIVEL)
    with pytest.raises(ValueError, match="position must have shape"):
        hoap2_inverse_kinematics(ARM, jnp.zeros(2), SWIVEL)
    with pytest.raises(ValueError, match="seeds must have shape"):
        numerical_inverse_kinematics(ARM, jnp.zeros(3), jnp.zeros((2, 3)))
    with pytest.raises(ValueError, match="damping"):
        numerical_inverse_kinematics(ARM, jnp.zeros(3), jnp.zeros((2, 4)), damping=0.0)
    with pytest.raises(TypeError, match="Chain"):
        numerical_inverse_kinematics(object(), jnp.zeros(3), jnp.zeros((2, 4)))
