"""Structured variability: uncontrolled-manifold split and Fig. 3 path variance.

Closed forms (linear task maps, translated straight paths, a circle's arc length),
an independent reference (NumPy's pseudo-inverse, covariance and interpolation, the
chain's analytic Jacobian), invariants (the split sums to the trace, task-coordinate
changes, time reparametrization), hypothesis over random inputs, jit/vmap/grad.
Shapes stay fixed across examples and the tasks are pytrees (`LinearTask`), so each
core compiles once per test module.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit import plants
from reachkit.analysis import (
    arc_length_times,
    path_variance,
    resample_path,
    sample_at,
    ucm_variance,
)

SEEDS = st.integers(0, 2**32 - 1)
TRIALS, STEPS, N, M = 6, 3, 4, 2
ROUND_OFF = 1e-12  # relative: sums of a few dozen float64 products


class LinearTask(eqx.Module):
    """y = A q + b: a pytree, so a new A traces instead of recompiling."""

    a: jax.Array
    b: jax.Array

    def __call__(self, q):
        return self.a @ q + self.b


def reference_split(q, jacobians):
    """(ucm, orthogonal) sums of squares per step by NumPy's pseudo-inverse, not per DOF."""
    out = []
    for k in range(q.shape[1]):
        covariance = np.cov(q[:, k].T)
        row = np.linalg.pinv(jacobians[k]) @ jacobians[k]
        null = np.eye(q.shape[2]) - row
        out.append((np.trace(null @ covariance), np.trace(row @ covariance)))
    return np.array(out).T


def random_problem(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(TRIALS, STEPS, N)) * rng.uniform(0.01, 2.0, N)
    return q, LinearTask(rng.normal(size=(M, N)), rng.normal(size=M))


# ----------------------------------------------------------------- UCM analysis
@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_ucm_split_of_a_linear_task_matches_the_projector_closed_form(seed):
    q, task = random_problem(seed)
    split = ucm_variance(q, task, per_dof=False)
    ucm, orthogonal = reference_split(q, np.broadcast_to(task.a, (STEPS, M, N)))
    total = np.array([np.trace(np.cov(q[:, k].T)) for k in range(STEPS)])
    np.testing.assert_allclose(split.ucm, ucm, rtol=ROUND_OFF * 10, atol=ROUND_OFF * total.max())
    np.testing.assert_allclose(split.orthogonal, orthogonal, rtol=ROUND_OFF * 10, atol=ROUND_OFF)
    np.testing.assert_allclose(split.ucm + split.orthogonal, total, rtol=ROUND_OFF)
    np.testing.assert_allclose(split.total, total, rtol=ROUND_OFF)
    per_dof = ucm_variance(q, task)
    np.testing.assert_allclose(per_dof.ucm, split.ucm / (N - M), rtol=ROUND_OFF)
    np.testing.assert_allclose(per_dof.orthogonal, split.orthogonal / M, rtol=ROUND_OFF)
    np.testing.assert_allclose(per_dof.total, total / N, rtol=ROUND_OFF)
    assert not per_dof.singular.any()


@settings(max_examples=15, deadline=None)
@given(seed=SEEDS, scale=st.floats(1e-3, 1e3))
def test_ucm_split_is_invariant_under_a_change_of_task_coordinates(seed, scale):
    """y -> C y (C invertible, here a scaled random matrix) leaves the null space alone."""
    q, task = random_problem(seed)
    rng = np.random.default_rng(seed + 1)
    change = scale * (np.eye(M) + 0.3 * rng.normal(size=(M, M)))
    changed = LinearTask(change @ task.a, change @ task.b)
    reference, result = ucm_variance(q, task), ucm_variance(q, changed)
    for name in ("ucm", "orthogonal", "total"):
        np.testing.assert_allclose(
            getattr(result, name), getattr(reference, name), rtol=1e-9, err_msg=name
        )


def test_deviations_along_the_null_space_are_all_ucm_variance():
    """A known covariance: y = (q1 + q2 + q3, q4), deviations of sample variance sigma_i^2
    along two orthonormal null-space directions: V_UCM = sum sigma_i^2, V_ORT = 0."""
    rng = np.random.default_rng(0)
    task = LinearTask(np.array([[1.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]), np.zeros(2))
    null = np.array([[1.0, -1.0, 0.0, 0.0], [1.0, 1.0, -2.0, 0.0]])  # orthogonal, in the null space
    sigma = np.array([0.3, 0.05])  # rad, std along each null direction (unit-normalised)
    unit = null / np.linalg.norm(null, axis=1, keepdims=True)
    coefficients = rng.normal(size=(TRIALS, STEPS, 2))
    coefficients -= coefficients.mean(axis=0)
    coefficients /= coefficients.std(axis=0, ddof=1)  # unit sample variance, exactly
    q = np.array([0.1, 0.2, 0.3, 0.4]) + (coefficients * sigma) @ unit
    split = ucm_variance(q, task, per_dof=False)
    np.testing.assert_allclose(split.ucm, np.sum(sigma**2), rtol=ROUND_OFF)
    np.testing.assert_allclose(split.orthogonal, 0.0, atol=ROUND_OFF)


POINTER = plants.get("pointer_arm")


def tip1(q):
    return plants.pointer_tips(POINTER, q)[0]


pointer_jacobians = jax.jit(jax.vmap(POINTER.output_jacobian))


@settings(max_examples=10, deadline=None)
@given(seed=SEEDS)
def test_ucm_jacobian_of_a_chain_is_its_analytic_jacobian_at_the_mean(seed):
    """The nonlinear task: the pointer arm's TIP 1, against the chain's analytic Jacobian."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, (1, STEPS, 3)) + 0.05 * rng.normal(size=(TRIALS, STEPS, 3))
    split = ucm_variance(q, tip1, per_dof=False)
    jacobians = np.asarray(pointer_jacobians(q.mean(axis=0)))
    ucm, orthogonal = reference_split(q, jacobians)
    np.testing.assert_allclose(split.ucm, ucm, rtol=1e-9)
    np.testing.assert_allclose(split.orthogonal, orthogonal, rtol=1e-9)


def test_a_rank_deficient_task_jacobian_is_flagged():
    """The straight planar arm: every joint moves the hand along y only (rank 1)."""
    arm = plants.planar_family(3)
    q = 1e-3 * np.random.default_rng(1).normal(size=(TRIALS, 2, 3))
    q[:, 0] -= q[:, 0].mean(axis=0)  # mean exactly 0 at step 0: the straight arm
    q[:, 1] += 0.5  # a bent arm at step 1
    flags = ucm_variance(q, lambda q: arm.fk(q)[:2]).singular
    np.testing.assert_array_equal(flags, [True, False])


def test_ucm_variance_jits_vmaps_and_differentiates():
    q, task = random_problem(3)
    batch = np.stack([q, 2 * q])
    result = jax.jit(jax.vmap(lambda q: ucm_variance(q, task)))(batch)
    np.testing.assert_allclose(result.ucm[1], 4 * result.ucm[0], rtol=ROUND_OFF)
    grad = jax.grad(lambda q: jnp.sum(ucm_variance(q, task).ucm))(jnp.asarray(q))
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)


@pytest.mark.parametrize(
    ("q", "task", "error", "message"),
    [
        (np.zeros((1, 3, 4)), LinearTask(np.ones((2, 4)), np.zeros(2)), ValueError, "2 trials"),
        (np.zeros((3, 4)), LinearTask(np.ones((2, 4)), np.zeros(2)), ValueError, "trials, steps"),
        (np.zeros((3, 2, 2)), LinearTask(np.ones((2, 2)), np.zeros(2)), ValueError, "m < n"),
        (np.zeros((3, 2, 2)), lambda q: q[0], ValueError, "m < n"),
        (np.full((3, 2, 2), np.nan), lambda q: q[:1], ValueError, "finite"),
        (np.zeros((3, 2, 2)), "fk", TypeError, "callable"),
    ],
)
def test_ucm_variance_refuses_bad_arguments(q, task, error, message):
    with pytest.raises(error, match=message):
        ucm_variance(q, task)


# ------------------------------------------------------ Fig. 3 path resampling
POINTS = 51


def semicircle_at(angles, radius):
    return radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def test_arc_length_resampling_of_a_circle_matches_the_closed_form():
    """A semicircle sampled at minimum-jerk-spaced angles (slow, fast, slow).

    The polygon's chord steps h_i err from the arc by at most R h^2 / 8 (sagitta) and
    its length fractions by at most h^2 / 24 (2 sin(h/2) = h (1 - h^2/24 + ...)), an
    angle error of Theta h^2 / 24: the bound R h^2 (1/8 + Theta / 24) + O(h^3).
    """
    radius, sweep = 0.2, np.pi
    s = np.linspace(0.0, 1.0, 400)
    angles = sweep * (10 * s**3 - 15 * s**4 + 6 * s**5)
    h = np.diff(angles).max()
    resampled = resample_path(semicircle_at(angles, radius), points=POINTS)
    exact = semicircle_at(np.linspace(0.0, sweep, POINTS), radius)
    error = np.linalg.norm(resampled - exact, axis=1).max()
    bound = radius * h**2 * (1 / 8 + sweep / 24) * (1 + h)  # (1 + h): the O(h^3) terms
    assert error <= bound, (error, bound)
    # Resampling in time instead would be off by the speed profile, far above the bound.
    in_time = semicircle_at(np.interp(np.linspace(0, 1, POINTS), s, angles), radius)
    assert np.linalg.norm(in_time - exact, axis=1).max() > 100 * bound


def test_straight_paths_with_random_offsets_give_the_offsets_covariance():
    """Trials: one segment traversed at different speeds, each shifted by a random offset.

    Resampling commutes with translation, so sample point j of trial i is
    a + f_j (b - a) + offset_i exactly, and the covariance at every point is the
    offsets' sample covariance.
    """
    rng = np.random.default_rng(4)
    a, b, trials = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.2, 0.1]), 8
    offsets = rng.normal(size=(trials, 3)) * np.array([0.01, 0.02, 0.005])
    s = np.linspace(0.0, 1.0, 60)
    progress = s[None, :] ** rng.uniform(0.5, 3.0, (trials, 1))  # speed profiles
    paths = a + progress[..., None] * (b - a) + offsets[:, None, :]
    result = path_variance(paths, points=POINTS)
    fractions = np.linspace(0.0, 1.0, POINTS)
    np.testing.assert_allclose(result.fractions, fractions, rtol=ROUND_OFF)
    np.testing.assert_allclose(
        result.mean, a + fractions[:, None] * (b - a) + offsets.mean(0), atol=ROUND_OFF
    )
    covariance = np.cov(offsets.T)
    np.testing.assert_allclose(
        result.covariance,
        np.broadcast_to(covariance, (POINTS, 3, 3)),
        atol=ROUND_OFF * covariance.max(),
    )
    np.testing.assert_allclose(result.variance, np.trace(covariance), rtol=1e-9)
    np.testing.assert_allclose(result.path_lengths, np.linalg.norm(b - a), rtol=ROUND_OFF)


def traversal(vertices, rng, rest, samples=40):
    """The polygon through `vertices` (at most 5), with random extra samples on each edge,
    `rest` repeated samples at the start and a rest at the end up to `samples` in all:
    another speed, the same path (a fixed shape, so one compilation)."""
    pieces = [np.repeat(vertices[:1], rest, axis=0)]
    for start, end in zip(vertices[:-1], vertices[1:], strict=True):
        cuts = np.sort(rng.uniform(0.0, 1.0, rng.integers(0, 6)))
        pieces.append(start + np.concatenate([[0.0], cuts])[:, None] * (end - start))
    path = np.concatenate(pieces)
    return np.concatenate([path, np.repeat(vertices[-1:], samples - len(path), axis=0)])


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_resampling_is_invariant_to_time_reparametrization(seed):
    """Two traversals of the same polygon (different samples along its edges, rests at
    either end) give the same resampled points, to round-off."""
    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(5, 2))
    first, second = traversal(vertices, rng, 0), traversal(vertices, rng, 3)
    np.testing.assert_allclose(
        resample_path(first, points=POINTS),
        resample_path(second, points=POINTS),
        atol=1e-12 * np.abs(vertices).max(),
    )


def test_a_follower_is_sampled_when_the_leader_reaches_each_fraction():
    """TIP 1 accelerates along a line (x_k = (k / K)^2); TIP 2 follows another law. The
    times are NumPy's inverse interpolation of TIP 1's arc length; TIP 2 is NumPy's
    interpolation at those times."""
    k = np.arange(41.0)
    leader = np.stack([(k / 40) ** 2, 0.5 * (k / 40) ** 2], axis=1)
    follower = np.stack([np.sin(k / 10), np.cos(k / 7)], axis=1)
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(leader, axis=0), axis=1))])
    times = np.interp(np.linspace(0, 1, POINTS) * length[-1], length, k)
    np.testing.assert_allclose(arc_length_times(leader, points=POINTS), times, rtol=1e-12)
    expected = np.stack([np.interp(times, k, f) for f in follower.T], axis=1)
    np.testing.assert_allclose(
        resample_path(follower, leader=leader, points=POINTS), expected, atol=1e-12
    )
    np.testing.assert_allclose(sample_at(follower, times), expected, atol=1e-12)
    trials = np.stack([follower, follower + 0.1, follower - 0.3])
    leaders = np.stack([leader, leader, leader])
    result = path_variance(trials, leader=leaders, points=POINTS)
    np.testing.assert_allclose(result.mean, expected - 0.2 / 3, atol=1e-12)


def test_path_variance_jits_vmaps_and_differentiates_through_rests():
    rng = np.random.default_rng(2)
    paths = np.cumsum(rng.normal(size=(4, 20, 2)), axis=1)
    paths[:, :5] = paths[:, :1]  # at rest for the first samples: zero-length steps
    batched = jax.jit(jax.vmap(lambda p: path_variance(p).variance))(np.stack([paths, 3 * paths]))
    np.testing.assert_allclose(batched[1], 9 * batched[0], rtol=1e-10)
    grad = jax.grad(lambda p: jnp.sum(path_variance(p).variance))(jnp.asarray(paths))
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)


def test_a_path_that_never_moves_reports_zero_length():
    result = path_variance(np.ones((3, 5, 2)), points=3)
    np.testing.assert_array_equal(result.path_lengths, 0.0)
    np.testing.assert_array_equal(result.variance, 0.0)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: resample_path(np.zeros((1, 2))), "steps >= 2"),
        (lambda: resample_path(np.zeros(5)), r"\(steps, d\)"),
        (lambda: resample_path(np.zeros((5, 2)), points=1), "points must be"),
        (lambda: resample_path(np.zeros((5, 2)), leader=np.zeros((4, 2))), "as many steps"),
        (lambda: arc_length_times(np.full((3, 2), np.inf)), "finite"),
        (lambda: sample_at(np.zeros((5, 2)), np.zeros((2, 2))), r"\(points,\)"),
        (lambda: sample_at(np.zeros((5, 2)), np.array([0.0, 4.5])), r"\[0, 4\]"),
        (lambda: path_variance(np.zeros((1, 5, 2))), "2 trials"),
        (lambda: path_variance(np.zeros((2, 5, 2)), leader=np.zeros((3, 5, 2))), "leader must"),
    ],
)
def test_path_functions_refuse_bad_arguments(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# ------------------------------------- the joint-trajectory tracker (issue 10, item 6)
def joint_tracking_trials(arm, trials, *, duration=0.5, dt=0.005, noise=1.0, key):
    """Joint (trials per movement, 3 movements): computed torque along joint-space
    minimum-jerk reaches between IK solutions of the three `POINTER_TARGETS`, A -> B,
    B -> C, C -> A, under control-multiplicative noise. Returns q (3, trials, steps+1, 3)
    [rad] and the tips (3, trials, steps+1, 2, 2) [m]: the classic robotics scheme the
    seed contrasts with optimal feedback control (end of section 2.2)."""
    from reachkit.control.baselines import ComputedTorque
    from reachkit.plants.inverse_kinematics import numerical_inverse_kinematics
    from reachkit.plants.models import POINTER_TARGETS
    from reachkit.sim import simulate_batch
    from reachkit.task import stack_reaches

    seeds = jnp.array([[-0.5, 1.2, 1.2]])
    solve = jax.vmap(lambda target: numerical_inverse_kinematics(arm, target, seeds)[0][0])
    q_targets = solve(jnp.asarray(POINTER_TARGETS))
    starts = jnp.repeat(q_targets, trials, axis=0)
    goals = jnp.repeat(jnp.roll(q_targets, -1, axis=0), trials, axis=0)
    x0 = jnp.concatenate([starts, jnp.zeros_like(starts)], axis=1)
    steps = round(duration / dt)
    task = stack_reaches(goals, duration, space="joint")
    rollouts = simulate_batch(arm, ComputedTorque(arm), x0, task, dt, steps, noise=noise, key=key)
    assert bool(rollouts.all_finite.all())
    q = rollouts.states[..., :3].reshape(3, trials, steps + 1, 3)
    tips = jax.vmap(jax.vmap(jax.vmap(lambda q: plants.pointer_tips(arm, q))))(q)
    return q, tips


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_a_joint_trajectory_tracker_lacks_the_structure_of_fig_3(seed):
    """Averaged over the three movements (Fig. 3(c)), under 100 % control-multiplicative
    noise: TIP 1 is not less variable than TIP 2, and its variance does not shrink more
    than TIP 2's near the target (end of the path against its middle, 40-60 %): the
    opposite of the seed's human data and of an optimal feedback controller. 200
    trials per movement: a variance's relative standard error is about
    sqrt(2 / 199) = 0.1 per point, well inside the margins asserted.

    The UCM split in joint angles is no discriminator against this tracker: its
    task-irrelevant variance per DOF already exceeds the task-relevant one (the
    distal joints, of small inertia, take most of the noise), so the experiment must
    compare the UCM ratio between controllers, not against 1."""
    q, tips = joint_tracking_trials(POINTER, 200, key=jax.random.key(seed))
    tip1_variance = jnp.stack([path_variance(tips[m, :, :, 0]).variance for m in range(3)])
    tip2_variance = jnp.stack(
        [path_variance(tips[m, :, :, 1], leader=tips[m, :, :, 0]).variance for m in range(3)]
    )
    first, second = tip1_variance.mean(axis=0), tip2_variance.mean(axis=0)
    middle = slice(20, 31)
    assert first.mean() > 0.9 * second.mean(), (first.mean(), second.mean())
    assert first[-1] / first[middle].mean() > second[-1] / second[middle].mean()
    for movement in q:
        split = ucm_variance(movement, tip1)
        assert not split.singular.any()
        assert split.ucm[1:].mean() > split.orthogonal[1:].mean()
