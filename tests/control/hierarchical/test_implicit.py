"""The implicit method (Todorov-Li-Pan eq. 37): the augmented plant is the plant under the
low level, the implicit low level leaves the passive dynamics to the high level, the
warm-start commands reproduce given controls, the cost is charged through u(v, x), and
the two-level controller applies the high level's feedback then the low level."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.control.hierarchical import HierarchicalLowLevel, point_mass_dynamics
from reachkit.control.hierarchical.fitting import task_rates
from reachkit.control.hierarchical.implicit import (
    AugmentedPlant,
    ImplicitHierarchy,
    LowLevelCost,
    implicit_commands,
)
from reachkit.control.optimal.ilqg import ILQGSolution, ReachingCost
from reachkit.task import Task

EPS = np.finfo(float).eps
ARM = plants.planar_family(2, gravity=9.81)
R = 1e-7 * np.eye(2)
EXPLICIT = HierarchicalLowLevel(ARM, ARM.hand_state, point_mass_dynamics(2), R)
IMPLICIT = HierarchicalLowLevel(ARM, ARM.hand_state, point_mass_dynamics(2), R, implicit=True)


def states(count, seed=0):
    """Postures away from the stretched arm (q2 in [0.5, 2.5]: J well conditioned)."""
    rng = np.random.default_rng(seed)
    q = np.stack([rng.uniform(-np.pi, np.pi, count), rng.uniform(0.5, 2.5, count)], 1)
    return jnp.asarray(np.concatenate([q, rng.uniform(-1, 1, (count, 2))], 1))


@jax.jit
def _augmented(x, v):
    """(dynamics, drift + B v, the plant under u(v, x)) for both low levels."""
    out = []
    for low in (EXPLICIT, IMPLICIT):
        plant = AugmentedPlant(ARM, low)
        out.append(
            (
                plant.dynamics(x, v),
                plant.drift(x) + plant.control_matrix(x) @ v,
                ARM.dynamics(x, low.control(v, x)),
            )
        )
    return out


@pytest.mark.slow
def test_augmented_plant_is_the_plant_under_the_low_level():
    """x' = a + B u(v, x); u is linear in v (eq. 11 and 37 without a potential), so the
    control-affine form at v = 0 is exact to round-off."""
    rng = np.random.default_rng(1)
    plant = AugmentedPlant(ARM, IMPLICIT)
    assert (plant.nx, plant.nu, plant.ny, plant.n_position) == (4, 2, 2, 2)
    assert np.all(np.isinf(plant.u_min)) and np.all(np.isinf(plant.u_max))
    for x in states(6):
        v = jnp.asarray(rng.uniform(-10, 10, 2))
        for dynamics, affine, reference in _augmented(x, v):
            np.testing.assert_array_equal(dynamics, reference)
            scale = 1e3 * EPS * max(np.abs(reference).max(), 1.0)
            np.testing.assert_allclose(affine, reference, rtol=0, atol=scale)
    np.testing.assert_array_equal(plant.output(states(1)[0]), ARM.output(states(1)[0]))


@jax.jit
def _rates(x, v):
    """The task rates of the plant without control and of both augmented plants."""
    passive = task_rates(ARM, ARM.hand_state, x, jnp.zeros((x.shape[0], 2)))
    return passive, *(
        task_rates(AugmentedPlant(ARM, low), ARM.hand_state, x, v) for low in (IMPLICIT, EXPLICIT)
    )


@pytest.mark.slow
def test_implicit_low_level_leaves_the_passive_dynamics_to_the_high_level():
    """With eq. (37), p'' = v + (H a)_p'': the command is the hand acceleration less the
    passive part, which the explicit low level (eq. 11, f = [p'; 0]) cancels instead
    (p'' = v). The first rows, p' = J qd, hold identically."""
    rng = np.random.default_rng(2)
    x = states(8, seed=3)
    v = jnp.asarray(rng.uniform(-10, 10, (8, 2)))
    passive, implicit, explicit = _rates(x, v)
    for rates, offset in ((implicit, passive[:, 2:]), (explicit, 0.0)):
        scale = 1e4 * EPS * (np.abs(v).max() + np.abs(passive).max())
        np.testing.assert_allclose(rates[:, 2:], v + offset, rtol=0, atol=scale)
        np.testing.assert_allclose(rates[:, :2], passive[:, :2], rtol=0, atol=scale)


def test_implicit_commands_reproduce_the_controls():
    """On the non-redundant arm u(v, x) of eq. (37) is a bijection: the warm-start
    commands of given torques give those torques back (to the round-off of the two
    solves through J M^-1, of condition below 1e3 on these postures)."""
    rng = np.random.default_rng(4)
    x = states(10, seed=5)
    u = jnp.asarray(rng.uniform(-5, 5, (10, 2)))
    back = jax.jit(lambda x, u: jax.vmap(IMPLICIT.control)(implicit_commands(IMPLICIT, x, u), x))(
        x, u
    )
    np.testing.assert_allclose(back, u, rtol=0, atol=1e5 * EPS * np.abs(u).max())


def test_low_level_cost_charges_the_plant_control():
    target = jnp.array([0.3, 0.4])
    cost = ReachingCost(ARM, target, jnp.asarray(R), final_weight=1.0)
    charged = LowLevelCost(cost, IMPLICIT)
    x, v = states(1, seed=6)[0], jnp.array([1.5, -2.0])
    k = jnp.asarray(3)
    got, expected, final, expected_final = eqx.filter_jit(
        lambda x, v: (
            charged.running(x, v, k),
            cost.running(x, IMPLICIT.control(v, x), k),
            charged.final(x),
            cost.final(x),
        )
    )(x, v)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(final, expected_final)


def _solution(knots: int, seed: int, nv: int = 2) -> ILQGSolution:
    rng = np.random.default_rng(seed)
    nx = ARM.nx
    return ILQGSolution(
        x=jnp.asarray(np.concatenate([states(knots + 1, seed)])),
        u=jnp.asarray(rng.normal(size=(knots, nv))),
        K=jnp.asarray(rng.normal(size=(knots, nv, nx))),
        k=jnp.zeros((knots, nv)),
        free=jnp.ones((knots, nv), bool),
        cost=jnp.asarray(0.0),
        costs=jnp.zeros(2),
        n_costs=jnp.asarray(1),
        iterations=jnp.asarray(1),
        mu=jnp.asarray(0.0),
        status=jnp.asarray(0),
        qp_failures=jnp.asarray(0),
    )


def test_implicit_hierarchy_applies_the_feedback_then_the_low_level():
    """Step k: v = v_k + K_k (x - x_k), u = u(v, x); after the horizon the last knot."""
    solution = _solution(3, seed=7)
    controller = ImplicitHierarchy(IMPLICIT, solution)
    x = states(1, seed=8)[0]
    state = controller.init(x, Task.reach(jnp.zeros(2), 1.0))
    step, control = eqx.filter_jit(controller.step), eqx.filter_jit(IMPLICIT.control)
    for k in (0, 1, 2, 3, 4):
        u, state = step(state, x, jnp.asarray(0.0))
        knot = min(k, 2)
        v = solution.u[knot] + solution.K[knot] @ (x - solution.x[knot])
        np.testing.assert_allclose(u, control(v, x), rtol=1e-12)
        assert int(state[0]) == k + 1


def test_validation():
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        AugmentedPlant("arm", IMPLICIT)
    with pytest.raises(TypeError, match="low_level must be an AbstractLowLevel"):
        AugmentedPlant(ARM, "low")
    with pytest.raises(TypeError, match="cost must be an AbstractCost"):
        LowLevelCost("cost", IMPLICIT)
    with pytest.raises(TypeError, match="solution must be an ILQGSolution"):
        ImplicitHierarchy(IMPLICIT, "solution")
    with pytest.raises(ValueError, match="commands"):
        ImplicitHierarchy(IMPLICIT, _solution(2, 1, nv=3))
    with pytest.raises(ValueError, match="controls"):
        implicit_commands(IMPLICIT, states(3), jnp.zeros((2, 2)))


@pytest.mark.slow
def test_implicit_ilqg_finds_the_plant_optimum_on_a_non_redundant_arm():
    """With Euler steps, the augmented problem is the plant's problem under the change of
    control u = u(v, x_k), a bijection for y = [p; p'] on the 2-link arm: iLQG on each
    converges to the same optimum. Both stop at a relative cost change of 1e-12; the
    costs are compared at 1e-8 (a Gauss-Newton iterate's gap to the optimum is a
    multiple of its last step), and since J(u) - J* = 1/2 du^T H du near a minimum the
    torques then agree to about sqrt(1e-8) = 1e-4 relative."""
    from reachkit.control.optimal import ILQGOptions, ilqg

    knots, dt = 40, 0.01
    x0 = jnp.array([-np.pi / 3, 2 * np.pi / 3, 0.0, 0.0])
    target = ARM.output(x0) + jnp.array([0.1, 0.05])
    cost = ReachingCost(ARM, target, jnp.asarray(R) * 1e3, final_weight=1.0)
    options = ILQGOptions(max_iterations=200, tolerance=1e-12)
    hold = jnp.tile(ARM.gravity(x0[:2]), (knots, 1))
    plant = ilqg(ARM, cost, x0, hold, dt, integrator="euler", options=options)
    states = plant.x[:-1]
    warm = implicit_commands(IMPLICIT, states, hold)
    implicit = ilqg(
        AugmentedPlant(ARM, IMPLICIT),
        LowLevelCost(cost, IMPLICIT),
        x0,
        warm,
        dt,
        integrator="euler",
        options=options,
    )
    assert int(plant.status) == 0 and int(implicit.status) == 0
    gap = 1e-8
    np.testing.assert_allclose(implicit.cost, plant.cost, rtol=gap)
    torques = jax.vmap(IMPLICIT.control)(implicit.u, implicit.x[:-1])
    np.testing.assert_allclose(torques, plant.u, rtol=0, atol=np.sqrt(gap) * np.abs(plant.u).max())


def test_low_level_cost_derivatives_are_gauss_newton_through_u():
    """`LowLevelCost.derivatives`: the gradient in (x, v) is exact (jax.grad of the
    composed cost); the v-Hessian is exact where u is linear in v (eq. 37's explicit
    law: u = (H B)^+_R G v, so d^2u/dv^2 = 0); the x- and xv-Hessians are the exact
    ones less l_u d^2u, the term Gauss-Newton drops."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from reachkit import plants
    from reachkit.control.hierarchical import HierarchicalLowLevel, point_mass_dynamics
    from reachkit.control.hierarchical.implicit import LowLevelCost
    from reachkit.control.optimal import ReachingCost

    arm = plants.planar_family(2)
    low = HierarchicalLowLevel(
        arm, arm.hand_state, point_mass_dynamics(2), 1e-2 * np.eye(2), implicit=True
    )
    cost = LowLevelCost(ReachingCost(arm, jnp.array([0.3, 0.8]), 1e-2 * jnp.eye(2),
                                     window_weight=1.0, dt=1e-3), low)  # fmt: skip
    x, v, k = jnp.array([0.3, 1.2, 0.4, -0.2]), jnp.array([0.5, -1.0]), jnp.asarray(3)
    l_x, l_v, l_xx, l_xv, l_vv = cost.derivatives(x, v, k)
    g_x, g_v = jax.grad(cost.running, argnums=(0, 1))(x, v, k)
    h_vv = jax.hessian(cost.running, argnums=1)(x, v, k)
    scale = max(float(jnp.abs(g_x).max()), float(jnp.abs(h_vv).max()), 1.0)
    eps = 1e3 * np.finfo(float).eps * scale
    np.testing.assert_allclose(l_x, g_x, rtol=0, atol=eps)
    np.testing.assert_allclose(l_v, g_v, rtol=0, atol=eps)
    np.testing.assert_allclose(l_vv, h_vv, rtol=0, atol=eps)
    # the exact Hessians less the dropped term l_u . d^2u
    u = low.control(v, x)
    g_u = jax.grad(cost.cost.running, argnums=1)(x, u, k)
    exact_xx = jax.hessian(cost.running, argnums=0)(x, v, k)
    u_xx = jax.hessian(lambda x: low.control(v, x))(x)
    exact_xv = jax.jacfwd(jax.grad(cost.running, argnums=0), argnums=1)(x, v, k)
    u_xv = jax.jacfwd(jax.jacfwd(low.control, argnums=1), argnums=0)(v, x)  # (nu, nx, nv)
    scale = max(scale, float(jnp.abs(exact_xx).max()))
    eps = 1e3 * np.finfo(float).eps * scale
    np.testing.assert_allclose(l_xx, exact_xx - jnp.einsum("i,ijk->jk", g_u, u_xx), atol=eps)
    np.testing.assert_allclose(l_xv, exact_xv - jnp.einsum("i,ijk->jk", g_u, u_xv), atol=eps)
