"""The six-muscle arm (reachkit.plants.muscle): the skeleton against `Chain`'s
rigid-body algorithms, the muscle geometry's identities (v = dl/dt, muscle power =
joint power, energy balance), shared/reference/muscle_arm.md's figures, and finite
values and gradients over the operating range."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.plants import get, planar_chain
from reachkit.plants.muscle import (
    START_POSTURE,
    MuscleArmParameters,
    force_velocity,
    muscle_arm,
    tension,
)

EPS = float(np.finfo(float).eps)
ARM = get("muscle_arm")


def random_states(n: int, seed: int = 0) -> np.ndarray:
    """States over the operating range: q in [0, pi]^2, q' in [-8, 8] rad/s, a in [0, 1]
    with a tenth of the activations exactly 0 and a tenth of the rows at rest (v = 0)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, np.pi, (n, 2))
    qd = rng.uniform(-8, 8, (n, 2)) * (rng.random((n, 1)) > 0.1)
    a = rng.uniform(0, 1, (n, 6)) * (rng.random((n, 6)) > 0.1)
    return np.concatenate([q, qd, a], axis=1)


def test_skeleton_is_the_rigid_body_chains():
    """M(q) and C(q, q') of the closed form equal `Chain`'s CRBA and RNEA for the same
    two links (link i's inertia about its joint I_i: I_i - m_i s_i^2 about its centre
    of mass), to round-off of terms of size a1 ~ 0.16 kg m^2 (times q'^2 for C)."""
    p = MuscleArmParameters()
    m1, s1 = 1.4, 0.11
    chain = planar_chain(
        [float(p.l1), float(p.l2)],
        [m1, float(p.m2)],
        [s1, float(p.s2)],
        [float(p.i1) - m1 * s1**2, float(p.i2 - p.m2 * p.s2**2)],
    )
    states = random_states(64)
    q, qd = jnp.asarray(states[:, :2]), jnp.asarray(states[:, 2:4])
    mass = jax.vmap(ARM.mass_matrix)(q)
    np.testing.assert_allclose(mass, jax.vmap(chain.mass_matrix)(q), rtol=0, atol=64 * EPS)
    scale = 64 * EPS * (1 + np.max(np.asarray(qd) ** 2))
    coriolis = jax.vmap(ARM.coriolis)(q, qd)
    np.testing.assert_allclose(coriolis, jax.vmap(chain.bias)(q, qd), rtol=0, atol=scale)


def test_velocities_are_the_time_derivatives_of_the_lengths():
    """v_i = dl_i/dt along q' (forward-mode autodiff of `muscle_lengths`), to round-off."""
    states = jnp.asarray(random_states(256, seed=1))
    q, qd = states[:, :2], states[:, 2:4]
    _, rate = jax.vmap(lambda q, qd: jax.jvp(ARM.muscle_lengths, (q,), (qd,)))(q, qd)
    velocities = jax.vmap(ARM.muscle_velocities)(q, qd)
    # Both sum k (a_j + b_j cos(c q_j)) q_j' over the joints; the derivative's (b / c) c
    # and the cosines differ by a few roundings of each term: 8 eps per term's size.
    p = ARM.params
    arms = np.stack([np.abs(p.shoulder_arms[:, :2]).sum(1), np.abs(p.elbow_arms[:, :2]).sum(1)])
    size = np.abs(np.asarray(p.length_gains)) * (np.abs(np.asarray(qd)) @ arms)
    assert np.all(np.abs(np.asarray(velocities - rate)) <= 8 * EPS * size)


def test_muscle_power_is_joint_power_and_energy_balances():
    """tau . q' = -sum_i F_i v_i L0_i (the muscles' power: tension times shortening
    speed), and d/dt (q'^T M q' / 2) = tau . q' - q'^T B q' along the dynamics (C's
    power vanishes): with B = 0 and no activation, kinetic energy is conserved."""
    states = jnp.asarray(random_states(256, seed=2))
    p = ARM.params

    def powers(x):
        torque = ARM.joint_torques(x)
        forces = ARM.muscle_forces(x)
        speeds = ARM.muscle_velocities(x[:2], x[2:4]) * p.optimal_lengths
        return torque @ x[2:4], -forces @ speeds

    joint, muscle = jax.vmap(powers)(states)
    # Equal in exact arithmetic (k_i L0_i = -1); each side sums 6 products F_i Marm_i q'
    # (12 terms), each rounded a few times: 16 eps times the sum of their sizes.
    forces = np.abs(np.asarray(jax.vmap(ARM.muscle_forces)(states)))
    arms = np.abs(np.asarray(jax.vmap(ARM.moment_arms)(states[:, :2])))
    size = np.einsum("bi,bij,bj->b", forces, arms, np.abs(np.asarray(states[:, 2:4])))
    assert np.all(np.abs(np.asarray(joint - muscle)) <= 16 * EPS * size)

    def balance(plant, x):
        rate = plant.dynamics(x, jnp.zeros(6))
        _, energy_rate = jax.jvp(plant.kinetic_energy, (x,), (rate,))
        q, qd = x[:2], x[2:4]
        torque, coriolis = plant.joint_torques(x), plant.coriolis(q, qd)
        damping = plant.params.viscosity @ qd
        # The terms whose rounding the 2 x 2 solve amplifies by cond(M).
        size = jnp.abs(qd) @ (jnp.abs(torque) + jnp.abs(coriolis) + jnp.abs(damping))
        m = plant.mass_matrix(q)
        condition = jnp.linalg.cond(m)
        return energy_rate, torque @ qd - qd @ damping, condition * size

    # d/dt KE = q' . M q'' + q' . M' q' / 2 with q'' from M's explicit inverse: exact
    # balance up to the solve's relative error, c eps cond(M), on each term, c = 16.
    got, expected, size = jax.vmap(lambda x: balance(ARM, x))(states)
    assert np.all(np.abs(np.asarray(got - expected)) <= 16 * EPS * np.asarray(size))
    free = muscle_arm(viscosity=np.zeros((2, 2)))
    resting = states.at[:, 4:].set(0.0)
    got, _, size = jax.vmap(lambda x: balance(free, x))(resting)
    assert np.all(np.abs(np.asarray(got)) <= 16 * EPS * np.asarray(size))


def test_the_reference_files_figures():
    """shared/reference/muscle_arm.md, each to half a unit of its last printed digit."""
    lengths = [tension(1.0, length, 0.0) for length in (0.6, 0.8, 1.0, 1.2)]
    np.testing.assert_allclose(lengths, [0.003, 0.134, 0.505, 0.622], atol=5e-4)
    start = jnp.asarray(START_POSTURE)
    np.testing.assert_allclose(
        ARM.muscle_lengths(start), [0.859, 1.025, 1.093, 0.800, 0.930, 0.969], atol=5e-4
    )
    np.testing.assert_allclose(
        ARM.muscle_lengths(jnp.zeros(2)), [1.1, 0.8, 1.2, 0.7, 1.1, 0.85], atol=5e-3
    )
    np.testing.assert_allclose(
        ARM.muscle_lengths(jnp.full(2, np.pi)), [0.6, 1.25, 0.7, 1.1, 0.6, 1.2], atol=5e-3
    )
    state = ARM.start_state()
    flexors = state.at[4:].set(jnp.array([1.0, 0, 1, 0, 1, 0]))
    extensors = state.at[4:].set(jnp.array([0.0, 1, 0, 1, 0, 1]))
    np.testing.assert_allclose(ARM.joint_torques(flexors), [18.7, 7.9], atol=0.05)
    np.testing.assert_allclose(ARM.joint_torques(extensors), [-7.7, -7.7], atol=0.05)


def test_no_activation_is_force_free():
    """a = 0 and u = 0: no muscle force (F_P acts inside A), so at rest x' = 0."""
    state = ARM.start_state()
    np.testing.assert_array_equal(ARM.dynamics(state, jnp.zeros(6)), np.zeros(10))


def test_force_velocity_is_continuous_with_finite_gradients_on_both_sides():
    velocities = jnp.array([-3.0, -0.62, -1e-9, 0.0, 1e-9, 2.0])
    values = jax.vmap(force_velocity, (None, 0))(1.0, velocities)
    np.testing.assert_allclose(values[2:5], 1.0, atol=1e-8)
    grads = jax.vmap(jax.grad(force_velocity, argnums=(0, 1)), (None, 0))(1.0, velocities)
    assert all(np.all(np.isfinite(g)) for g in grads)


def test_finite_values_and_gradients_over_the_operating_range():
    """10^5 states (a = 0 and v = 0 included): finite x' and finite derivatives in x, u;
    on a subset away from the kinks (v = 0, a = 0) the Jacobian equals central finite
    differences to their truncation and rounding error (h = 1e-6, relative 1e-5)."""
    states = jnp.asarray(random_states(100_000, seed=3))
    controls = jnp.asarray(np.random.default_rng(4).uniform(0, 1, (100_000, 6)))
    dynamics = jax.jit(jax.vmap(ARM.dynamics))
    assert np.all(np.isfinite(dynamics(states, controls)))
    # The gradient of sum_k x'_k: a NaN or an infinity in any Jacobian entry shows in it.
    total = jax.jit(jax.vmap(jax.grad(lambda x, u: jnp.sum(ARM.dynamics(x, u)), (0, 1))))
    grad_x, grad_u = total(states, controls)
    assert np.all(np.isfinite(grad_x)) and np.all(np.isfinite(grad_u))
    rng = np.random.default_rng(5)
    interior = np.asarray(random_states(32, seed=6))
    interior[:, 2:4] = rng.uniform(0.5, 4, (32, 2)) * rng.choice([-1, 1], (32, 2))
    interior[:, 4:] = rng.uniform(0.05, 1, (32, 6))
    x = jnp.asarray(interior)
    u = jnp.asarray(rng.uniform(0, 1, (32, 6)))
    analytic = jax.jit(jax.vmap(jax.jacfwd(ARM.dynamics)))(x, u)
    h = 1e-6
    steps = h * jnp.eye(10)  # (10, 10): one perturbation per state
    shifted = jax.jit(jax.vmap(jax.vmap(ARM.dynamics, (0, None)), (0, 0)))
    plus, minus = shifted(x[:, None] + steps, u), shifted(x[:, None] - steps, u)
    numeric = jnp.swapaxes((plus - minus) / (2 * h), -1, -2)
    scale = np.abs(np.asarray(analytic)).max()
    np.testing.assert_allclose(analytic, numeric, rtol=0, atol=1e-5 * scale)


def test_activation_options():
    """li_todorov with t_act = t_deact = tau is the seed's filter (to the rounding of
    its two forms); with its own
    constants it activates faster than it deactivates; it has no control-affine form."""
    same = muscle_arm("li_todorov", tau_activation=0.05, tau_deactivation=0.05)
    states = jnp.asarray(random_states(16, seed=7))
    u = jnp.asarray(np.random.default_rng(8).uniform(0, 1, (16, 6)))
    # (u - a) / tau against -a / tau + u / tau: two roundings of terms <= 1 / tau.
    np.testing.assert_allclose(
        jax.vmap(same.dynamics)(states, u),
        jax.vmap(ARM.dynamics)(states, u),
        rtol=0,
        atol=4 * EPS / 0.05,
    )
    dependent = muscle_arm("li_todorov")
    rest = ARM.start_state()
    rising = dependent.dynamics(rest, jnp.ones(6))[4:]
    np.testing.assert_allclose(rising, 1.0 / 0.05)  # u = 1 > a = 0: t = t_act
    falling = dependent.dynamics(rest.at[4:].set(1.0), jnp.zeros(6))[4:]
    np.testing.assert_allclose(falling, -1.0 / 0.066)
    assert ARM.control_affine and not dependent.control_affine
    with pytest.raises(TypeError, match="control-affine"):
        dependent.drift(rest)
    with pytest.raises(ValueError, match="activation"):
        muscle_arm("fast")


def test_registered_with_unit_control_bounds():
    assert ARM.nx == 10 and ARM.nu == 6 and ARM.ny == 2 and ARM.n_position == 2
    np.testing.assert_array_equal(ARM.u_min, np.zeros(6))
    np.testing.assert_array_equal(ARM.u_max, np.ones(6))
    np.testing.assert_allclose(
        ARM.output(ARM.start_state()),
        [0.3 / np.sqrt(2) - 0.33 / np.sqrt(2), 0.3 / np.sqrt(2) + 0.33 / np.sqrt(2)],
    )


def test_hand_state_is_the_closed_form_hand_position_and_velocity():
    """[p; p'] with p' = J(q) q', J the closed-form Jacobian of the two links."""
    rng = np.random.default_rng(4)
    l1, l2 = float(ARM.params.l1), float(ARM.params.l2)
    for _ in range(5):
        x = np.concatenate([rng.uniform(0, np.pi, 2), rng.normal(size=2), rng.uniform(0, 1, 6)])
        q1, q12 = x[0], x[0] + x[1]
        J = np.array(
            [
                [-l1 * np.sin(q1) - l2 * np.sin(q12), -l2 * np.sin(q12)],
                [l1 * np.cos(q1) + l2 * np.cos(q12), l2 * np.cos(q12)],
            ]
        )
        expected = np.concatenate([np.asarray(ARM.output(jnp.asarray(x))), J @ x[2:4]])
        np.testing.assert_allclose(ARM.hand_state(jnp.asarray(x)), expected, rtol=0, atol=1e-14)
