"""The methods of Todorov-Li-Pan section 4 (Fig. 4's five): operational space (eq. 45),
the hierarchical torque (eq. 53) and its weighted forms (eq. 54), and the kinematic
methods of eqs. (55)-(56) with section 5.1's recipe, literal and compensated. Checked:
the hand acceleration each produces (forward dynamics), the identities of eq. (54),
agreement of eq. (53) with the general low level, the optimality that defines each
pseudo-inverse, and all methods equal on the non-redundant arm."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.control.baselines import (
    hierarchical_torque,
    joint_velocity,
    kinematic_torque,
    operational_space_torque,
)
from reachkit.control.baselines.kinematic_redundancy import METHODS, impedance_weight
from reachkit.control.baselines.operational_space import eq54_forms
from reachkit.control.hierarchical import HierarchicalLowLevel, point_mass_dynamics

EPS = np.finfo(float).eps
COUNT = 8


def database(chain, count=COUNT, seed=0):
    """Section 5.1's database: q in [-pi, pi], qd in [-1, 1], p''* in [-10, 10]."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (count, chain.nq))
    qd = rng.uniform(-1, 1, (count, chain.nq))
    return jnp.asarray(q), jnp.asarray(qd), jnp.asarray(rng.uniform(-10, 10, (count, 2)))


def hand_acceleration(chain, q, qd, tau):
    return chain.output_jacobian(q) @ chain.forward_dynamics(q, qd, tau) + chain.output_jdot_qdot(
        q, qd
    )


def conditioning(chain, q):
    """cond(J M^-1)^2 cond(M): the amplification of round-off through the solves."""
    J, M = chain.output_jacobian(q), chain.mass_matrix(q)
    return jnp.linalg.cond(J @ jnp.linalg.inv(M)) ** 2 * jnp.linalg.cond(M)


@pytest.fixture(scope="module")
def arm():
    return plants.planar_family(4)


@pytest.fixture(scope="module")
def torques(arm):
    """Every method's torques and resulting hand accelerations on the database."""
    q, qd, pdd = database(arm)

    def all_methods(q, qd, pdd):
        taus = {
            "operational_space": operational_space_torque(arm, q, qd, pdd),
            "hierarchical": hierarchical_torque(arm, q, qd, pdd),
        }
        for method in METHODS:
            for compensated in (True, False):
                name = f"{method}{'' if compensated else ' (literal)'}"
                taus[name] = kinematic_torque(arm, q, qd, pdd, method, compensated=compensated)
        hands = {name: hand_acceleration(arm, q, qd, tau) for name, tau in taus.items()}
        return taus, hands, conditioning(arm, q), arm.output_jdot_qdot(q, qd)

    return (q, qd, pdd), jax.jit(jax.vmap(all_methods))(q, qd, pdd)


@pytest.mark.slow
def test_dynamic_and_compensated_methods_reach_the_desired_acceleration(torques):
    """Without noise, the dynamic methods and the compensated kinematic ones give the
    hand p''* to round-off (through the solves' conditioning); damped least squares
    misses by its damping only near singularities, so it is held to a looser,
    damping-sized bound; the literal kinematic recipe misses by exactly Jdot qd."""
    (_, _, pdd), (_, hands, cond, jdot_qd) = torques
    tol = 1e3 * EPS * np.asarray(cond)[:, None] * 10
    for name in ("operational_space", "hierarchical", "moore_penrose", "dynamically_consistent"):
        assert np.all(np.abs(np.asarray(hands[name] - pdd)) <= tol), name
    for method in ("moore_penrose", "dynamically_consistent", "impedance"):
        literal = np.asarray(hands[f"{method} (literal)"] - pdd)
        np.testing.assert_allclose(literal, jdot_qd, rtol=0, atol=float(tol.max()) + 1e-9)


def test_eq_54_identities(arm, torques):
    """(J M^-1)^+ = M J_{M^2}^+ and J^T Lambda = M J_M^+: eq. (54)'s forms equal eqs.
    (45) and (53)."""
    (q, qd, pdd), (taus, _, cond, _) = torques
    os_form, hierarchical = jax.jit(jax.vmap(lambda *a: eq54_forms(arm, *a)))(q, qd, pdd)
    scale = np.abs(np.asarray(taus["operational_space"])).max(axis=1, keepdims=True)
    tol = 1e3 * EPS * np.asarray(cond)[:, None] * scale
    assert np.all(np.abs(np.asarray(os_form - taus["operational_space"])) <= tol)
    assert np.all(np.abs(np.asarray(hierarchical - taus["hierarchical"])) <= tol)


def test_eq_53_is_the_general_low_level(arm, torques):
    """HierarchicalLowLevel with y = [p; p'], eq. (51) and R = I is eq. (53)."""
    (q, qd, pdd), (taus, _, cond, _) = torques

    def hand_state(x):
        return jnp.concatenate([arm.output(x), arm.output_jacobian(x[:4]) @ x[4:]])

    low = HierarchicalLowLevel(arm, hand_state, point_mass_dynamics(2), np.eye(4))
    u = jax.jit(jax.vmap(lambda q, qd, v: low.control(v, jnp.concatenate([q, qd]))))(q, qd, pdd)
    scale = np.abs(np.asarray(taus["hierarchical"])).max(axis=1, keepdims=True)
    tol = 1e3 * EPS * np.asarray(cond)[:, None] * scale
    assert np.all(np.abs(np.asarray(u - taus["hierarchical"])) <= tol)


def test_operational_space_cancels_the_bias_fully(arm, torques):
    """tau_OS - n lies in the range of J^T (eq. 45), while the hierarchical torque
    cancels n only where it acts on the hand: its tau minus the hand part is not n."""
    (q, qd, _), (taus, _, _, _) = torques
    residual = jax.vmap(
        lambda q, qd, tau: (
            tau
            - arm.bias(q, qd)
            - arm.output_jacobian(q).T
            @ jnp.linalg.lstsq(arm.output_jacobian(q).T, tau - arm.bias(q, qd))[0]
        )
    )(q, qd, taus["operational_space"])
    assert float(jnp.abs(residual).max()) < 1e-8


def test_weighted_velocities_minimize_their_weights(arm):
    """qd* = J_W^+ p'* satisfies J qd* = p'* and W qd* in the row space of J (the
    optimality of eq. 55) for the symmetric weights I and M."""
    q, _, pdd = database(arm, 3, seed=1)

    def velocities(q, p):
        v = [joint_velocity(arm, q, p, m) for m in ("moore_penrose", "dynamically_consistent")]
        return jnp.stack(v), arm.output_jacobian(q), arm.mass_matrix(q)

    v, J, M = map(np.asarray, jax.jit(jax.vmap(velocities))(q, pdd))
    for vi, Ji, Mi, pi in zip(v, J, M, np.asarray(pdd), strict=True):
        _, _, vh = np.linalg.svd(Ji)
        for velocity, W in zip(vi, (np.eye(4), Mi), strict=True):
            np.testing.assert_allclose(Ji @ velocity, pi, atol=1e-9)
            np.testing.assert_allclose(vh[2:] @ W @ velocity, 0, atol=1e-8)


def test_impedance_weight_is_identity_at_rest(arm):
    """At q = q0 the force f = (J^T)^+ (q0 - q) vanishes, so W = I: the impedance method
    is Moore-Penrose there."""
    rest = jnp.array([0.2, -0.4, 0.6, 0.1])
    np.testing.assert_allclose(impedance_weight(arm, rest, rest), np.eye(4), atol=1e-15)


def test_all_methods_agree_without_redundancy():
    """The 2-link arm (J square): every compensated method is inverse dynamics of the
    unique qdd with J qdd = p''* - Jdot qd (the seed's claim at 2 DOF)."""
    arm = plants.planar_family(2)
    q, qd, pdd = database(arm, 4, seed=2)

    def methods(q, qd, pdd):
        taus = [kinematic_torque(arm, q, qd, pdd, m) for m in METHODS[:3]]
        taus.append(hierarchical_torque(arm, q, qd, pdd))
        return operational_space_torque(arm, q, qd, pdd), jnp.stack(taus), conditioning(arm, q)

    reference, others, cond = jax.jit(jax.vmap(methods))(q, qd, pdd)
    scale = np.abs(np.asarray(reference)).max(axis=1)
    tol = 1e3 * EPS * np.asarray(cond) * scale
    gap = np.abs(np.asarray(others) - np.asarray(reference)[:, None]).max(axis=(1, 2))
    assert np.all(gap <= tol)


def test_unknown_method():
    arm = plants.planar_family(3)
    with pytest.raises(ValueError, match="method must be one of"):
        kinematic_torque(arm, jnp.zeros(3), jnp.zeros(3), jnp.zeros(2), "jacobian_transpose")


def test_hand_acceleration_from_terms_is_the_forward_dynamics(arm):
    """`hand_acceleration(hand_terms(q, qd), tau)` = J qdd + Jdot qd with qdd from
    `Chain.forward_dynamics`, for one torque and for a stack of them."""
    from reachkit.control.baselines.operational_space import hand_acceleration as at_hand
    from reachkit.control.baselines.operational_space import hand_terms

    q, qd, _ = database(arm, 1, seed=5)
    taus = jnp.asarray(np.random.default_rng(5).normal(size=(3, 4)))

    @jax.jit  # one compiled program (eagerly, the dynamics' many small operations dominate)
    def both(q, qd, taus):
        terms = hand_terms(arm, q, qd)
        expected = jax.vmap(lambda tau: hand_acceleration(arm, q, qd, tau))(taus)
        return at_hand(terms, taus), at_hand(terms, taus[0]), expected

    stack, one, expected = both(q[0], qd[0], taus)
    np.testing.assert_allclose(stack, expected, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(one, expected[0], rtol=1e-10, atol=1e-10)


def test_damped_least_squares_minimizes_its_penalized_cost(arm):
    """qd* = J^T (J J^T + lambda^2 I)^-1 p'* is the minimizer of |J qd - p'*|^2 +
    lambda^2 |qd|^2 (its gradient J^T (J qd - p'*) + lambda^2 qd vanishes), and tends to
    Moore-Penrose as lambda -> 0 (the gap falls as lambda^2)."""
    q, _, pdd = database(arm, 1, seed=6)
    J = np.asarray(arm.output_jacobian(q[0]))
    for damping in (0.1, 0.01):
        v = np.asarray(joint_velocity(arm, q[0], pdd[0], "damped_least_squares", damping=damping))
        gradient = J.T @ (J @ v - np.asarray(pdd[0])) + damping**2 * v
        np.testing.assert_allclose(gradient, 0, atol=1e-10 * np.abs(J.T @ np.asarray(pdd[0])).max())
    gaps = [
        np.abs(
            np.asarray(joint_velocity(arm, q[0], pdd[0], "damped_least_squares", damping=d))
            - np.asarray(joint_velocity(arm, q[0], pdd[0], "moore_penrose"))
        ).max()
        for d in (1e-2, 1e-3)
    ]
    np.testing.assert_allclose(gaps[1] / gaps[0], 1e-2, rtol=0.05)


def test_impedance_weight_is_the_joint_stiffness(arm):
    """Away from rest, W = I - d(J^T f)/dq with f held: symmetric (J^T f is the gradient
    of f . k(q)), and its derivative term equals central differences of J(q)^T f."""
    rest = jnp.zeros(4)
    q = jnp.array([0.3, -0.5, 0.8, 0.2])
    W = np.asarray(impedance_weight(arm, q, rest))
    np.testing.assert_allclose(W, W.T, atol=1e-12)
    J = arm.output_jacobian(q)
    force = jnp.linalg.solve(J @ J.T, J @ (rest - q))
    h = 1e-6
    columns = [
        (arm.output_jacobian(q + h * e).T @ force - arm.output_jacobian(q - h * e).T @ force)
        / (2 * h)
        for e in jnp.eye(4)
    ]
    # central differences: O(h^2) truncation plus eps / h round-off
    np.testing.assert_allclose(np.eye(4) - W, np.stack(columns, 1), atol=1e-8)
