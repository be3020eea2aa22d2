"""The low-level controller of Todorov-Li-Pan section 3.1 on rigid arms: with y = [p; p']
and the point-mass dynamics it is eq. (53) and gives the commanded hand acceleration
exactly; with y = p it needs the predictive dynamics (H B = 0) and then meets eq. (7)
with them; the potential term lowers the cost of eq. (12); the implicit method's
constraint; validation."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from reachkit import plants
from reachkit.control.hierarchical import (
    HierarchicalLowLevel,
    point_mass_dynamics,
    velocity_command_dynamics,
)
from reachkit.plants import LinearPlant

EPS = np.finfo(float).eps


@eqx.filter_jit
def control(low, v, x):
    """u(v, x) for a batch of commands and states."""
    return jax.vmap(low.control)(v, x)


@eqx.filter_jit
def constraint(low, v, x):
    return jax.vmap(low.constraint)(v, x)


@pytest.fixture(scope="module")
def arm():
    """The planar 3-link arm of section 5.1, with gravity (n(q, qd) has a gravity part)."""
    return plants.planar_family(3)


def hand_state(chain):
    """y = [p; p'] = [k(q); J(q) qd] (eq. 46)."""

    def h(x):
        q, qd = x[: chain.nq], x[chain.nq :]
        return jnp.concatenate([chain.output(x), chain.output_jacobian(q) @ qd])

    return h


def states(chain, count, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (count, chain.nq))
    qd = rng.uniform(-1, 1, (count, chain.nq))
    return jnp.asarray(np.concatenate([q, qd], 1)), jnp.asarray(rng.uniform(-10, 10, (count, 2)))


@pytest.mark.slow
def test_hand_state_with_point_mass_dynamics_is_eq_53(arm):
    """u = (J M^-1)^+ (p''* - Jdot qd + J M^-1 n) (eq. 53) for R = I, and the arm then has
    the commanded hand acceleration: J qdd + Jdot qd = v (the constraint's second row;
    the first, p' = J qd, holds identically)."""
    low = HierarchicalLowLevel(arm, hand_state(arm), point_mass_dynamics(2), np.eye(3))
    x, v = states(arm, 6)
    u = control(low, v, x)

    def reference(x, v, u):
        q, qd = x[:3], x[3:]
        J, M = arm.output_jacobian(q), arm.mass_matrix(q)
        jm = J @ jnp.linalg.inv(M)
        tau = jnp.linalg.pinv(jm) @ (v - arm.output_jdot_qdot(q, qd) + jm @ arm.bias(q, qd))
        hand = J @ arm.forward_dynamics(q, qd, u) + arm.output_jdot_qdot(q, qd)
        return tau, hand, jnp.linalg.cond(jm)

    expected, hand, cond = jax.jit(jax.vmap(reference))(x, v, u)
    # a backward-stable solve of the Gram of J M^-1 errs by cond^2 eps
    tol = 1e3 * EPS * (np.asarray(cond)[:, None] ** 2) * np.abs(np.asarray(expected)).max()
    assert np.all(np.abs(np.asarray(u - expected)) <= tol)
    assert np.all(np.abs(np.asarray(hand - v)) <= tol)


@pytest.mark.slow
def test_hand_position_needs_the_predictive_dynamics(arm):
    """y = p: H B = 0 (torque does not move the hand's position instantaneously); with
    the predictive dynamics of a 10 ms step, H B~ has full rank and u meets eq. (7)
    with a~, B~: H B~ u = v - H a~ (the predicted hand velocity is the command)."""
    x, v = states(arm, 4, seed=1)
    H_B = jax.jacfwd(arm.output)(x[0]) @ arm.control_matrix(x[0])
    assert float(jnp.abs(H_B).max()) == 0.0
    low = HierarchicalLowLevel(
        arm, arm.output, velocity_command_dynamics(2), np.eye(3), prediction=0.01
    )

    def one(v, x):  # one compilation for the constraint, u and the predicted velocity
        X, _ = low.constraint(v, x)
        u = low.control(v, x)
        a_tilde, b_tilde = low.plant_dynamics(x)
        return X, jax.jacfwd(arm.output)(x) @ (a_tilde + b_tilde @ u)

    X, predicted = jax.jit(jax.vmap(one))(v, x)
    assert all(np.linalg.matrix_rank(np.asarray(rows)) == 2 for rows in X)
    np.testing.assert_allclose(predicted, v, rtol=0, atol=1e-9)


def test_point_mass_velocity_command_moves_the_predicted_position():
    """The seed's point mass (x = [p; v], y = p) under eq. (27): an Euler step of the
    predictive dynamics moves p by dt times the command, p + dt v*, exactly."""
    mass = plants.double_integrator(1)
    dt = 0.02
    low = HierarchicalLowLevel(
        mass, lambda x: x[:1], velocity_command_dynamics(1), np.eye(1), prediction=dt
    )
    x, command = jnp.array([0.1, -0.4]), jnp.array([0.7])
    u = low.control(command, x)
    a_tilde, b_tilde = low.plant_dynamics(x)
    predicted = x + dt * (a_tilde + b_tilde @ u)
    np.testing.assert_allclose(predicted[:1], x[:1] + dt * command, rtol=0, atol=8 * EPS)


def target_posture(x):
    """g(x) of eq. (12): half the squared distance of qd to a joint velocity. (A g of q
    alone has B^T grad g = 0, B = [0; M^-1]: torque does not move q instantaneously.)"""
    return 0.5 * jnp.sum((x[3:] - jnp.array([0.3, 0.5, -0.2])) ** 2)


@pytest.mark.slow
def test_potential_lowers_the_cost_of_eq_12(arm):
    """With g(x) the constraint still holds, and the cost 1/2 u^T R u + (a + B u)^T grad g
    of eq. (12) is no larger than at the solution of eq. (11), which ignores g (eq. 14
    minimizes it over the same constraint set)."""
    args = (arm, hand_state(arm), point_mass_dynamics(2), np.eye(3))
    plain = HierarchicalLowLevel(*args)
    shaped = HierarchicalLowLevel(*args, potential=target_posture)
    x, v = states(arm, 4, seed=2)

    def cost(x, u):
        return 0.5 * u @ u + (arm.drift(x) + arm.control_matrix(x) @ u) @ jax.grad(target_posture)(
            x
        )

    @eqx.filter_jit  # one compiled program for both low levels and the costs
    def outcome(plain, shaped, v, x):
        u0, u1 = jax.vmap(plain.control)(v, x), jax.vmap(shaped.control)(v, x)
        X, c = jax.vmap(shaped.constraint)(v, x)
        return u1, X, c, jax.vmap(cost)(x, u0), jax.vmap(cost)(x, u1)

    u1, X, c, before, after = outcome(plain, shaped, v, x)
    np.testing.assert_allclose(jnp.einsum("bij,bj->bi", X, u1), c, rtol=0, atol=1e-9)
    assert np.all(np.asarray(after) <= np.asarray(before) + 1e-12 * np.abs(np.asarray(before)))
    assert np.any(np.asarray(after) < np.asarray(before))


@eqx.filter_jit
def _both_solvers(ranged, stacked, v, x):
    """u of both low levels and X, for a batch, in one compiled program."""
    return (
        jax.vmap(ranged.control)(v, x),
        jax.vmap(stacked.control)(v, x),
        constraint(ranged, v, x)[0],
    )


def test_stacked_solver_is_the_range_space_solve(arm):
    """Eq. (13)'s stacked system (solver "stacked") and the range-space solve give the
    same u with a potential (eq. 14), for y = p' = J qd (X = J M^-1 of full row rank,
    velocity commands): both are backward stable solves of one problem, so they agree
    to c eps (cond(stacked) + cond(X R^-1 X^T)) |u|, c = 64. For y = [p; p'] (zero rows
    in X) the stacked system is singular and the range-space solve is the one to use."""

    def hand_velocity(x):
        return arm.output_jacobian(x[:3]) @ x[3:]

    x, v = states(arm, 3, seed=5)
    args = (arm, hand_velocity, velocity_command_dynamics(2), np.eye(3))
    ranged = HierarchicalLowLevel(*args, potential=target_posture)
    stacked = HierarchicalLowLevel(*args, potential=target_posture, solver="stacked")
    u0, u1, X = map(np.asarray, _both_solvers(ranged, stacked, v, x))
    for Xi, a, b in zip(X, u0, u1, strict=True):
        N = scipy.linalg.null_space(Xi)
        cond = np.linalg.cond(np.vstack([Xi, N.T])) + np.linalg.cond(Xi @ Xi.T)
        assert np.linalg.norm(a - b) <= 64 * EPS * cond * np.linalg.norm(a)


def test_implicit_method_constraint_is_g_v(arm):
    """Eq. (37): the constraint H B u = G v, without f(y) - H a."""
    low = HierarchicalLowLevel(
        arm, hand_state(arm), point_mass_dynamics(2), np.eye(3), implicit=True
    )
    x, v = states(arm, 2, seed=3)
    X, c = constraint(low, v, x)
    np.testing.assert_allclose(c[:, 2:], v, rtol=0, atol=0)
    np.testing.assert_allclose(c[:, :2], 0, rtol=0, atol=0)
    u = control(low, v, x)
    np.testing.assert_allclose(jnp.einsum("bij,bj->bi", X[:, 2:], u), v, rtol=0, atol=1e-9)


@pytest.mark.slow
def test_batched_equals_single(arm):
    low = HierarchicalLowLevel(arm, hand_state(arm), point_mass_dynamics(2), np.eye(3))
    x, v = states(arm, 5, seed=4)
    single = eqx.filter_jit(lambda low, v, x: low.control(v, x))(low, v[2], x[2])
    np.testing.assert_allclose(control(low, v, x)[2], single, rtol=0, atol=1e-12)


def test_validation(arm):
    h, dyn = hand_state(arm), point_mass_dynamics(2)
    with pytest.raises(ValueError, match="task_map gives y of shape"):
        HierarchicalLowLevel(arm, arm.output, dyn, np.eye(3))
    with pytest.raises(ValueError, match="R must have shape"):
        HierarchicalLowLevel(arm, h, dyn, np.eye(2))
    with pytest.raises(ValueError, match=r"R.* must be positive definite"):
        HierarchicalLowLevel(arm, h, dyn, -np.eye(3))
    with pytest.raises(ValueError, match="prediction must be None or a step > 0"):
        HierarchicalLowLevel(arm, h, dyn, np.eye(3), prediction=0.0)
    with pytest.raises(ValueError, match="solver must be one of"):
        HierarchicalLowLevel(arm, h, dyn, np.eye(3), solver="newton")
    with pytest.raises(TypeError, match="dynamics must be an AbstractHighLevelDynamics"):
        HierarchicalLowLevel(arm, h, "point mass", np.eye(3))
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        HierarchicalLowLevel("arm", h, dyn, np.eye(3))
    with pytest.raises(ValueError, match="dim must be a positive integer"):
        point_mass_dynamics(0)


def pulling_plant(lower=0.0, upper=1.0):
    """x' = B u: a 2-D point pulled by four one-sided actuators 0 <= u <= 1 (as muscles)."""
    B = np.array([[1.0, -1.0, 0.5, -0.5], [0.0, 0.3, 1.0, -1.0]])
    return LinearPlant(np.zeros((2, 2)), B, u_min=lower, u_max=upper)


@pytest.mark.slow
def test_qp_low_level_respects_the_bounds_and_the_constraint():
    """solver "qp": eq. (7) with 0 <= u <= 1. Where the least-cost solution of eq. (11)
    has negative entries the QP clamps them and still meets B u = v; with loose bounds
    it is eq. (11)."""
    v = jnp.array([0.4, 0.9])
    bounded = HierarchicalLowLevel(
        pulling_plant(), lambda x: x, velocity_command_dynamics(2), np.eye(4), solver="qp"
    )
    loose = HierarchicalLowLevel(
        pulling_plant(-10.0, 10.0), lambda x: x, velocity_command_dynamics(2), np.eye(4)
    )
    x = jnp.zeros(2)
    unbounded = loose.control(v, x)
    assert float(unbounded.min()) < 0  # the bounds act
    solution = bounded.qp(v, x)
    assert bool(solution.converged)
    u = solution.u
    assert float(u.min()) >= 0.0 and float(u.max()) <= 1.0
    np.testing.assert_allclose(pulling_plant().B @ u, v, rtol=0, atol=1e-12)
    looser = HierarchicalLowLevel(
        pulling_plant(-10.0, 10.0),
        lambda x: x,
        velocity_command_dynamics(2),
        np.eye(4),
        solver="qp",
    )
    np.testing.assert_allclose(looser.control(v, x), unbounded, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_qp_warm_start_in_a_cascade_gives_the_cold_solutions():
    """In a hierarchy the "qp" low level warm-starts each step from the last active set;
    the controls equal the cold-started QP's at the same states."""
    from reachkit.control import hierarchy
    from reachkit.control.hierarchical import LQHighLevel
    from reachkit.sim import Task, simulate

    plant = pulling_plant()
    dynamics = velocity_command_dynamics(2)
    low = HierarchicalLowLevel(plant, lambda x: x, dynamics, np.eye(4), solver="qp")
    high = LQHighLevel(dynamics, 1e-3 * np.eye(2), dt=0.01, horizon=30)
    run = eqx.filter_jit(
        lambda c: simulate(plant, c, jnp.zeros(2), Task.reach(jnp.array([0.3, 0.4]), 0.3), 0.01, 30)
    )
    trajectory = run(hierarchy(high, low))
    assert float(trajectory.controls.min()) >= 0.0
    state = high.init(jnp.zeros(2), Task.reach(jnp.array([0.3, 0.4]), 0.3))
    commands = []
    for x in trajectory.states[:-1]:
        v, state = high.reference(state, x, 0.0)
        commands.append(v)
    cold = jax.jit(jax.vmap(low.control))(jnp.stack(commands), trajectory.states[:-1])
    np.testing.assert_allclose(trajectory.controls, cold, rtol=0, atol=1e-10)
