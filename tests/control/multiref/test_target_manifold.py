"""Target-configuration redundancy (Hersch-Billard 3.4): manifold sampling, closest
sample, the eq. (27) update of theta_T and its drift guard."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.control.multiref.target_manifold import (
    analytic_manifold,
    closest_sample,
    guarded_target_update,
    initial_target,
    numerical_manifold,
    target_velocity,
    update_target_configuration,
)
from reachkit.plants import get, load_urdf
from reachkit.plants.urdf import example_robot_urdf

ARM = get("hoap2_arm")
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
MANIFOLD = analytic_manifold(ARM)
TAU = 0.01
TOL = 1e-4
STATIC = jnp.zeros(3)


def inside(fraction):
    return jnp.asarray(LOWER + np.asarray(fraction) * (UPPER - LOWER))


@jax.jit
def initial(x_target, theta):
    return initial_target(MANIFOLD, x_target, theta)


@jax.jit
def update(theta_target, theta, x_target, xd_target):
    return update_target_configuration(ARM, theta_target, theta, x_target, xd_target, TAU)


@jax.jit
def guarded(theta_target, theta, x_target, xd_target):
    return guarded_target_update(MANIFOLD, theta_target, theta, x_target, xd_target, TAU, tol=TOL)


def test_closest_sample_is_the_brute_force_minimum():
    rng = np.random.default_rng(0)
    samples, theta = rng.normal(size=(50, 4)), rng.normal(size=4)
    valid = rng.random(50) < 0.5
    chosen, found = closest_sample(jnp.asarray(samples), jnp.asarray(valid), jnp.asarray(theta))
    distances = np.where(valid, np.linalg.norm(samples - theta, axis=1), np.inf)
    assert bool(found)
    np.testing.assert_array_equal(np.asarray(chosen), samples[np.argmin(distances)])
    chosen, found = closest_sample(jnp.asarray(samples), jnp.zeros(50, bool), jnp.asarray(theta))
    assert not bool(found)
    np.testing.assert_array_equal(np.asarray(chosen), theta)


def test_closest_sample_prefers_the_box_and_falls_back_to_any_valid_one():
    rng = np.random.default_rng(1)
    samples, theta = rng.uniform(-1, 1, size=(60, 4)), rng.uniform(-1, 1, size=4)
    valid = rng.random(60) < 0.7
    box = (np.full(4, -0.7), np.full(4, 0.7))
    inside = valid & np.all((samples >= box[0]) & (samples <= box[1]), axis=1)
    assert inside.any() and (valid & ~inside).any()
    chosen, found = closest_sample(*(jnp.asarray(a) for a in (samples, valid, theta)), box)
    distances = np.where(inside, np.linalg.norm(samples - theta, axis=1), np.inf)
    assert bool(found)
    np.testing.assert_array_equal(np.asarray(chosen), samples[np.argmin(distances)])
    far = (np.full(4, 2.0), np.full(4, 3.0))  # no sample inside: the closest valid one
    chosen, found = closest_sample(*(jnp.asarray(a) for a in (samples, valid, theta)), far)
    distances = np.where(valid, np.linalg.norm(samples - theta, axis=1), np.inf)
    assert bool(found)
    np.testing.assert_array_equal(np.asarray(chosen), samples[np.argmin(distances)])


@pytest.mark.slow
def test_initial_target_is_the_closest_valid_sample_on_the_manifold():
    target, theta = ARM.fk(inside([0.6, 0.4, 0.7, 0.3])), inside([0.2, 0.5, 0.4, 0.8])
    theta_target, found = initial(target, theta)
    samples, valid = (np.asarray(a) for a in MANIFOLD.sample(target))
    # 200 swivel angles, two solutions each, hoap2_arm's one elbow sign.
    assert samples.shape == (MANIFOLD.candidates, 4) == (400, 4)
    assert bool(found)
    assert np.linalg.norm(np.asarray(ARM.fk(theta_target) - target)) < 1e-14
    assert np.all((np.asarray(theta_target) >= LOWER) & (np.asarray(theta_target) <= UPPER))
    distance = np.linalg.norm(np.asarray(theta_target - theta))
    assert distance == pytest.approx(np.linalg.norm(samples[valid] - theta, axis=1).min())


def test_eq18_solves_the_constrained_problem_of_eqs_15_16():
    # Away from the gimbal configuration SAA = -90 deg, where J_T loses rank.
    theta_target, theta = inside([0.5, 0.3, 0.5, 0.5]), inside([0.3, 0.6, 0.4, 0.7])
    target, xd = ARM.fk(theta_target) + 0.01, jnp.array([0.1, -0.2, 0.05])
    step = target_velocity(ARM, theta_target, theta, target, xd, TAU)
    jac = np.asarray(ARM.jacobian(theta_target))
    # Constraint (16): J_T tau thetad_T = tau xd_T + x_T - K(theta_T), to round-off.
    rhs = np.asarray(TAU * xd + target - ARM.fk(theta_target))
    np.testing.assert_allclose(jac @ np.asarray(step), rhs, atol=1e-15)
    # Stationarity (17): theta_T + tau thetad_T - theta = J_T^T lambda lies in J_T's row space.
    residual = np.asarray(theta_target + step - theta)
    lam = np.linalg.lstsq(jac.T, residual, rcond=None)[0]
    np.testing.assert_allclose(jac.T @ lam, residual, atol=1e-14)


def test_static_target_stays_on_the_manifold_to_first_order():
    theta_target = initial(ARM.fk(inside([0.5, 0.4, 0.6, 0.5])), inside([0.5] * 4))[0]
    target = ARM.fk(theta_target)
    direction = jnp.array([0.3, -0.5, 0.6, 0.2])
    errors = [
        float(
            jnp.linalg.norm(
                ARM.fk(update(theta_target, theta_target + h * direction, target, STATIC)) - target
            )
        )
        for h in (0.04, 0.02, 0.01)
    ]
    # The step is O(h) and tangent to Theta_T: the error of K is O(h^2).
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.15)


@jax.jit
def fk(q):
    return ARM.fk(q)


def rollout(theta_target, theta, x_start, velocity, steps, use_velocity=True):
    """theta_T over `steps` updates for the target x_start + velocity t; the drift
    |K(theta_T) - x_T| after each."""
    drifts = []
    for k in range(steps):
        x_target = x_start + k * TAU * velocity
        theta_target = update(theta_target, theta, x_target, velocity if use_velocity else STATIC)
        drifts.append(float(jnp.linalg.norm(fk(theta_target) - (x_target + TAU * velocity))))
    return np.array(drifts)


def test_moving_target_is_tracked():
    theta = inside([0.5, 0.4, 0.6, 0.5])
    x_start = ARM.fk(theta)
    theta_target = theta
    velocity = jnp.array([0.05, -0.03, 0.04])
    drifts = rollout(theta_target, theta, x_start, velocity, 20)
    lagging = rollout(theta_target, theta, x_start, velocity, 20, use_velocity=False)
    step = TAU * float(jnp.linalg.norm(velocity))
    # Without xd_T, theta_T lags by one target step; with it, only the second-order
    # error of a Newton step of length O(step) remains.
    assert lagging[-1] == pytest.approx(step, rel=0.05)
    assert drifts.max() < 2e-2 * step
    halved = rollout(theta_target, theta, x_start, velocity / 2, 20)
    # Halving the step divides a first-order drift by 2 and a second-order one by 4 (more
    # with the growing null-space pull towards theta): 2 sqrt(2), their geometric mean,
    # separates the two orders.
    assert drifts[-1] / halved[-1] > 2 * np.sqrt(2)


def test_sudden_target_displacement_reinitializes_from_the_manifold():
    theta = inside([0.3, 0.6, 0.4, 0.7])
    old, new = ARM.fk(inside([0.6, 0.4, 0.7, 0.3])), ARM.fk(inside([0.2, 0.3, 0.5, 0.4]))
    theta_target = initial(old, theta)[0]
    result = guarded(theta_target, theta, new, STATIC)
    assert bool(result.reinitialized) and bool(result.found)
    np.testing.assert_array_equal(
        np.asarray(result.theta_target), np.asarray(initial(new, theta)[0])
    )
    assert float(result.drift) < 1e-14
    # On the manifold and close to theta, the guard leaves eq. (27) alone.
    calm = guarded(result.theta_target, theta, new, STATIC)
    assert not bool(calm.reinitialized)
    np.testing.assert_allclose(
        calm.theta_target, update(result.theta_target, theta, new, STATIC), atol=1e-15
    )


@jax.jit
@jax.vmap
def free_and_guarded(target, theta):
    """30 steps of the literal eq. (27) and of the guarded update for a static target:
    (drift, in the box) of each after every step, (30,) each."""
    start = initial(target, theta)[0]

    def step(carry, _):
        free, guard = carry
        free = update(free, theta, target, STATIC)
        guard = guarded(guard, theta, target, STATIC).theta_target
        drifts = jnp.stack([jnp.linalg.norm(ARM.fk(q) - target) for q in (free, guard)])
        boxed = jnp.stack([jnp.all((q >= ARM.lower) & (q <= ARM.upper)) for q in (free, guard)])
        return (free, guard), (drifts, boxed)

    return jax.lax.scan(step, (start, start), None, length=30)[1]


@pytest.mark.slow
def test_drift_guard_keeps_theta_target_on_the_manifold_and_in_the_box():
    # Random targets and configurations theta far from Theta_T (seeded): the literal
    # eq. (27) makes full null-space steps of the size of |theta - theta_T|.
    rng = np.random.default_rng(0)
    configurations = rng.uniform(LOWER, UPPER, size=(2, 10, 4))
    targets = jax.vmap(ARM.fk)(jnp.asarray(configurations[0]))
    drifts, boxed = (
        np.asarray(a) for a in free_and_guarded(targets, jnp.asarray(configurations[1]))
    )
    assert drifts[..., 0].max() > 10 * TOL and not boxed[..., 0].all()
    assert drifts[..., 1].max() <= TOL and boxed[..., 1].all()


@pytest.fixture(scope="module")
def panda():
    """The 7-DOF Franka Panda from example-robot-data (skipped where not installed)."""
    try:
        path = example_robot_urdf("panda_description/urdf/panda.urdf")
    except ModuleNotFoundError as error:
        pytest.skip(str(error))
    return load_urdf(path, tip="panda_hand", lock_branches=True)


@pytest.mark.slow
def test_numerical_manifold_on_a_7_dof_chain(panda):
    manifold = numerical_manifold(panda, 8, key=jax.random.key(2))
    target = panda.fk(panda.lower + 0.6 * (panda.upper - panda.lower))
    theta = (panda.lower + panda.upper) / 2
    theta_target, found = initial_target(manifold, target, theta)
    samples, valid = manifold.sample(target)
    assert samples.shape == (manifold.candidates, 7) == (8, 7)
    assert bool(found)
    assert float(jnp.linalg.norm(panda.fk(theta_target) - target)) <= manifold.tol
    distance = float(jnp.linalg.norm(theta_target - theta))
    assert distance == pytest.approx(float(jnp.linalg.norm(samples[valid] - theta, axis=1).min()))


def test_validation():
    theta = inside([0.5] * 4)
    with pytest.raises(ValueError, match="tau must be positive"):
        target_velocity(ARM, theta, theta, jnp.zeros(3), STATIC, 0.0)
    with pytest.raises(ValueError, match="xd_target must have shape"):
        target_velocity(ARM, theta, theta, jnp.zeros(3), jnp.zeros(2), TAU)
    with pytest.raises(ValueError, match="theta must have shape"):
        initial_target(MANIFOLD, jnp.zeros(3), jnp.zeros(3))
    with pytest.raises(ValueError, match="tol must be positive"):
        guarded_target_update(MANIFOLD, theta, theta, jnp.zeros(3), STATIC, TAU, tol=-1.0)
    with pytest.raises(ValueError, match="swivel_step"):
        analytic_manifold(ARM, 0.0)
    with pytest.raises(ValueError, match="4-DOF"):
        analytic_manifold(get("nori_frezza_arm"))
    with pytest.raises(ValueError, match="n_seeds"):
        numerical_manifold(ARM, 0, key=jax.random.key(0))
