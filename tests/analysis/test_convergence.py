"""Convergence analysis of the multi-referential controller (Hersch-Billard 3.8, 5.1):
the sweep against `MultiReferential.step`, the eq. (36) residual and its rest bound,
the VITE time scale of the criterion, the random problems."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.analysis.convergence import (
    MIN_BATCH,
    ROUND_OFF,
    convergence_sweep,
    decay_rate,
    initial_states,
    random_problems,
    rest_residual_bound,
    rest_residuals,
    settling_steps,
    spurious_fixed_point_residual,
)
from reachkit.control.multiref import Vite, analytic_manifold
from reachkit.control.multiref.controller import MultiReferential, reach_error
from reachkit.plants import get

ARM = get("hoap2_arm")
MANIFOLD = analytic_manifold(ARM)
#: gamma = 0.1 rad^2/cm^2 (W_x^-1 = I in centimetres): spurious attractors exist there.
CONTROLLER = MultiReferential(MANIFOLD, gamma=0.1, length_unit=0.01)
STEPS = 400
TOL = 1e-3
#: Problems of random_problems(ARM, 128, PRNGKey(7)): four that this controller fails
#: at a spurious attractor, one it reaches after more than STEPS steps (found by
#: sweeps), and 11 others.
KEY = jax.random.PRNGKey(7)
SPURIOUS, SLOW = (10, 38, 41, 69), (99,)
LONG = 2000


def problems():
    starts, targets = random_problems(ARM, 128, KEY)
    chosen = SPURIOUS + SLOW
    index = np.concatenate([chosen, np.setdiff1d(np.arange(128), chosen)])
    return starts[index[:MIN_BATCH]], targets[index[:MIN_BATCH]]


@pytest.fixture(scope="module")
def sweep():
    starts, targets = problems()
    return convergence_sweep(
        CONTROLLER, starts, targets, max_steps=STEPS, tol=TOL, block=100, chunk=MIN_BATCH
    )


@pytest.fixture(scope="module")
def long_sweep():
    starts, targets = problems()
    return convergence_sweep(CONTROLLER, starts, targets, max_steps=LONG, tol=TOL, chunk=MIN_BATCH)


@pytest.fixture(scope="module")
def stepped():
    """The same reaches by `MultiReferential.reach` (retarget + advance every step)."""
    starts, targets = problems()
    reach = eqx.filter_jit(jax.vmap(lambda a, b: CONTROLLER.reach(a, b, STEPS)))
    states = reach(jnp.asarray(starts), jnp.asarray(targets))
    errors = jax.vmap(lambda s, x: reach_error(CONTROLLER, s, x))(states, jnp.asarray(targets))
    return np.asarray(errors), states


@pytest.mark.slow
def test_sweep_classifies_like_stepping_every_step(sweep, stepped):
    """Re-sampling theta_T only for the rows whose drift calls for it is `step`'s
    sequence: the same reached flags, first steps within tol (error before step k + 1
    is the error after step k) and final configurations as stepping `step` itself."""
    errors, states = stepped
    within = np.concatenate([np.zeros((len(errors), 1), bool), errors < TOL], axis=1)
    reached = within.any(axis=1)
    first = np.where(reached, within.argmax(axis=1), STEPS)
    assert (~reached).sum() == len(SPURIOUS + SLOW)  # the comparison includes failures
    np.testing.assert_array_equal(sweep.reached, reached)
    np.testing.assert_array_equal(sweep.steps, first)
    failed = ~reached
    np.testing.assert_allclose(
        sweep.theta[failed], np.asarray(states.theta)[failed, -1], rtol=0, atol=1e-9
    )
    assert np.all(sweep.error[sweep.reached] < TOL)
    assert np.all(sweep.error[failed] >= TOL)


def test_results_do_not_depend_on_threads_or_batch_mates(sweep):
    """40 reaches, the first 16 those of `sweep`, in batches of 16 (finished rows
    replaced by queued ones): bit-identical on one thread and on two, and the first 16
    the same as `sweep`'s, where they shared batches only with each other (to the
    last-bit rounding of XLA's vectorized kernels, which depends on a row's place)."""
    starts, targets = problems()
    more = random_problems(ARM, 24, jax.random.PRNGKey(8))
    starts, targets = np.concatenate([starts, more[0]]), np.concatenate([targets, more[1]])
    kwargs = {"max_steps": STEPS, "tol": TOL, "block": 100, "chunk": MIN_BATCH}
    one = convergence_sweep(CONTROLLER, starts, targets, **kwargs, workers=1)
    two = convergence_sweep(CONTROLLER, starts, targets, **kwargs, workers=2)
    for name in ("reached", "steps", "error", "theta", "theta_target"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))
    np.testing.assert_array_equal(one.reached[:MIN_BATCH], sweep.reached)
    np.testing.assert_array_equal(one.steps[:MIN_BATCH], sweep.steps)
    # Rounding that depends on a row's place differs by at most ROUND_OFF eps |theta| a
    # step (a step's few dozen operations, |theta| <= pi); the closed loop contracts
    # (every trajectory here reaches a target or a stable attractor), so the
    # differences add up at most linearly over the STEPS steps.
    bound = STEPS * ROUND_OFF * np.finfo(float).eps * np.pi
    np.testing.assert_allclose(one.theta[:MIN_BATCH], sweep.theta, rtol=0, atol=bound)
    assert one.reached[MIN_BATCH:].any() and 0 < one.steps[MIN_BATCH:].min()


@pytest.mark.slow
def test_failed_reaches_end_on_an_eq36_fixed_point(long_sweep):
    """After LONG steps the spurious failures are at rest, and their final states satisfy
    eq. (36) with J^T to the bound of `rest_residual_bound` (the residual velocity
    vanishes), a thousand times closer than their start states; the slow reach
    succeeds."""
    failed = np.flatnonzero(~long_sweep.reached)
    np.testing.assert_array_equal(failed, np.arange(len(SPURIOUS)))
    final = jax.tree.map(lambda leaf: leaf[failed], long_sweep.state)
    residual, bound, clipped = rest_residuals(CONTROLLER, final)
    assert not clipped.any()
    assert np.all(residual <= bound)
    # At rest: the velocity terms of the bound are round-off, what is left is the drift
    # term (theta_T within drift_tol of the manifold) and the round-off allowance.
    assert np.all(np.linalg.norm(np.asarray(final.theta_dot), axis=1) < 1e-12)
    starts, targets = problems()
    initial = initial_states(CONTROLLER, starts, targets, chunk=MIN_BATCH)
    at_start = jax.vmap(spurious_fixed_point_residual, in_axes=(None, 0, 0, None))(
        CONTROLLER, starts[failed], initial.theta_target[failed], CONTROLLER.gamma
    )
    at_start = np.linalg.norm(np.asarray(at_start), axis=1)
    assert np.all(at_start > 1e-3)
    assert np.all(bound < 1e-3 * at_start)  # the end is on eq. (36), the start is not


def test_rest_identity_of_the_residual_against_numpy():
    """From rest (theta_dot = x_dot = 0) the next velocity is theta_dot' = tau alpha beta
    A^-1 r, A = I + W_theta^-1 J^T W_x J (eq. 13): the residual recomputed with NumPy
    from the advance's velocity, and the bound above it."""
    rng = np.random.default_rng(3)
    lower, upper = np.asarray(ARM.lower), np.asarray(ARM.upper)
    vite = CONTROLLER.vite
    scale = float(vite.tau * vite.alpha * vite.beta)
    for _ in range(3):
        theta, q = lower + rng.uniform(0.2, 0.8, (2, 4)) * (upper - lower)
        residual, theta_dot, bound = _from_rest(jnp.asarray(theta), jnp.asarray(q))
        w_theta_inv, w_x_inv = (np.asarray(w) for w in CONTROLLER.weights(theta, 0.1))
        jac = np.asarray(ARM.output_jacobian(jnp.asarray(theta)))
        a = np.eye(4) + (w_theta_inv[:, None] * jac.T / w_x_inv) @ jac
        expected = a @ np.asarray(theta_dot) / scale
        assert np.linalg.norm(residual) > 0.1  # not a fixed point
        np.testing.assert_allclose(residual, expected, rtol=1e-9, atol=1e-12)
        assert np.linalg.norm(residual) <= bound <= np.linalg.cond(a) * np.linalg.norm(residual)


@eqx.filter_jit
def _from_rest(theta, q):
    """Residual, next velocity and bound at rest at theta with theta_T = q on the
    manifold of x_T = K(q) (gamma = 0.1, the controller's)."""
    x_target = CONTROLLER.output(q)
    state = eqx.tree_at(lambda s: s.theta_target, CONTROLLER.init(theta, x_target), q)
    new = CONTROLLER.advance(state, x_target, jnp.zeros(3))
    residual = spurious_fixed_point_residual(CONTROLLER, theta, q, state.gamma)
    return residual, new.theta_dot, rest_residual_bound(CONTROLLER, state, new.theta_dot)


def test_residual_limits():
    """gamma = 0 (pure joint control): r = theta_T - theta; the target itself is a fixed
    point (r = 0)."""
    theta = jnp.asarray([0.3, -1.0, 0.2, -0.7])
    theta_t = jnp.asarray([0.5, -0.4, -0.3, -1.2])
    residual = eqx.filter_jit(spurious_fixed_point_residual)
    np.testing.assert_allclose(residual(CONTROLLER, theta, theta_t, 0.0), theta_t - theta)
    np.testing.assert_array_equal(residual(CONTROLLER, theta, theta, 0.1), np.zeros(4))


def test_decay_rate_and_settling_steps_closed_forms():
    """The seed's VITE is underdamped: |lambda| = sqrt(det M) = sqrt(1 - alpha tau); a
    critically damped one has rho = sqrt(1 - alpha tau) too (double root); settling
    steps = ceil(log(tol / d) / log(rho))."""
    vite = Vite()
    assert decay_rate(vite) == pytest.approx(np.sqrt(1 - 0.08), rel=1e-12)
    critical = Vite(alpha=0.5, beta=float(Vite(alpha=0.5, beta=0.1).critical_beta()))
    assert decay_rate(critical) == pytest.approx(np.sqrt(0.5), rel=1e-6)
    expected = int(np.ceil(np.log(1e-3 / 0.4) / np.log(np.sqrt(0.92))))
    assert settling_steps(vite, 0.4, 1e-3) == expected
    assert settling_steps(vite, 1e-4, 1e-3) == 0
    with pytest.raises(ValueError, match="stable"):
        settling_steps(Vite(alpha=2.5), 0.4, 1e-3)
    with pytest.raises(TypeError, match="Vite"):
        decay_rate(0.08)


def test_random_problems_are_reachable_and_reproducible():
    starts, targets = random_problems(ARM, 200, jax.random.PRNGKey(0))
    assert starts.shape == (200, 4) and targets.shape == (200, 3)
    assert np.all((starts >= np.asarray(ARM.lower)) & (starts <= np.asarray(ARM.upper)))
    assert np.all(np.linalg.norm(targets, axis=1) <= 0.201 + 1e-12)  # l1 + l2
    again = random_problems(ARM, 200, jax.random.PRNGKey(0))
    np.testing.assert_array_equal(again[0], starts)
    np.testing.assert_array_equal(again[1], targets)
    with pytest.raises(ValueError, match="positive integer"):
        random_problems(ARM, 0, jax.random.PRNGKey(0))
    with pytest.raises(TypeError, match="Chain"):
        random_problems("hoap2_arm", 3, jax.random.PRNGKey(0))


def test_sweep_validates_its_inputs():
    starts, targets = problems()
    kwargs = {"max_steps": 10, "tol": TOL}
    with pytest.raises(ValueError, match="targets"):
        convergence_sweep(CONTROLLER, starts, targets[:3], **kwargs)
    with pytest.raises(ValueError, match="starts"):
        convergence_sweep(CONTROLLER, starts[:, :3], targets, **kwargs)
    with pytest.raises(ValueError, match="tol"):
        convergence_sweep(CONTROLLER, starts, targets, max_steps=10, tol=-1.0)
    with pytest.raises(ValueError, match="max_steps"):
        convergence_sweep(CONTROLLER, starts, targets, max_steps=0, tol=TOL)
    with pytest.raises(ValueError, match="chunk"):
        convergence_sweep(CONTROLLER, starts, targets, **kwargs, chunk=4)
    with pytest.raises(ValueError, match="finite"):
        convergence_sweep(CONTROLLER, np.full_like(starts, np.nan), targets, **kwargs)
    with pytest.raises(TypeError, match="MultiReferential"):
        convergence_sweep(object(), starts, targets, **kwargs)
    with pytest.raises(ValueError, match="workers"):
        convergence_sweep(CONTROLLER, starts, targets, **kwargs, workers=0)
