"""The LQ high level of eq. (59) composed with the low level: on a point mass the low
level makes the plant the high-level model exactly, so the simulated hierarchy's cost
is the LQ optimum's cost-to-go; on a 2-link arm with gravity (an affine fitted model)
the hierarchy reaches its target; the linear hierarchy's gains (section 5.3, eq. 62);
validation."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import control
from reachkit import plants
from reachkit.control import hierarchy
from reachkit.control.hierarchical import (
    HierarchicalLowLevel,
    LinearHighLevelDynamics,
    LQHighLevel,
    composed_gain,
    integrator_lqr_gain,
    point_mass_dynamics,
)
from reachkit.sim import Task, simulate

DT, STEPS = 0.01, 50
W = 1e-4 * DT  # the control weight of eq. (57) per step, w Delta


@eqx.filter_jit
def run(plant, controller, x0, task, steps):
    return simulate(plant, controller, x0, task, DT, steps, integrator="euler")


def test_point_mass_hierarchy_attains_the_lq_optimal_cost():
    """x = [p; p'] of a 2-D point mass, y = x: the low level gives u = v exactly and the
    Euler step is the LQ model's, so |p_N - p*|^2 + sum v^T R v of the rollout equals
    the LQ cost-to-go V_0([y0; 1]) to round-off."""
    mass = plants.double_integrator(2)
    dynamics = point_mass_dynamics(2)
    high = LQHighLevel(dynamics, W * np.eye(2), dt=DT, horizon=STEPS)
    low = HierarchicalLowLevel(mass, lambda x: x, dynamics, np.eye(2))
    x0, target = jnp.array([0.0, 0.0, 0.1, -0.2]), jnp.array([0.3, 0.1])
    task = Task.reach(target, STEPS * DT)
    trajectory = run(mass, hierarchy(high, low), x0, task, STEPS)
    p_final = trajectory.states[-1, :2]
    cost = jnp.sum((p_final - target) ** 2) + W * jnp.sum(trajectory.controls**2)
    expected = high.solve(target).cost_to_go(jnp.concatenate([x0, jnp.ones(1)]))
    np.testing.assert_allclose(cost, expected, rtol=1e-10)
    assert float(jnp.linalg.norm(p_final - target)) < 0.01  # w small: it gets there


def test_gravity_offset_is_carried_by_the_augmented_state():
    """An affine model y' = F y + f0 + G v (a constant acceleration f0, as gravity): the
    LQ law cancels it on average, so the point mass under that constant force still
    reaches the target, and it misses when the model leaves f0 out."""
    mass = plants.double_integrator(1)
    g = 9.81
    truth = LinearHighLevelDynamics([[0, 1], [0, 0]], [[0], [1]], f0=[0, -g])
    ignorant = point_mass_dynamics(1)
    target = jnp.array([0.2])
    errors = {}
    for name, model in (("affine", truth), ("ignorant", ignorant)):
        high = LQHighLevel(model, W * np.eye(1), dt=DT, horizon=STEPS)
        # the low level of the exact model (f0 in f): eq. (7) cancels nothing it should keep
        low = HierarchicalLowLevel(mass, lambda x: x, truth, np.eye(1))
        trajectory = run(mass, hierarchy(high, low), jnp.zeros(2), Task.reach(target, 0.5), STEPS)
        errors[name] = float(jnp.abs(trajectory.states[-1, 0] - target[0]))
    assert errors["affine"] < 0.01 < errors["ignorant"]


def test_validation():
    dynamics = point_mass_dynamics(2)
    with pytest.raises(ValueError, match="R must have shape"):
        LQHighLevel(dynamics, np.eye(3))
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        LQHighLevel(dynamics, np.eye(2), horizon=0)
    with pytest.raises(ValueError, match="dt must be a step > 0"):
        LQHighLevel(dynamics, np.eye(2), dt=-1.0)
    with pytest.raises(TypeError, match="dynamics must be a LinearHighLevelDynamics"):
        LQHighLevel("point mass", np.eye(2))
    with pytest.raises(ValueError, match="rows"):
        LQHighLevel(dynamics, np.eye(2), rows=(0, 7)).solve(jnp.zeros(2))


#: The scalar closed form and python-control's Schur-method DARE: a few dozen rounded
#: operations each.
DARE_ROUND_OFF = 90 * np.finfo(float).eps


def test_integrator_lqr_gain_against_python_control():
    """g of the scalar DARE's closed form against control.dlqr (u = -L x: g = -L), and
    its continuous-time limit -1/sqrt(r) (|g + 1/sqrt(r)| <= O(dt / r) as dt -> 0)."""
    for dt, r in ((0.01, 36.8), (0.001, 2.0), (0.02, 1e-3)):
        L, _, _ = control.dlqr(np.eye(1), dt * np.eye(1), np.eye(1), r * np.eye(1))
        assert integrator_lqr_gain(dt, r) == pytest.approx(-float(L[0, 0]), rel=DARE_ROUND_OFF)
    r = 4.0
    gaps = [abs(integrator_lqr_gain(dt, r) + 1 / np.sqrt(r)) for dt in (1e-2, 1e-3)]
    assert gaps[1] < gaps[0] / 5  # first order in dt
    with pytest.raises(ValueError, match="dt and r must be positive"):
        integrator_lqr_gain(0.0, 1.0)


def test_composed_gain_is_the_closed_loop_of_the_three_levels():
    """Eq. (62): u = K (g (H x)) for every x (a scalar g and a matrix g), to the round-off
    of the products: four products of inner dimension at most 5, each within 5 eps of
    the absolute values' product (Higham 3.5), so 20 eps |K| |g| |H| |x| entrywise;
    shapes that do not chain are refused."""
    rng = np.random.default_rng(0)
    K, H, x = rng.normal(size=(3, 2)), rng.normal(size=(2, 5)), rng.normal(size=5)
    eps = np.finfo(float).eps
    for g in (-1.5, rng.normal(size=(2, 2))):
        G = np.asarray(g) * np.eye(2) if np.ndim(g) == 0 else g
        direct = K @ G @ (H @ x)
        size = np.abs(K) @ np.abs(G) @ np.abs(H) @ np.abs(x)
        assert np.all(np.abs(composed_gain(K, g, H) @ x - direct) <= 20 * eps * size)
    assert composed_gain(np.ones(3), 2.0, np.ones(4)).shape == (3, 4)
    with pytest.raises(ValueError, match="must chain"):
        composed_gain(K, np.ones((2, 3)), H)
