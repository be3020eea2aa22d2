"""Rollouts: integrator accuracy and order, control noise, force pulses, batches, errors."""

import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import expm

import reachkit  # noqa: F401  (enables float64)
from reachkit.control import ConstantControl, JointPD
from reachkit.plants import KinematicPlant, LinearPlant, get
from reachkit.sim import (
    ForcePulse,
    Trajectory,
    plant_step,
    rk4_step,
    simulate,
    simulate_batch,
    stack_tasks,
)
from reachkit.task import Task


def constant(u):
    return ConstantControl(jnp.atleast_1d(jnp.asarray(u, jnp.float64)))


def ignored(plant):
    """A task of the plant's output dimension, for open-loop rollouts that ignore it."""
    return Task.reach(np.zeros(plant.ny), 1.0)


# A damped oscillator qdd = -4 q - 0.4 qd + u, x = [q, qd].
A_OSC = np.array([[0.0, 1.0], [-4.0, -0.4]])
B_OSC = np.array([[0.0], [1.0]])
OSCILLATOR = LinearPlant(A_OSC, B_OSC, n_position=1)
X0 = np.array([1.0, -0.5])
HORIZON = 2.0  # s
# One compiled rollout per integrator: every rollout of a 2-state linear plant below uses
# this step and length (JAX compiles once per step length and count).
DT, STEPS = 0.005, 400


def exact_zoh(A, B, x0, u, times):
    """exp(A t) x0 + int_0^t exp(A s) ds B u, from the augmented matrix [[A, B u], [0, 0]]."""
    A, bu = np.asarray(A), np.asarray(B) @ np.atleast_1d(u)
    n = A.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n], augmented[:n, n] = A, bu
    start = np.append(x0, 1.0)
    return np.stack([(expm(augmented * t) @ start)[:n] for t in times])


def rollout_error(integrator, dt, u):
    """Max state error over [0, HORIZON] of a rollout with step `dt`, against expm.

    A step h on x' = A x + B u is the same map as a step DT on the time-scaled system
    x' = c (A x + B u), c = h / DT (each integrator uses dt only as dt * f). So every step
    length runs through the one compiled rollout of (DT, STEPS); the rollout is
    compared up to the index of the horizon, HORIZON / h.
    """
    c = dt / DT
    plant = LinearPlant(c * A_OSC, c * B_OSC, n_position=1)
    traj = simulate(plant, constant(u), X0, ignored(plant), DT, STEPS, integrator=integrator)
    k = round(HORIZON / dt)
    times = dt * np.arange(k + 1)
    exact = exact_zoh(A_OSC, B_OSC, X0, u, times)
    return np.abs(np.asarray(traj.states[: k + 1]) - exact).max()


# ---------------------------------------------------------------- accuracy and order

DTS = (0.04, 0.02, 0.01, 0.005)


@pytest.mark.parametrize("u", [0.0, 1.5], ids=["zero-input", "constant-input"])
@pytest.mark.parametrize("integrator, order", [("euler", 1), ("semi_implicit", 1), ("rk4", 4)])
def test_global_error_converges_with_the_integrators_order(integrator, order, u):
    errors = [rollout_error(integrator, dt, u) for dt in DTS]
    slope = np.polyfit(np.log(DTS), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.3, f"{integrator}: errors {errors}, fitted order {slope:.2f}"


def test_rk4_matches_the_matrix_exponential_closely():
    for u in (0.0, 1.5):
        traj = simulate(OSCILLATOR, constant(u), X0, ignored(OSCILLATOR), DT, STEPS)
        exact = exact_zoh(A_OSC, B_OSC, X0, u, np.asarray(traj.times))
        np.testing.assert_allclose(traj.states, exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.times, DT * np.arange(STEPS + 1), rtol=1e-15)


def test_zero_input_rollout_of_a_random_stable_system_matches_expm():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4))
    A = a - (np.abs(np.linalg.eigvals(a)).max() + 0.5) * np.eye(4)  # stable
    plant = LinearPlant(A, np.zeros((4, 1)), n_position=2)
    x0 = rng.normal(size=4)
    traj = simulate(plant, constant(0.0), x0, ignored(plant), DT, STEPS)
    exact = np.stack([expm(A * t) @ x0 for t in np.asarray(traj.times)])
    np.testing.assert_allclose(traj.states, exact, rtol=0, atol=1e-9)


# ---------------------------------------------------------------- energy behaviour

OMEGA = 2 * np.pi * 10  # rad/s: 10 periods per second, 20 periods in the rollout
HARMONIC = LinearPlant([[0.0, 1.0], [-(OMEGA**2), 0.0]], [[0.0], [1.0]], n_position=1)


def energy(states):
    q, v = np.asarray(states).T
    return 0.5 * (v**2 + OMEGA**2 * q**2)


def harmonic_rollout(integrator):
    return simulate(
        HARMONIC, constant(0.0), [1.0, 0.0], ignored(HARMONIC), DT, STEPS, integrator=integrator
    )


def test_semi_implicit_euler_keeps_the_energy_bounded_without_drift():
    traj = harmonic_rollout("semi_implicit")
    e = energy(traj.states)
    assert np.abs(e / e[0] - 1).max() < OMEGA * DT  # an O(omega dt) oscillation
    period = round(2 * np.pi / OMEGA / DT)
    assert abs(e[:period].mean() - e[-period:].mean()) < 1e-3 * e[0]  # no secular drift
    # Symplectic Euler (velocity first) conserves a modified energy exactly.
    q, v = np.asarray(traj.states).T
    modified = e - 0.5 * DT * OMEGA**2 * q * v
    np.testing.assert_allclose(modified, modified[0], rtol=1e-10)


def test_explicit_euler_grows_the_energy_by_one_plus_omega_dt_squared_per_step():
    e = energy(harmonic_rollout("euler").states)
    growth = (1 + (OMEGA * DT) ** 2) ** np.arange(STEPS + 1)
    np.testing.assert_allclose(e / e[0], growth, rtol=1e-9)
    assert e[-1] > 1e6 * e[0]


# ---------------------------------------------------------------- control noise

U = np.array([1.0, -2.0, 0.5])
INTEGRATOR3 = LinearPlant(np.zeros((3, 3)), np.eye(3))  # x' = u
NOISE_STEPS, SIGMA = 4000, 0.2  # one compiled noisy rollout, reused by every noise test


def open_loop(plant, steps, *, dt=0.01, **options):
    """`steps` steps of the constant control U on a plant x' = u (3 states) from 0."""
    return simulate(plant, constant(U), np.zeros(3), ignored(plant), dt, steps, **options)


def step_noise(key, steps):
    """The simulator's noise samples: eps_k = normal(fold_in(key, k)), (steps, 3)."""
    return np.stack([jax.random.normal(jax.random.fold_in(key, k), (3,)) for k in range(steps)])


def noisy(key, noise=SIGMA):
    return open_loop(INTEGRATOR3, NOISE_STEPS, noise=noise, key=key)


def test_control_noise_is_multiplicative_with_the_given_standard_deviation():
    controls = np.asarray(noisy(jax.random.key(1)).controls)
    assert controls.shape == (NOISE_STEPS, 3)
    n = NOISE_STEPS
    mean_tolerance = 5 * SIGMA * np.abs(U) / np.sqrt(n)
    std_tolerance = 5 * SIGMA * np.abs(U) / np.sqrt(2 * n)
    assert np.all(np.abs(controls.mean(0) - U) < mean_tolerance), controls.mean(0)
    assert np.all(np.abs(controls.std(0, ddof=1) - SIGMA * np.abs(U)) < std_tolerance)
    # Independent across components and steps.
    eps = (controls / U - 1) / SIGMA
    correlation = np.corrcoef(eps.T)
    assert np.abs(correlation[np.triu_indices(3, 1)]).max() < 5 / np.sqrt(n)
    lag = np.mean(eps[1:] * eps[:-1], axis=0)
    assert np.abs(lag).max() < 5 / np.sqrt(n)


def test_control_noise_is_reproducible_from_its_key():
    a = np.asarray(noisy(jax.random.key(7)).controls)
    b = np.asarray(noisy(jax.random.key(7)).controls)
    c = np.asarray(noisy(jax.random.key(8)).controls)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.01


def test_zero_noise_applies_the_control_exactly():
    traj = open_loop(INTEGRATOR3, NOISE_STEPS)
    np.testing.assert_array_equal(traj.controls, np.tile(U, (NOISE_STEPS, 1)))
    # A key with zero noise changes nothing.
    keyed = noisy(jax.random.key(3), noise=0.0)
    np.testing.assert_array_equal(keyed.states, traj.states)


def test_the_noisy_control_is_the_one_integrated():
    traj = noisy(jax.random.key(2))
    # x' = u held over each step: x_k = dt * cumsum(u).
    expected = 0.01 * np.cumsum(np.asarray(traj.controls), axis=0)
    np.testing.assert_allclose(traj.states[1:], expected, rtol=1e-12, atol=1e-12)


def test_noise_needs_a_key_and_a_non_negative_level():
    with pytest.raises(ValueError, match="control noise needs a PRNG key"):
        simulate(INTEGRATOR3, constant(U), np.zeros(3), ignored(INTEGRATOR3), 0.01, 5, noise=0.1)
    with pytest.raises(ValueError, match="noise must be a non-negative"):
        simulate(
            INTEGRATOR3,
            constant(U),
            np.zeros(3),
            ignored(INTEGRATOR3),
            0.01,
            5,
            noise=-0.1,
            key=jax.random.key(0),
        )
    with pytest.raises(ValueError, match="noise must be a non-negative"):
        simulate(INTEGRATOR3, constant(U), np.zeros(3), ignored(INTEGRATOR3), 0.01, 5, noise=np.nan)


@pytest.mark.parametrize("run", [simulate, simulate_batch], ids=["simulate", "simulate_batch"])
@pytest.mark.parametrize("noise", [0.1, jnp.asarray(0.1)], ids=["float", "jax-scalar"])
def test_noise_without_a_key_is_an_error_on_both_paths(run, noise):
    x0 = np.zeros(3) if run is simulate else np.zeros((2, 3))
    with pytest.raises(ValueError, match="control noise needs a PRNG key"):
        run(INTEGRATOR3, constant(U), x0, ignored(INTEGRATOR3), 0.01, 5, noise=noise)


@pytest.mark.parametrize(
    "key, match",
    [
        (np.zeros(2, np.uint32), "key must be one PRNG key"),
        (jax.random.split(jax.random.key(0), 2), "key must be one PRNG key"),
        (0, "key must be one PRNG key"),
    ],
    ids=["raw-uint32", "two-keys", "int"],
)
def test_key_must_be_one_typed_prng_key(key, match):
    with pytest.raises(TypeError, match=match):
        open_loop(INTEGRATOR3, 5, key=key)


# ---------------------------------------------------------------- traced dt and noise

TRACED_STEPS = 7  # used by no other rollout of this module: its first call must compile


def compilations(caplog, name, run):
    """How many times `run()` compiles the jitted function `name` (JAX's compile log)."""
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="jax"), jax.log_compiles():
        run()
    return sum("Compiling" in r.getMessage() and name in r.getMessage() for r in caplog.records)


def test_new_dt_and_noise_do_not_recompile(caplog):
    """dt and noise are traced (floats and JAX scalars alike): three rollouts with
    different values compile once, and each uses its own dt and noise: x' = u held
    over each step gives x_k = dt cumsum(u), u = U (1 + noise eps_k)."""
    key = jax.random.key(4)
    runs = [(0.01, 0.1), (0.02, 0.3), (jnp.asarray(0.005), jnp.asarray(0.0))]
    trajectories = []

    def run():
        for dt, noise in runs:
            trajectories.append(open_loop(INTEGRATOR3, TRACED_STEPS, dt=dt, noise=noise, key=key))

    assert compilations(caplog, "_rollout_trajectory", run) == 1
    eps = step_noise(key, TRACED_STEPS)
    for (dt, noise), traj in zip(runs, trajectories, strict=True):
        controls = U * (1 + float(noise) * eps)
        # eps to round-off: the sampler runs in another XLA fusion here.
        np.testing.assert_allclose(traj.controls, controls, rtol=0, atol=1e-14)
        np.testing.assert_allclose(traj.times, float(dt) * np.arange(8), rtol=1e-15)
        expected = float(dt) * np.cumsum(controls, axis=0)
        np.testing.assert_allclose(traj.states[1:], expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(trajectories[2].controls, np.tile(U, (7, 1)))


def test_new_dt_does_not_recompile_a_batch(caplog):
    x0 = np.zeros((2, 3))
    finals = []

    def run():
        for dt in (0.01, jnp.asarray(0.03)):
            traj = simulate_batch(
                INTEGRATOR3, constant(U), x0, ignored(INTEGRATOR3), dt, TRACED_STEPS
            )
            finals.append(traj.states[:, -1])

    assert compilations(caplog, "_batch_rollout", run) == 1
    for dt, final in zip((0.01, 0.03), finals, strict=True):
        np.testing.assert_allclose(final, np.tile(TRACED_STEPS * dt * U, (2, 1)), rtol=1e-13)


def test_rk4_step_is_the_same_whether_dt_is_traced_or_not():
    """The RK4 weights dt / 6 are a true division in both cases (bit for bit)."""
    A = jnp.asarray(A_OSC)

    def f(x, t):
        return A @ x + jnp.sin(t)

    x = jnp.asarray(X0)
    for dt in (0.0123, 0.007, 0.1):
        static = jax.jit(lambda x, dt=dt: rk4_step(f, x, 0.3, dt))(x)
        traced = jax.jit(lambda x, dt: rk4_step(f, x, 0.3, dt))(x, jnp.asarray(dt))
        np.testing.assert_array_equal(static, traced)


@pytest.mark.parametrize("integrator", ["euler", "semi_implicit", "rk4"])
def test_plant_step_is_the_step_simulate_takes(integrator):
    """Open loop, noise-free and unbounded, each step of `simulate` is `plant_step`."""
    u = jnp.array([0.7])
    trajectory = simulate(
        OSCILLATOR, constant(u), X0, ignored(OSCILLATOR), DT, 3, integrator=integrator
    )
    step = jax.jit(lambda x: plant_step(OSCILLATOR, x, u, DT, integrator))
    x = jnp.asarray(X0)
    for k in range(3):
        x = step(x)
        np.testing.assert_array_equal(x, trajectory.states[k + 1])
    with pytest.raises(ValueError, match="integrator must be one of"):
        plant_step(OSCILLATOR, x, u, DT, "midpoint")


# ---------------------------------------------------------------- control bounds

U_MIN, U_MAX = -1.0, np.array([0.5, 2.0, 2.0])
BOUNDED3 = LinearPlant(np.zeros((3, 3)), np.eye(3), u_min=U_MIN, u_max=U_MAX)  # x' = u


def test_saturated_constant_input_on_an_integrator():
    """u = U = [1, -2, 0.5] on x' = clip(u), bounds [-1, 0.5|2|2]: the applied control
    is [0.5, -1, 0.5] and x(t) = t [0.5, -1, 0.5] (every integrator is exact for a
    constant rate: round-off only)."""
    applied = np.array([0.5, -1.0, 0.5])
    traj = open_loop(BOUNDED3, TRACED_STEPS)
    np.testing.assert_array_equal(traj.controls, np.tile(applied, (TRACED_STEPS, 1)))
    np.testing.assert_allclose(traj.states, np.outer(traj.times, applied), rtol=1e-13, atol=0)


def test_saturated_double_integrator_matches_the_parabola():
    """q'' = clip(3) = 1 from (q0, v0): q = q0 + v0 t + t^2 / 2, v = v0 + t. RK4 is exact
    for this quadratic (round-off only)."""
    plant = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], n_position=1, u_max=1.0)
    traj = simulate(plant, constant(3.0), X0, ignored(plant), DT, STEPS)
    t = np.asarray(traj.times)
    exact = np.stack([X0[0] + X0[1] * t + 0.5 * t**2, X0[1] + t], axis=-1)
    np.testing.assert_allclose(traj.states, exact, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.controls, np.ones((STEPS, 1)))


def test_noise_comes_before_the_clip():
    """The recorded control is clip(U (1 + noise eps_k)) with eps_k from fold_in(key, k):
    large noise pushes some samples past the bounds, and they are clipped."""
    key, sigma = jax.random.key(9), 2.0
    traj = open_loop(BOUNDED3, TRACED_STEPS, noise=sigma, key=key)
    eps = step_noise(key, TRACED_STEPS)
    noisy = U * (1 + sigma * eps)
    # eps to round-off: the sampler runs in another XLA fusion here (|U sigma eps| < 20).
    np.testing.assert_allclose(traj.controls, np.clip(noisy, U_MIN, U_MAX), rtol=0, atol=1e-14)
    assert np.any(noisy > U_MAX) and np.any(noisy < U_MIN)
    np.testing.assert_allclose(
        traj.states[1:], 0.01 * np.cumsum(traj.controls, axis=0), rtol=1e-13, atol=1e-15
    )


def test_a_batch_clips_every_rollout():
    traj = simulate_batch(
        BOUNDED3, constant(U), np.zeros((2, 3)), ignored(BOUNDED3), 0.01, TRACED_STEPS
    )
    np.testing.assert_array_equal(traj.controls, np.tile([0.5, -1.0, 0.5], (2, TRACED_STEPS, 1)))


# ---------------------------------------------------------------- force pulses

ARM = get("nori_frezza_arm")  # horizontal plane: no gravity
ARM_X0 = np.array([0.3, 1.2, 0.0, 0.0])
FORCE = np.array([5.0, -3.0])  # N
ARM_TASK = Task.reach([0.3, 0.3], 1.0)
PULSE_DT, PULSE_STEPS = 0.01, 30


def arm_mass_matrix(q):
    """M(q) of the 2-link arm from Nori-Frezza Table 1 (textbook closed form)."""
    m1, c1, i1, l1 = 1.93, 0.165, 0.0141, 0.33
    m2, c2, i2 = 1.52, 0.19, 0.0188
    cos2 = np.cos(q[1])
    m11 = i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * cos2)
    m12 = i2 + m2 * (c2**2 + l1 * c2 * cos2)
    m22 = i2 + m2 * c2**2
    return np.array([[m11, m12], [m12, m22]])


def arm_jacobian(q):
    l1, l2 = 0.33, 0.34
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q.sum()), np.cos(q.sum())
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


def arm_hand(q):
    l1, l2 = 0.33, 0.34
    return np.array(
        [l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])]
    )


def hand_acceleration_from_rest(q, force):
    jac = arm_jacobian(q)
    return jac @ np.linalg.solve(arm_mass_matrix(q), jac.T @ force)


def pulse_rollout(integrator, start, duration=5 * PULSE_DT):
    # Array start and duration: traced, so every pulse shares one compiled rollout.
    pulse = ForcePulse(jnp.asarray(FORCE), jnp.asarray(start), jnp.asarray(duration))
    return simulate(
        ARM,
        constant(np.zeros(2)),
        ARM_X0,
        ARM_TASK,
        PULSE_DT,
        PULSE_STEPS,
        integrator=integrator,
        force_pulse=pulse,
    )


def test_state_is_untouched_before_the_pulse():
    start = 0.1
    traj = pulse_rollout("euler", start)
    k = round(start / PULSE_DT)
    np.testing.assert_array_equal(traj.states[: k + 1], np.tile(ARM_X0, (k + 1, 1)))
    assert np.abs(traj.states[k + 1] - ARM_X0).max() > 1e-4


def test_rk4_state_is_untouched_before_the_pulse():
    start = 0.1
    traj = pulse_rollout("rk4", start)
    k = round(start / PULSE_DT)
    np.testing.assert_array_equal(traj.states[: k + 1], np.tile(ARM_X0, (k + 1, 1)))


def test_hand_acceleration_at_the_pulse_start_is_j_minv_jt_f():
    expected = hand_acceleration_from_rest(ARM_X0[:2], FORCE)
    # Explicit Euler from rest: q unchanged and qd_1 = dt M^-1 J^T F exactly.
    x1 = np.asarray(pulse_rollout("euler", 0.0).states[1])
    np.testing.assert_array_equal(x1[:2], ARM_X0[:2])
    np.testing.assert_allclose(arm_jacobian(x1[:2]) @ x1[2:] / PULSE_DT, expected, rtol=1e-10)
    # RK4: the first step's finite difference of the hand position,
    # 2 (y1 - y0) / dt^2 = a + O(dt^2) (the hand's jerk vanishes at rest).
    y = np.asarray(pulse_rollout("rk4", 0.0).outputs)
    finite_difference = 2 * (y[1] - y[0]) / PULSE_DT**2
    np.testing.assert_allclose(finite_difference, expected, atol=2e-3 * np.abs(expected).max())
    # And the library's own force term agrees with the closed form.
    effect = ARM.external_force_effect(jnp.asarray(ARM_X0), jnp.asarray(FORCE))
    np.testing.assert_allclose(arm_jacobian(ARM_X0[:2]) @ effect[2:], expected, rtol=1e-12)


def test_pulse_acts_only_during_its_window():
    pulse = ForcePulse(jnp.asarray(FORCE), 0.1, 0.05)
    np.testing.assert_array_equal(pulse.at(0.0999), [0.0, 0.0])
    np.testing.assert_array_equal(pulse.at(0.1), FORCE)
    np.testing.assert_array_equal(pulse.at(0.149), FORCE)
    np.testing.assert_array_equal(pulse.at(0.1501), [0.0, 0.0])
    # Euler: the momentum change equals the impulse, M(q) qd = J^T F * duration, to O(dt).
    traj = pulse_rollout("euler", 0.1)
    x = np.asarray(traj.states)
    k_end = round(0.15 / PULSE_DT)
    momentum = arm_mass_matrix(x[k_end, :2]) @ x[k_end, 2:]
    impulse = arm_jacobian(ARM_X0[:2]).T @ FORCE * 0.05
    np.testing.assert_allclose(momentum, impulse, rtol=0.05)
    # After the pulse, with zero torque and no gravity, the arm coasts.
    assert np.abs(x[k_end:, 2:]).min(axis=0).max() > 0.1


def test_force_pulse_on_a_linear_plant_is_a_type_error():
    pulse = ForcePulse(jnp.zeros(2), 0.0, 0.1)
    with pytest.raises(TypeError, match="no end effector"):
        simulate(OSCILLATOR, constant(0.0), X0, ignored(OSCILLATOR), DT, STEPS, force_pulse=pulse)


def test_force_pulse_errors():
    with pytest.raises(ValueError, match="pulse duration must be positive"):
        ForcePulse(jnp.asarray(FORCE), 0.0, 0.0)
    with pytest.raises(ValueError, match=r"force_pulse.force must have shape \(2\)"):
        simulate(
            ARM,
            constant(np.zeros(2)),
            ARM_X0,
            ARM_TASK,
            0.01,
            5,
            force_pulse=ForcePulse(jnp.zeros(3), 0.0, 0.1),
        )


# ---------------------------------------------------------------- batches

BATCH_X0 = np.array([[0.3, 1.2, 0.0, 0.0], [0.1, 1.5, 0.2, -0.1], [-0.2, 0.9, 0.0, 0.3]])
PD = JointPD(ARM, kp=50.0, kd=5.0)
# Explicit Euler: the batch tests compare rollouts with each other, not with the exact
# solution, and its rollout compiles faster than rk4's.
BATCH_STEPS, BATCH_DT = 60, 0.005
OPTIONS = {"noise": 0.1, "integrator": "euler"}
JOINT_TASK = Task.reach([0.5, 1.0], 0.5, space="joint")


def batch(x0, task, key):
    return simulate_batch(ARM, PD, x0, task, BATCH_DT, BATCH_STEPS, **OPTIONS, key=key)


def single(x0, task, key):
    return simulate(ARM, PD, x0, task, BATCH_DT, BATCH_STEPS, **OPTIONS, key=key)


@pytest.mark.slow
def test_batch_equals_a_loop_of_simulate_with_split_keys():
    key = jax.random.key(11)
    out = batch(BATCH_X0, JOINT_TASK, key)
    keys = jax.random.split(key, len(BATCH_X0))
    for i, x0 in enumerate(BATCH_X0):
        one = single(x0, JOINT_TASK, keys[i])
        for field in ("times", "states", "controls", "outputs", "targets", "finite"):
            np.testing.assert_allclose(
                getattr(out, field)[i],
                getattr(one, field),
                rtol=1e-12,
                atol=1e-14,
                err_msg=f"{field} of rollout {i}",
            )
    n, s = len(BATCH_X0), BATCH_STEPS
    assert isinstance(out, Trajectory)
    assert out.times.shape == (n, s + 1)
    assert out.states.shape == (n, s + 1, 4)
    assert out.controls.shape == (n, s, 2)
    assert out.outputs.shape == (n, s + 1, 2)
    assert out.targets.shape == (n, s + 1, 2)
    assert out.finite.shape == (n, s + 1)
    assert out.all_finite.shape == (n,) and bool(out.all_finite.all())
    # Different keys per rollout: the noise differs between rollouts from one state.
    same_start = batch(np.tile(BATCH_X0[0], (3, 1)), JOINT_TASK, key)
    assert np.abs(same_start.controls[0] - same_start.controls[1]).max() > 1e-3


def test_batch_with_a_stacked_task_per_rollout():
    targets = [[0.5, 1.0], [0.0, 1.2], [-0.3, 0.7]]
    tasks = stack_tasks([Task.reach(t, 0.5, space="joint") for t in targets])
    key = jax.random.key(5)
    out = simulate_batch(ARM, PD, BATCH_X0, tasks, BATCH_DT, BATCH_STEPS, **OPTIONS, key=key)
    keys = jax.random.split(key, len(BATCH_X0))
    for i, target in enumerate(targets):
        np.testing.assert_array_equal(out.targets[i], np.tile(target, (BATCH_STEPS + 1, 1)))
        one = single(BATCH_X0[i], Task.reach(target, 0.5, space="joint"), keys[i])
        np.testing.assert_allclose(out.states[i], one.states, rtol=1e-12, atol=1e-14)


def test_batch_reports_a_blow_up_from_its_first_non_finite_step():
    a, dt, steps = 1e150, 1.0, 6
    plant = LinearPlant([[a]], [[0.0]])
    x0 = np.array([[0.0], [1.0], [1e-200]])
    traj = simulate_batch(plant, constant(0.0), x0, ignored(plant), dt, steps, integrator="euler")
    # Reference: the same recursion in NumPy.
    expected = np.empty((3, steps + 1))
    expected[:, 0] = x0[:, 0]
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps):
            expected[:, k + 1] = expected[:, k] + dt * a * expected[:, k]
    finite = np.logical_and.accumulate(np.isfinite(expected), axis=1)
    assert finite[0].all() and not finite[1].all() and not finite[2].all()
    assert finite[1].argmin() < finite[2].argmin()  # the smaller start blows up later
    np.testing.assert_array_equal(traj.finite, finite)
    np.testing.assert_array_equal(traj.all_finite, [True, False, False])


def test_batch_rejects_non_finite_initial_state_in_the_first_row():
    x0 = BATCH_X0.copy()
    x0[0, 1] = np.nan
    with pytest.raises(ValueError, match="x0 must be finite"):
        batch(x0, JOINT_TASK, jax.random.key(0))


def test_batch_rejects_non_finite_initial_state_in_any_row():
    x0 = BATCH_X0.copy()
    x0[1, 1] = np.nan
    with pytest.raises(ValueError, match="x0 must be finite"):
        batch(x0, JOINT_TASK, jax.random.key(0))


def test_batch_errors():
    key = jax.random.key(0)
    with pytest.raises(ValueError, match=r"x0 must be a batch of states \(batch, nx\)"):
        batch(BATCH_X0[0], JOINT_TASK, key)
    with pytest.raises(ValueError, match="a batch of 2 tasks for 3 initial states"):
        batch(BATCH_X0, stack_tasks([JOINT_TASK, JOINT_TASK]), key)
    with pytest.raises(ValueError, match=r"x0 must have shape \(4\)"):
        batch(BATCH_X0[:, :3], JOINT_TASK, key)
    with pytest.raises(ValueError, match="control noise needs a PRNG key"):
        batch(BATCH_X0, JOINT_TASK, None)


# ---------------------------------------------------------------- argument errors


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"x0": np.zeros(3)}, r"x0 must have shape \(2\), got \(3,\)"),
        ({"x0": np.zeros((1, 2))}, r"x0 must have shape \(2\)"),
        ({"x0": np.array([np.nan, 0.0])}, "x0 must be finite"),
        ({"x0": np.array([np.inf, 0.0])}, "x0 must be finite"),
        ({"dt": 0.0}, "dt must be a positive number"),
        ({"dt": -0.01}, "dt must be a positive number"),
        ({"dt": "0.01"}, "dt must be a positive number"),
        ({"dt": np.inf}, "dt must be a positive number"),
        ({"dt": True}, "dt must be a positive number"),
        ({"dt": jnp.asarray(0.0)}, "dt must be a positive number"),
        ({"dt": jnp.asarray(-0.01)}, "dt must be a positive number"),
        ({"dt": jnp.asarray(np.nan)}, "dt must be a positive number"),
        ({"dt": jnp.array([0.01, 0.02])}, "dt must be a positive number"),
        ({"dt": np.complex128(0.01)}, "dt must be a positive number"),
        ({"noise": jnp.asarray(-0.1)}, "noise must be a non-negative"),
        ({"noise": jnp.asarray(np.inf)}, "noise must be a non-negative"),
        ({"noise": jnp.zeros(3)}, "noise must be a non-negative"),
        ({"noise": "0.1"}, "noise must be a non-negative"),
        ({"steps": 0}, "steps must be a positive integer"),
        ({"steps": -3}, "steps must be a positive integer"),
        ({"steps": 5.0}, "steps must be a positive integer"),
        ({"integrator": "rk45"}, "integrator must be one of"),
    ],
)
def test_simulate_validates_its_arguments(kwargs, match):
    args = {"x0": X0, "dt": 0.01, "steps": 5, "integrator": "rk4", "noise": 0.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate(
            OSCILLATOR,
            constant(0.0),
            args["x0"],
            ignored(OSCILLATOR),
            args["dt"],
            args["steps"],
            integrator=args["integrator"],
            noise=args["noise"],
            key=jax.random.key(0),
        )


def test_simulate_accepts_numpy_integer_steps():
    traj = simulate(OSCILLATOR, constant(0.0), X0, ignored(OSCILLATOR), DT, np.int64(STEPS))
    assert traj.states.shape == (STEPS + 1, 2)


def test_semi_implicit_needs_position_states():
    plant = KinematicPlant(ARM)
    with pytest.raises(ValueError, match="semi-implicit Euler needs position states"):
        simulate(
            plant, constant(np.zeros(2)), np.zeros(2), ARM_TASK, 0.01, 5, integrator="semi_implicit"
        )
    no_positions = LinearPlant(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="semi-implicit Euler needs position states"):
        simulate(
            no_positions,
            constant(np.zeros(2)),
            np.zeros(2),
            ignored(no_positions),
            0.01,
            5,
            integrator="semi_implicit",
        )


def test_output_tasks_must_fit_the_plant():
    with pytest.raises(ValueError, match="output targets must have the plant's ny = 2, got 3"):
        simulate(ARM, constant(np.zeros(2)), ARM_X0, Task.reach([0.1, 0.2, 0.3], 1.0), 0.01, 5)
    # The arm reaches 0.33 + 0.34 = 0.67 m from the shoulder.
    with pytest.raises(ValueError, match="outside the workspace"):
        simulate(ARM, constant(np.zeros(2)), ARM_X0, Task.reach([0.5, 0.5], 1.0), 0.01, 5)
    far = Task.jumps([[0.3, 0.3], [0.0, 0.7]], [0.0, 0.5], 1.0)
    with pytest.raises(ValueError, match=r"targets \[\[0.0, 0.7\]\] lie outside the workspace"):
        simulate_batch(ARM, PD, BATCH_X0, far, 0.01, 5)
    with pytest.raises(TypeError, match="task must be a Task"):
        simulate(ARM, constant(np.zeros(2)), ARM_X0, [0.3, 0.3], 0.01, 5)


def test_plant_and_controller_types_are_checked():
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        simulate("arm", constant(0.0), X0, ignored(OSCILLATOR), 0.01, 5)
    with pytest.raises(TypeError, match="controller must be an AbstractController"):
        simulate(OSCILLATOR, lambda x, t: 0.0, X0, ignored(OSCILLATOR), 0.01, 5)


# ---------------------------------------------------------------- grad

GRAD_TARGET = np.array([0.6, 1.0])
GRAD_TASK = Task.reach(GRAD_TARGET, 0.5, space="joint")
GRAD_GOAL = arm_hand(GRAD_TARGET)


def final_hand_error(kp):
    """Squared hand error [m^2] after BATCH_STEPS steps of joint PD with gain kp [N m / rad].

    With the batch tests' noise and a fixed key: the rollout is a smooth function of kp
    (and shares their compiled rollout).
    """
    pd = JointPD(ARM, kp=kp, kd=5.0)
    key = jax.random.key(4)
    traj = simulate(ARM, pd, ARM_X0, GRAD_TASK, BATCH_DT, BATCH_STEPS, **OPTIONS, key=key)
    return jnp.sum((traj.outputs[-1] - GRAD_GOAL) ** 2)


@pytest.mark.slow
def test_gradient_through_the_rollout_matches_central_differences():
    kp = jnp.asarray(40.0)
    gradient = float(jax.grad(final_hand_error)(kp))
    assert np.isfinite(gradient) and abs(gradient) > 1e-6
    h = 1e-3
    central = float((final_hand_error(kp + h) - final_hand_error(kp - h)) / (2 * h))
    assert gradient == pytest.approx(central, rel=1e-5)
