"""ilqg_batch: each problem's solution is the one `ilqg` gives it alone (the same
compiled solver, whatever the threads; test_ilqg checks the lock-step `jax.vmap(ilqg)`
against lone solves); arguments shared or per problem; validation."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_ilqg import DT, KNOTS, X0, linear_plant, quadratic_cost, solve  # the same directory

from reachkit._threads import check_workers, thread_map
from reachkit.control.optimal import ilqg_batch
from reachkit.control.optimal.ilqg import CONVERGED

BATCH = 5  # odd: the threads' shares differ in size


@pytest.fixture(scope="module")
def problems():
    """A bounded planar mass toward BATCH targets, from BATCH starts."""
    rng = np.random.default_rng(1)
    targets = np.concatenate([rng.uniform(-0.5, 0.5, (BATCH, 2)), np.zeros((BATCH, 2))], 1)
    starts = X0 + np.concatenate([rng.uniform(-0.2, 0.2, (BATCH, 2)), np.zeros((BATCH, 2))], 1)
    costs = jax.vmap(quadratic_cost)(jnp.asarray(targets))
    return linear_plant(bound=1.0), costs, targets, jnp.asarray(starts)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_each_problem_gets_its_lone_solution(problems, workers):
    plant, costs, targets, starts = problems
    u_init = jnp.zeros((KNOTS, 2))
    batch = ilqg_batch(plant, costs, starts, u_init, DT, integrator="euler", workers=workers)
    assert batch.u.shape == (BATCH, KNOTS, 2) and batch.K.shape == (BATCH, KNOTS, 2, 4)
    for i, target in enumerate(targets):
        alone = solve(plant, quadratic_cost(target), starts[i], u_init, DT, integrator="euler")
        # The same compiled computation on the same inputs: identical, not just close.
        for name in ("x", "u", "K", "cost", "iterations", "status"):
            np.testing.assert_array_equal(
                np.asarray(getattr(batch, name)[i]), np.asarray(getattr(alone, name))
            )
    assert np.all(np.asarray(batch.status) == CONVERGED)
    assert np.all(np.abs(np.asarray(batch.u)) <= 1.0)


def test_shared_start_is_broadcast(problems):
    plant, costs, _, _ = problems
    u_init = jnp.zeros((KNOTS, 2))
    shared = ilqg_batch(plant, costs, jnp.asarray(X0), u_init, DT, integrator="euler")
    starts = jnp.broadcast_to(jnp.asarray(X0), (BATCH, 4))
    each = ilqg_batch(plant, costs, starts, u_init, DT, integrator="euler")
    np.testing.assert_array_equal(np.asarray(shared.u), np.asarray(each.u))
    np.testing.assert_array_equal(np.asarray(shared.x[:, 0]), np.asarray(starts))


def test_validation(problems):
    plant, costs, _, starts = problems
    u = jnp.zeros((KNOTS, 2))
    with pytest.raises(ValueError, match="lead with the batch axis"):
        ilqg_batch(plant, quadratic_cost(), starts, u, DT)
    mixed = eqx.tree_at(lambda c: c.R, costs, jnp.eye(2))
    with pytest.raises(ValueError, match="lead with the batch axis"):
        ilqg_batch(plant, mixed, starts, u, DT)
    with pytest.raises(TypeError, match="costs must be an AbstractCost"):
        ilqg_batch(plant, {"target": starts}, starts, u, DT)
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        ilqg_batch("arm", costs, starts, u, DT)
    with pytest.raises(ValueError, match=r"x0 must have shape \(4,\) \(shared\) or \(5, 4\)"):
        ilqg_batch(plant, costs, starts[:3], u, DT)
    with pytest.raises(ValueError, match="u_init must have shape"):
        ilqg_batch(plant, costs, starts, jnp.zeros(KNOTS), DT)
    with pytest.raises(ValueError, match="u_init must have shape"):
        ilqg_batch(plant, costs, starts, jnp.zeros((3, KNOTS, 2)), DT)
    for workers in (0, 1.5, True):
        with pytest.raises(ValueError, match="workers must be a positive integer"):
            ilqg_batch(plant, costs, starts, u, DT, workers=workers)
    with pytest.raises(ValueError, match="dt must be"):  # ilqg's own checks, per problem
        ilqg_batch(plant, costs, starts, u, -1.0)


def test_thread_map_keeps_the_order():
    parts = list(range(7))
    assert thread_map(lambda p: p * p, parts, 3) == [p * p for p in parts]
    assert check_workers(None, 4) == 4
