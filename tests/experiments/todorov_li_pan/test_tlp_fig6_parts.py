"""The parts of tlp-fig6 (Todorov-Li-Pan 5.2) that hold without running it: iLQG on the
muscle arm meets the box-constrained optimality conditions, the y = p low level written
on [p; p'] is the one on p, and the two hierarchies' rows."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.control.hierarchical import HierarchicalLowLevel, velocity_command_dynamics
from reachkit.control.optimal import ILQGOptions
from reachkit.control.optimal.ilqg import CONVERGED, rollout
from reachkit.experiments.todorov_li_pan.tlp_fig6 import (
    DT,
    PREDICTION,
    PREDICTION_SUBSTEPS,
    R_SCALE,
    low_level,
    optimum,
    reach_cost,
    reaches,
    start_state,
)
from reachkit.plants.muscle import effort

ARM = plants.get("muscle_arm")


@pytest.mark.slow  # compiles iLQG on the muscle arm (over 10 s on the 2-core machine)
def test_ilqg_reach_meets_the_box_constrained_optimality_conditions():
    """One reach of eq. (60): u in [0, 1] exactly; the shooting gradient of the cost
    vanishes on the free controls (to the level sqrt(tol) of its largest entry, for a
    relative cost change tol at convergence) and points outward on the clamped ones;
    the cost fell from the u = 0.1 start."""
    x0 = start_state(ARM)
    target = jnp.asarray(reaches(ARM, 1).targets)
    R = effort(ARM, R_SCALE)
    tol = 1e-10
    solution = jax.tree.map(
        lambda leaf: leaf[0],
        optimum(ARM, x0, target, R, noise=0.0, options=ILQGOptions(400, tolerance=tol)),
    )
    assert int(solution.status) == CONVERGED
    u, free = np.asarray(solution.u), np.asarray(solution.free)
    assert u.min() >= 0.0 and u.max() <= 1.0
    cost = reach_cost(ARM, target[0], R)
    grad = np.asarray(jax.grad(lambda u: rollout(ARM, cost, x0, u, DT)[1])(solution.u))
    assert np.abs(grad[free]).max() <= 1e2 * np.sqrt(tol) * np.abs(grad).max()
    at_lower, at_upper = u <= 0.0, u >= 1.0
    assert (~free).any() and np.all(at_lower[~free] | at_upper[~free])
    assert np.all(grad[~free & at_lower] >= 0) and np.all(grad[~free & at_upper] <= 0)
    costs = np.asarray(solution.costs)[: int(solution.n_costs)]
    assert costs[-1] < 0.1 * costs[0] and np.all(np.diff(costs) <= 0)


@pytest.mark.slow  # compiles two predictive low levels (over 10 s)
def test_y_equals_p_on_the_hand_state_is_the_low_level_on_p():
    """Weight 0 on the p' rows of eq. (7) leaves the y = p problem: u(v, x) equal to the
    low level with task map p and p' = v (to the QP's round-off)."""
    R = effort(ARM, R_SCALE)
    x0 = start_state(ARM)
    on_state = low_level(ARM, R, "y = p", x0)
    weight = float(on_state.row_weights[0])
    on_p = HierarchicalLowLevel(
        ARM, ARM.output, velocity_command_dynamics(2), R, prediction=PREDICTION,
        method=PREDICTION_SUBSTEPS, implicit=True, solver="mixed_qp", weights=(weight, 0.0),
    )  # fmt: skip
    np.testing.assert_array_equal(on_state.row_weights[2:], 0.0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = x0.at[4:].set(rng.uniform(0.02, 0.5, 6)).at[2:4].set(rng.normal(size=2))
        v = jnp.asarray(rng.normal(scale=0.3, size=2))
        a, b = np.asarray(on_state.control(v, x)), np.asarray(on_p.control(v, x))
        assert a.min() >= 0 and a.max() <= 1
        # the same QP from task maps that round differently: its Hessian's condition
        # number times eps, per unit of u
        X = np.asarray(on_p.constraint(v, x)[0])
        hessian = np.asarray(R) + 2 * weight * X.T @ X
        allowance = 10 * np.linalg.cond(hessian) * np.finfo(float).eps * max(1.0, a.max())
        np.testing.assert_allclose(a, b, rtol=0, atol=allowance)


def test_the_two_hierarchies_command_different_rows():
    """y = [p; p'] weights every row of eq. (7), y = p only the position rows."""
    R, x0 = effort(ARM, R_SCALE), start_state(ARM)
    both = np.asarray(low_level(ARM, R, "y = [p; p']", x0).row_weights)
    position = np.asarray(low_level(ARM, R, "y = p", x0).row_weights)
    assert np.all(both > 0) and np.all(position[:2] > 0) and np.all(position[2:] == 0)
    with pytest.raises(ValueError, match="kind must be one of"):
        low_level(ARM, R, "y = v", x0)
